#!/usr/bin/env python3
"""Scour and deposition metrics of an erodible-bed run (Fourtakas & Rogers 2016, section 5.3, Figs. 5.5-5.8).

    python postproc/erosion.py RUN_DIR [--out RUN_DIR/erosion.nc] [--png erosion.png] [--times 0.25 0.5 ...]
                               [--xmin X --xmax X] [--depth-threshold 0.005] [--gate-x 0.0]

Reads RUN_DIR/profiles.nc (bed_level and free_surface per time, section and x) and, where present,
RUN_DIR/run.json (the resolved scene) and RUN_DIR/particles/snap_*.h5. Prints one row per profile time and
section and writes erosion.nc, with dimensions (time, section): the section dimension is kept even when there is
one (2-D), so scripts read every run the same way; the snapshot-based suspended_* variables are (time,) only,
since they count particles of the whole domain.

Definitions (bed0 = bed_level at the first profile time, normally t = 0, as the paper measures scour from the
initial bed):
  scour_depth      max over the x window of (bed0 - bed)  [m], positive where the bed is lowered; scour_x its x
                   (NaN where the bed is nowhere lowered, so a plot does not mark a meaningless position)
  deposit_height   max over the x window of (bed - bed0)  [m]; deposit_x its x (NaN where nowhere raised)
  eroded_area      trapezoid integral of max(bed0 - bed, 0) dx over the window, NaN samples skipped  [m2]
  deposited_area   the same with max(bed - bed0, 0)  [m2]; per unit width in 2-D, in the section's plane in 3-D
  front_position   largest x where free_surface - bed_level > --depth-threshold, linear between the last wet
                   sample and the next (the whole profile, not the window: the surge may reach the end wall)
  bed_at_gate      bed level linearly interpolated at --gate-x
  suspended_count  yielded sediment particles with concentration c_v < the phase's suspension_threshold
  suspended_volume their volume: dx^dim rho0 / rho each, i.e. m / rho with the builder's mass rho0 dx^dim
                   (dx^dim each when run.json gives no rho0)  [m2 in 2-D, m3 in 3-D]
The suspended values come from the snapshot nearest each profile time, if within max(half the snapshot
interval, 1e-6 s); NaN otherwise, where the snapshot has no concentration/yielded data, or where its c_v is 0 on
every sediment particle (a step-0 snapshot: c_v not computed yet and every flag still yielded, which would count
the whole bed as suspended).
--xmin/--xmax restrict the scour/deposit search and the areas, to leave out the end-wall samples (where the
sampled bed is unreliable).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

import h5py
import numpy as np
import xarray as xr

DEFAULT_THRESHOLD = 0.3  # c_v of eq. 3.42, the solver's default suspension_threshold
DEFAULT_DEPTH = 0.005  # m
DEFAULT_TIMES = (0.25, 0.5, 0.75, 1.0)  # s, the paper's Figs. 5.5-5.8
TIME_TOL = 1e-3  # s, how far a requested figure time may lie from a profile time
SOURCE = "postproc/erosion.py"


class InputError(ValueError):
    """A run directory that cannot be analysed; the message names the problem and the fix."""


@dataclass(frozen=True)
class SedimentPhase:
    name: str
    threshold: float
    rho0: float | None


# ---------------------------------------------------------------------------------------------------- inputs


def load_profiles(run_dir: str | os.PathLike[str]) -> xr.Dataset:
    """profiles.nc of a run directory, checked for the variables and dimensions the metrics need."""
    d = Path(run_dir)
    if not d.is_dir():
        raise InputError(f"{d}: run directory does not exist; pass the folder that holds profiles.nc")
    f = d / "profiles.nc"
    if not f.is_file():
        raise InputError(f"{f}: no profiles.nc; run the scene with output.profile_times set, or pass another run")
    try:
        with xr.open_dataset(f) as src:
            ds = src.load()
    except Exception as e:  # netCDF4/HDF5 raise several types for a damaged file
        raise InputError(f"{f}: cannot be read ({e}); rerun or copy the file again") from None
    for v in ("bed_level", "free_surface"):
        if v not in ds or ds[v].dims != ("time", "section", "x"):
            raise InputError(f"{f}: needs {v}(time, section, x); is this a scourhpc profiles.nc?")
    if ds.sizes["time"] == 0 or ds.sizes["x"] < 2:
        raise InputError(f"{f}: no profile recorded (time: {ds.sizes['time']}, x: {ds.sizes['x']}); rerun longer")
    return ds


def load_run_json(run_dir: str | os.PathLike[str]) -> tuple[dict, str | None]:
    """(run record, its file name): run.json, else the first run*.json (resumed runs keep run_<span>.json files
    in the results tree), else ({}, None)."""
    d = Path(run_dir)
    cands = [d / "run.json"] if (d / "run.json").is_file() else sorted(d.glob("run*.json"))
    for f in cands:
        try:
            rec = json.loads(f.read_text())
        except (OSError, ValueError):
            continue
        if isinstance(rec, dict):
            return rec, f.name
    return {}, None


def _scene(rec: dict) -> dict:
    sc = rec.get("scene", {})
    return sc if isinstance(sc, dict) else {}


def sediment_phases(rec: dict, phase_names: Sequence[str]) -> list[SedimentPhase]:
    """The sediment phases of the run: kind = "sediment" in run.json's scene; without run.json, a phase named
    "sediment" (the cases' name) with the solver's default threshold."""
    phases = _scene(rec).get("phases", {})
    out = []
    if isinstance(phases, dict) and phases:
        for name, p in phases.items():
            if isinstance(p, dict) and p.get("kind") == "sediment":
                rho0 = p.get("rho0")
                out.append(SedimentPhase(name, float(p.get("suspension_threshold", DEFAULT_THRESHOLD)),
                                         float(rho0) if isinstance(rho0, int | float) else None))
    elif "sediment" in phase_names:
        out.append(SedimentPhase("sediment", DEFAULT_THRESHOLD, None))
    return out


def snapshot_times(run_dir: str | os.PathLike[str]) -> list[tuple[float, Path]]:
    """(time, path) of every particles/snap_*.h5, by time; unreadable files are left out."""
    out = []
    for f in sorted((Path(run_dir) / "particles").glob("snap_*.h5")):
        try:
            with h5py.File(f, "r") as h:
                out.append((float(h.attrs["time"]), f))
        except (OSError, KeyError):
            continue
    return sorted(out, key=lambda p: p[0])


def _decode(names) -> list[str]:
    return [n.decode() if isinstance(n, bytes) else str(n) for n in np.atleast_1d(names)]


def suspended(path: Path, rec: dict) -> tuple[float, float, int]:
    """(count, volume, dim) of suspended sediment in one snapshot: yielded and c_v below the phase threshold.
    NaN count and volume where the snapshot lacks concentration or yielded (a run without sediment effects) or
    where c_v is 0 on every sediment particle (not computed yet: a step-0 snapshot)."""
    with h5py.File(path, "r") as h:
        dim = int(h.attrs.get("dim", h["position"].shape[1]))
        if "concentration" not in h or "yielded" not in h:
            return math.nan, math.nan, dim
        dx = float(h.attrs["dx"])
        names = _decode(h.attrs.get("phase_names", []))
        phase = h["phase"][()]
        yielded = h["yielded"][()] != 0
        conc = h["concentration"][()]
        rho = h["density"][()]
    sed = [(sp, phase == names.index(sp.name)) for sp in sediment_phases(rec, names) if sp.name in names]
    if sed and not any(np.any(conc[m] != 0.0) for _, m in sed):
        # before the first stress pass (a step-0 snapshot) c_v is all 0 and every flag yielded: not computed yet.
        # Once computed, a yielded particle has c_v > 0 (its own kernel term), so all-zero means "not computed".
        return math.nan, math.nan, dim
    count, vol = 0, 0.0
    for sp, m in sed:
        sel = m & yielded & (conc < sp.threshold)
        count += int(sel.sum())
        ratio = sp.rho0 / rho[sel] if sp.rho0 is not None else np.ones(int(sel.sum()))
        vol += float(np.sum(ratio)) * dx**dim
    return float(count), vol, dim


# ---------------------------------------------------------------------------------------------------- metrics


def _window(x: np.ndarray, xmin: float | None, xmax: float | None) -> np.ndarray:
    """Mask of the samples in [xmin, xmax] (None: open); a bound on a sample includes it."""
    lo = -np.inf if xmin is None else xmin
    hi = np.inf if xmax is None else xmax
    if lo > hi:
        raise InputError(f"--xmin {xmin} lies above --xmax {xmax}; swap them")
    eps = 1e-6 * float(np.median(np.abs(np.diff(x))))  # a bound on a sample keeps it despite rounding in x
    w = (x >= lo - eps) & (x <= hi + eps)
    if w.sum() < 2:
        raise InputError(f"x window [{lo}, {hi}] m holds {int(w.sum())} profile sample(s) of "
                         f"[{x.min()}, {x.max()}] m; widen --xmin/--xmax")
    return w


def trapezoid_skip_nan(f: np.ndarray, x: np.ndarray) -> float:
    """Trapezoid integral over the segments whose two ends are finite (a NaN sample drops its two segments)."""
    ok = np.isfinite(f[:-1]) & np.isfinite(f[1:])
    seg = 0.5 * (f[:-1] + f[1:]) * np.diff(x)
    return float(np.sum(seg[ok]))


def _peak(f: np.ndarray, x: np.ndarray) -> tuple[float, float]:
    """(max of f, its x), NaN where f is all NaN; x NaN where the max is not positive."""
    if not np.any(np.isfinite(f)):
        return math.nan, math.nan
    k = int(np.nanargmax(f))
    return float(f[k]), float(x[k]) if f[k] > 0 else math.nan


def front(depth: np.ndarray, x: np.ndarray, threshold: float) -> float:
    """Largest x where depth > threshold, linear between the last wet sample and the next; NaN if none."""
    wet = np.nonzero(np.isfinite(depth) & (depth > threshold))[0]
    if len(wet) == 0:
        return math.nan
    k = wet[-1]
    if k + 1 == len(x) or not np.isfinite(depth[k + 1]):
        return float(x[k])
    d0, d1 = depth[k], depth[k + 1]
    return float(x[k] + (x[k + 1] - x[k]) * (d0 - threshold) / (d0 - d1))


def interp_finite(f: np.ndarray, x: np.ndarray, at: float) -> float:
    """f at x = at, linear between finite samples; NaN outside them."""
    ok = np.isfinite(f)
    if ok.sum() < 1 or not x[ok].min() <= at <= x[ok].max():
        return math.nan
    return float(np.interp(at, x[ok], f[ok]))


def match_snapshots(times: np.ndarray, snaps: list[tuple[float, Path]], interval: float | None,
                    ) -> list[tuple[float, Path] | None]:
    """Per profile time, the nearest snapshot within max(interval / 2, 1e-6 s), else None. The interval is the
    scene's output.snapshot_interval, else the median spacing of the snapshots."""
    if not snaps:
        return [None] * len(times)
    st = np.array([s[0] for s in snaps])
    if interval is None and len(st) > 1:
        interval = float(np.median(np.diff(st)))
    tol = max(0.5 * (interval or 0.0), 1e-6) * (1 + 1e-9)
    out: list[tuple[float, Path] | None] = []
    for t in times:
        k = int(np.argmin(np.abs(st - t)))
        out.append(snaps[k] if abs(st[k] - t) <= tol else None)
    return out


def _attrs(units: str, long_name: str, **extra: str) -> dict:
    return {"units": units, "long_name": long_name, **extra}


def metrics(run_dir: str | os.PathLike[str], *, xmin: float | None = None, xmax: float | None = None,
            depth_threshold: float = DEFAULT_DEPTH, gate_x: float = 0.0) -> xr.Dataset:
    """Scour, deposition, front and suspension metrics per profile time (see the module docstring).

    Dimensions: time (the profile times) and section (kept even when there is one). Raises InputError on a
    directory that cannot be analysed."""
    prof = load_profiles(run_dir)
    rec, rec_name = load_run_json(run_dir)
    x = prof["x"].values.astype(float)
    bed = prof["bed_level"].values.astype(float)  # (time, section, x)
    surf = prof["free_surface"].values.astype(float)
    times = prof["time"].values.astype(float)
    bed0 = bed[0]
    w = _window(x, xmin, xmax)
    nt, ns = bed.shape[:2]
    out = {k: np.full((nt, ns), np.nan) for k in ("scour_depth", "scour_x", "deposit_height", "deposit_x",
                                                  "eroded_area", "deposited_area", "front_position",
                                                  "bed_at_gate")}
    for i in range(nt):
        for s in range(ns):
            low = bed0[s] - bed[i, s]  # lowering; NaN where either bed is missing
            out["scour_depth"][i, s], out["scour_x"][i, s] = _peak(low[w], x[w])
            out["deposit_height"][i, s], out["deposit_x"][i, s] = _peak(-low[w], x[w])
            out["eroded_area"][i, s] = trapezoid_skip_nan(np.maximum(low, 0.0)[w], x[w])  # NaN stays NaN
            out["deposited_area"][i, s] = trapezoid_skip_nan(np.maximum(-low, 0.0)[w], x[w])
            out["front_position"][i, s] = front(surf[i, s] - bed[i, s], x, depth_threshold)
            out["bed_at_gate"][i, s] = interp_finite(bed[i, s], x, gate_x)

    # suspended sediment from the nearest snapshot
    interval = _scene(rec).get("output", {}).get("snapshot_interval")
    interval = float(interval) if isinstance(interval, int | float) else None
    matched = match_snapshots(times, snapshot_times(run_dir), interval)
    count, volume, stime = np.full(nt, np.nan), np.full(nt, np.nan), np.full(nt, np.nan)
    dim = _scene(rec).get("scene", {}).get("dim")
    for i, m in enumerate(matched):
        if m is not None:
            stime[i] = m[0]
            count[i], volume[i], dim = suspended(m[1], rec)
    if dim not in (2, 3):
        dim = 2 if np.all(np.isnan(prof["section_y"].values.astype(float))) else 3
    has_rho0 = any(sp.rho0 is not None for sp in sediment_phases(rec, []))
    thresholds = ", ".join(f"{sp.name}: {sp.threshold:g}" for sp in sediment_phases(rec, ["sediment"]))

    t0 = float(times[0])
    ref = f"bed_level at the first profile time, t = {t0:g} s"
    win = f"x in [{'-inf' if xmin is None else xmin}, {'inf' if xmax is None else xmax}] m"
    ts = ("time", "section")
    ds = xr.Dataset(
        {
            "scour_depth": (ts, out["scour_depth"], _attrs(
                "m", "maximum lowering of the bed below the initial bed", comment=f"initial bed: {ref}; {win}")),
            "scour_x": (ts, out["scour_x"], _attrs(
                "m", "position of the maximum bed lowering", comment="NaN where the bed is nowhere lowered")),
            "deposit_height": (ts, out["deposit_height"], _attrs(
                "m", "maximum rise of the bed above the initial bed", comment=f"initial bed: {ref}; {win}")),
            "deposit_x": (ts, out["deposit_x"], _attrs(
                "m", "position of the maximum bed rise", comment="NaN where the bed is nowhere raised")),
            "eroded_area": (ts, out["eroded_area"], _attrs(
                "m2", "area between the initial bed and a lower bed",
                comment=f"trapezoid over {win}, NaN samples skipped; per unit width in 2-D")),
            "deposited_area": (ts, out["deposited_area"], _attrs(
                "m2", "area between the initial bed and a higher bed",
                comment=f"trapezoid over {win}, NaN samples skipped; per unit width in 2-D")),
            "front_position": (ts, out["front_position"], _attrs(
                "m", "largest x where the water depth exceeds the threshold",
                comment=f"water depth = free_surface - bed_level > {depth_threshold:g} m, whole profile")),
            "bed_at_gate": (ts, out["bed_at_gate"], _attrs(
                "m", "bed level at the gate", comment=f"linear interpolation at x = {gate_x:g} m")),
            "initial_bed": (("section", "x"), bed0, _attrs("m", "initial bed level", comment=ref)),
            "suspended_count": ("time", count, _attrs(
                "1", "number of suspended sediment particles",
                comment=f"yielded sediment with concentration below the suspension threshold ({thresholds}); "
                        "NaN where no snapshot is near, it has no concentration, or c_v is not computed yet "
                        "(all 0: a step-0 snapshot)")),
            "suspended_volume": ("time", volume, _attrs(
                "m2" if dim == 2 else "m3", "volume of suspended sediment" + (" per unit width" if dim == 2 else ""),
                comment="sum over the suspended particles of dx^dim rho0 / rho (= m / rho)" if has_rho0 else
                        "sum over the suspended particles of dx^dim (no rho0 in run.json)")),
            "snapshot_time": ("time", stime, _attrs(
                "s", "time of the snapshot the suspended values come from", comment="NaN where none is near")),
        },
        coords={"time": ("time", times, dict(prof["time"].attrs) or _attrs("s", "simulated time")),
                "section": ("section", prof["section"].values.astype(str), {"long_name": "section name"}),
                "section_y": ("section", prof["section_y"].values.astype(float),
                              dict(prof["section_y"].attrs) or _attrs("m", "cross-stream position of the section")),
                "x": ("x", x, dict(prof["x"].attrs) or _attrs("m", "distance along the flume"))},
        attrs={"Conventions": "CF-1.8", "title": f"erosion metrics: {prof.attrs.get('scene', Path(run_dir).name)}",
               "source": SOURCE, "history": f"{datetime.now(UTC):%Y-%m-%dT%H:%M:%SZ} created by {SOURCE}",
               "run_dir": str(Path(run_dir).resolve()), "initial_bed": ref, "x_window": win,
               "depth_threshold": depth_threshold, "gate_x": gate_x, "run_json": rec_name or "none"},
    )
    return ds


def write(ds: xr.Dataset, path: str | os.PathLike[str]) -> Path:
    """Write ds as netCDF atomically (a temp file in the same directory, then os.replace): a reader never sees a
    half-written file, and a failed write leaves the old one."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        ds.to_netcdf(tmp, mode="w")
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


# ---------------------------------------------------------------------------------------------------- figure


def figure(run_dir: str | os.PathLike[str], out_png: str | os.PathLike[str],
           times: Sequence[float] = DEFAULT_TIMES, *, section: str | None = None, tol: float = TIME_TOL,
           xmin: float | None = None, xmax: float | None = None) -> list[float]:
    """Figs. 5.5-5.8 layout: one panel per requested time present in profiles.nc (within tol), free surface and
    bed over the initial bed (dashed). Missing times are skipped with a note. Returns the profile times drawn."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    prof = load_profiles(run_dir)
    secs = [str(s) for s in prof["section"].values]
    if section is None:
        section = secs[0]
    elif section not in secs:
        raise InputError(f"section {section!r} is not in profiles.nc ({', '.join(secs)}); pass --section NAME")
    p = prof.sel(section=prof["section"].values[secs.index(section)])
    pt = p["time"].values.astype(float)
    found = []
    for t in times:
        k = int(np.argmin(np.abs(pt - t)))
        if abs(pt[k] - t) <= tol:
            found.append(k)
        else:
            print(f"note: no profile at t = {t:g} s (within {tol:g} s); skipped", file=sys.stderr)
    if not found:
        raise InputError(f"none of the times {', '.join(f'{t:g}' for t in times)} s is in profiles.nc "
                         f"(profiles at {', '.join(f'{t:g}' for t in pt)} s); pass --times from those")
    x = p["x"].values
    w = _window(x, xmin, xmax)
    fig, axes = plt.subplots(len(found), 1, figsize=(8, 2.4 * len(found) + 0.6), sharex=True, squeeze=False)
    bed0 = p["bed_level"].values[0]
    for ax, k in zip(axes[:, 0], found):
        ax.plot(x[w], bed0[w], "k--", lw=1, label=f"initial bed (t = {pt[0]:g} s)")
        ax.plot(x[w], p["free_surface"].values[k][w], color="tab:blue", lw=1.5, label="free surface")
        ax.plot(x[w], p["bed_level"].values[k][w], color="tab:brown", lw=1.5, label="bed")
        ax.set_title(f"t = {pt[k]:g} s", fontsize=10)
        ax.set_ylabel("height [m]")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8, loc="upper right")
    axes[-1, 0].set_xlabel("x [m]")
    fig.suptitle(f"{prof.attrs.get('scene', Path(run_dir).name)}: section {section}", fontsize=11)
    fig.tight_layout()
    out_png = Path(out_png)
    out_png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_png, dpi=120)
    plt.close(fig)
    return [float(pt[k]) for k in found]


# ---------------------------------------------------------------------------------------------------- CLI


def _f(v: float, fmt: str, scale: float = 1.0) -> str:
    return "-" if not np.isfinite(v) else format(v * scale + 0.0, fmt)  # + 0.0: no "-0.0"


def table(ds: xr.Dataset) -> str:
    """The printed summary: one row per time (and section where there are several)."""
    many = ds.sizes["section"] > 1
    head = (["section"] if many else []) + ["t [s]", "front [m]", "scour [mm] @ x [m]", "deposit [mm] @ x [m]",
                                            "eroded [m2]", "deposited [m2]", "susp. n",
                                            f"susp. vol [{ds['suspended_volume'].attrs['units']}]"]
    rows = []
    for i in range(ds.sizes["time"]):
        for s in range(ds.sizes["section"]):
            v = {k: float(ds[k].values[i, s]) for k in ("front_position", "scour_depth", "scour_x",
                                                        "deposit_height", "deposit_x", "eroded_area",
                                                        "deposited_area")}
            rows.append(([str(ds["section"].values[s])] if many else []) + [
                f"{float(ds['time'].values[i]):g}", _f(v["front_position"], ".3f"),
                f"{_f(v['scour_depth'], '.1f', 1e3)} @ {_f(v['scour_x'], '.3f')}",
                f"{_f(v['deposit_height'], '.1f', 1e3)} @ {_f(v['deposit_x'], '.3f')}",
                _f(v["eroded_area"], ".3e"), _f(v["deposited_area"], ".3e"),
                _f(float(ds["suspended_count"].values[i]), ".0f"), _f(float(ds["suspended_volume"].values[i]), ".3e")])
    widths = [max(len(r[c]) for r in [head, *rows]) for c in range(len(head))]
    return "\n".join("  ".join(c.rjust(wd) for c, wd in zip(r, widths)) for r in [head, *rows])


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    p.add_argument("run_dir", help="run directory with profiles.nc (run.json, particles/ optional)")
    p.add_argument("--out", default=None, help="metrics netCDF (default RUN_DIR/erosion.nc)")
    p.add_argument("--png", default=None, help="also draw the Figs. 5.5-5.8 profile panels to this file")
    p.add_argument("--times", type=float, nargs="+", default=list(DEFAULT_TIMES), help="figure times [s]")
    p.add_argument("--section", default=None, help="section of the figure (default the first)")
    p.add_argument("--xmin", type=float, default=None, help="scour/deposit window start [m] (default all)")
    p.add_argument("--xmax", type=float, default=None, help="scour/deposit window end [m] (default all)")
    p.add_argument("--depth-threshold", type=float, default=DEFAULT_DEPTH,
                   help=f"water depth of the front [m] (default {DEFAULT_DEPTH})")
    p.add_argument("--gate-x", type=float, default=0.0, help="gate position for bed_at_gate [m] (default 0)")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    a = parser().parse_args(argv)
    try:
        ds = metrics(a.run_dir, xmin=a.xmin, xmax=a.xmax, depth_threshold=a.depth_threshold, gate_x=a.gate_x)
        print(table(ds))
        out = write(ds, a.out or Path(a.run_dir) / "erosion.nc")
        print(f"wrote {out}")
        if a.png:
            figure(a.run_dir, a.png, a.times, section=a.section, xmin=a.xmin, xmax=a.xmax)
            print(f"wrote {a.png}")
    except InputError as e:
        print(f"erosion.py: {e}", file=sys.stderr)
        return 2
    except OSError as e:
        print(f"erosion.py: {e.filename or ''}: {e.strerror or e}; check the path and its permissions",
              file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())

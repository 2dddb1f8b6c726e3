"""`scourhpc plot RUN`: PNGs of a run directory (gauges, probes, profiles, the bed map, a particle snapshot).

matplotlib (the `plot` extra) with the Agg backend: no display is needed on a cluster's login node.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from scourhpc.io.snapshots import PARTICLES_DIR, _indexed_snapshots, read_snapshot


class PlotError(ValueError):
    """A run directory that cannot be plotted: the message names the path and the fix."""


def _pyplot():
    try:
        import matplotlib
    except ImportError:
        raise PlotError("needs matplotlib; pip install 'scourhpc[plot]'") from None
    matplotlib.use("Agg")  # files only, whatever DISPLAY says
    import matplotlib.pyplot as plt

    return plt


def _open(path: Path):
    import xarray as xr

    try:
        return xr.open_dataset(path)
    except (OSError, ValueError) as e:
        raise PlotError(f"{path}: not a readable netCDF file ({e})") from None


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    try:
        fig.savefig(path, dpi=120)
    except OSError as e:
        raise PlotError(f"cannot write {path} ({e.strerror or e}); give a writable --out") from None
    finally:
        import matplotlib.pyplot as plt

        plt.close(fig)
    return path


def plot_gauges(ds, out: Path, title: str) -> list[Path]:
    """gauges.png: water level per gauge and the surge front; probes.png: pressure per probe and a panel per wall
    sensor (raw and filtered traces)."""
    plt = _pyplot()
    paths = []
    t = ds["time"].values
    panels = [v for v in ("water_level", "front_position") if v in ds and ds[v].size]
    if panels:
        fig, axes = plt.subplots(len(panels), 1, figsize=(7, 2.8 * len(panels)), sharex=True, squeeze=False)
        for ax, v in zip(axes[:, 0], panels):
            da = ds[v]
            if "gauge" in da.dims:
                for g in da["gauge"].values:
                    ax.plot(t, da.sel(gauge=g).values, label=str(g))
                ax.legend(fontsize=7, loc="best")
            else:
                ax.plot(t, da.values, color="k")
            ax.set_ylabel(f"{v} [{da.attrs.get('units', 'm')}]")
            ax.grid(alpha=0.3)
        axes[0, 0].set_title(f"{title}: gauges")
        axes[-1, 0].set_xlabel("time [s]")
        paths.append(_save(fig, out / "gauges.png"))
    walls = "wall_pressure" in ds and ds["wall_pressure"].size
    probes = "pressure" in ds and ds["pressure"].size
    if probes or walls:
        # probes.png: the pressure probes (if any) above one panel per wall sensor, raw (thin) and filtered (bold)
        names = list(ds["wall_probe"].values) if walls else []
        n = int(bool(probes)) + len(names)
        fig, axes = plt.subplots(n, 1, figsize=(7, 2.8 * n), sharex=True, squeeze=False)
        k = 0
        if probes:
            ax = axes[0, 0]
            for p in ds["probe"].values:
                ax.plot(t, ds["pressure"].sel(probe=p).values, label=str(p))
            ax.legend(fontsize=7, loc="best")
            ax.set(ylabel=f"pressure [{ds['pressure'].attrs.get('units', 'Pa')}]", title=f"{title}: probes")
            ax.grid(alpha=0.3)
            k = 1
        for name in names:
            ax = axes[k, 0]
            raw = ds["wall_pressure"].sel(wall_probe=name)
            ok = np.isfinite(raw.values)
            tw = ds["wall_time"].values[ok]
            ax.plot(tw, raw.values[ok], lw=0.5, color="0.55", label="raw")
            if "wall_pressure_filtered" in ds:
                f = ds["wall_pressure_filtered"].sel(wall_probe=name).values[ok]
                win = float(ds["wall_filter_window"].sel(wall_probe=name))
                if np.isfinite(f).any():
                    ax.plot(tw, f, lw=1.5, color="C0", label=f"{win * 1e3:g} ms moving average")
            ax.set(ylabel="wall pressure [Pa]", title=f"{title}: wall sensor {name}")
            ax.legend(fontsize=7, loc="best")
            ax.grid(alpha=0.3)
            k += 1
        axes[-1, 0].set_xlabel("time [s]")
        paths.append(_save(fig, out / "probes.png"))
    return paths


def plot_profiles(ds, out: Path, title: str) -> list[Path]:
    """profiles.png: bed level (solid) and water surface (dashed) along x at each profile time, one panel per
    section."""
    plt = _pyplot()
    if not ds.sizes.get("time") or "x" not in ds.coords:
        return []
    sections = ds["section"].values if "section" in ds.coords else [None]
    fig, axes = plt.subplots(len(sections), 1, figsize=(8, 3.2 * len(sections)), squeeze=False)
    colours = plt.cm.viridis(np.linspace(0.0, 0.9, ds.sizes["time"]))
    x = ds["x"].values
    for ax, sec in zip(axes[:, 0], sections):
        for k, c in enumerate(colours):
            sel = {"time": k} if sec is None else {"time": k, "section": list(sections).index(sec)}
            tk = float(ds["time"].values[k])
            if "bed_level" in ds:
                ax.plot(x, ds["bed_level"].isel(sel).values, color=c, label=f"bed t = {tk:.3g} s")
            if "free_surface" in ds:
                ax.plot(x, ds["free_surface"].isel(sel).values, color=c, ls="--", label=f"surface t = {tk:.3g} s")
        ax.set(xlabel="x [m]", ylabel="height [m]", title=f"{title}: profiles" + (f", section {sec}" if sec else ""))
        ax.legend(fontsize=6, ncol=2, loc="best")
        ax.grid(alpha=0.3)
    return [_save(fig, out / "profiles.png")]


def plot_bed_map(bed, out: Path, title: str, profiles=None, gauges=None) -> list[Path]:
    """bed_change.png (bed.nc): a plan view of the bed change at the last time (diverging colours, limits symmetric
    about 0, in mm below 0.1 m), below it the bed of each profiles.nc section at the first and last times, and
    the gauges' water levels."""
    plt = _pyplot()
    if not bed.sizes.get("time") or "bed_change" not in bed:
        return []
    change = np.asarray(bed["bed_change"].isel(time=-1).values, float)
    t_last, t_first = float(bed["time"].values[-1]), float(bed["time"].values[0])
    big = float(np.nanmax(np.abs(change))) if np.isfinite(change).any() else 0.0
    scale, unit = (1e3, "mm") if big < 0.1 else (1.0, "m")
    lim = max(big * scale, 1e-6)
    show_prof = profiles is not None and profiles.sizes.get("time") and "bed_level" in profiles
    show_gauge = gauges is not None and "water_level" in gauges and gauges["water_level"].size
    n = 1 + bool(show_prof) + bool(show_gauge)
    x, y = bed["x"].values, bed["y"].values
    aspect = (y[-1] - y[0] + 1e-9) / (x[-1] - x[0] + 1e-9)
    fig, axes = plt.subplots(n, 1, figsize=(9, 9 * min(max(aspect, 0.25), 1.0) + 3.0 * (n - 1)), squeeze=False,
                             height_ratios=[max(2.0, 6 * min(aspect, 1.0))] + [2.5] * (n - 1))
    ax = axes[0, 0]
    mesh = ax.pcolormesh(x, y, change * scale, cmap="RdBu_r", vmin=-lim, vmax=lim, shading="nearest")
    fig.colorbar(mesh, ax=ax, label=f"bed change [{unit}] (+ deposit, - scour)")
    if "eroded_volume" in bed and "deposited_volume" in bed:
        ev, dv = float(bed["eroded_volume"].values[-1]), float(bed["deposited_volume"].values[-1])
        ax.text(0.01, 0.98, f"eroded {ev:.3g} m3, deposited {dv:.3g} m3", transform=ax.transAxes, va="top",
                fontsize=7, bbox={"facecolor": "white", "alpha": 0.7, "lw": 0})
    ax.set(xlabel="x [m]", ylabel="y [m]", aspect="equal",
           title=f"{title}: bed change t = {t_first:.3g} s to {t_last:.3g} s")
    k = 1
    if show_prof:
        ax = axes[k, 0]
        secs = profiles["section"].values if "section" in profiles.coords else [None]
        for j, sec in enumerate(secs):
            c = f"C{j % 10}"
            lab = "" if sec is None else f"{sec}: "
            b = profiles["bed_level"].isel(section=j) if "section" in profiles["bed_level"].dims else \
                profiles["bed_level"]
            tp = profiles["time"].values
            ax.plot(profiles["x"].values, b.isel(time=0).values, color=c, ls=":",
                    label=f"{lab}t = {float(tp[0]):.3g} s")
            ax.plot(profiles["x"].values, b.isel(time=-1).values, color=c, label=f"{lab}t = {float(tp[-1]):.3g} s")
        ax.set(xlabel="x [m]", ylabel="bed level [m]", title="bed along the profile sections")
        ax.legend(fontsize=6, ncol=2, loc="best")
        ax.grid(alpha=0.3)
        k += 1
    if show_gauge:
        ax = axes[k, 0]
        wl = gauges["water_level"]
        for g in wl["gauge"].values:
            ax.plot(gauges["time"].values, wl.sel(gauge=g).values, label=str(g))
        ax.set(xlabel="time [s]", ylabel="water level [m]", title="gauges")
        ax.legend(fontsize=6, ncol=2, loc="best")
        ax.grid(alpha=0.3)
    return [_save(fig, out / "bed_change.png")]


def plot_particles(snap: Path, out: Path, title: str) -> list[Path]:
    """particles.png: one snapshot, coloured by phase (left/top) and by speed |v| (right/bottom). A 3-D snapshot
    shows the slab of four dx about the mid-plane across the flow (x against the vertical z)."""
    plt = _pyplot()
    try:
        f, attrs = read_snapshot(snap)
    except OSError as e:
        raise PlotError(f"{snap}: not a readable snapshot ({e})") from None
    if "position" not in f:
        raise PlotError(f"{snap}: no position dataset; is it a scourhpc snapshot?")
    pos = np.asarray(f["position"], dtype=float)
    dim = pos.shape[1]
    keep = np.ones(len(pos), dtype=bool)
    if dim == 3:
        y = pos[:, 1]
        mid, half = 0.5 * (y.min() + y.max()), 2.0 * float(attrs.get("dx", (y.max() - y.min()) / 20))
        keep = np.abs(y - mid) <= half
    x, z = pos[keep, 0], pos[keep, dim - 1]
    names = [str(n) for n in attrs.get("phase_names", [])]  # the walls' row is the last, named "wall"
    phase = np.asarray(f.get("phase", np.zeros(len(pos), dtype=int)))[keep].astype(int)
    vel = np.asarray(f.get("velocity", np.zeros_like(pos)), dtype=float)[keep]
    speed = np.sqrt((vel**2).sum(axis=1))
    fluid = np.array([not (0 <= k < len(names) and names[k] == "wall") for k in phase], dtype=bool)
    wide = (x.max() - x.min()) >= (z.max() - z.min()) if len(x) else True
    fig, axes = plt.subplots(2 if wide else 1, 1 if wide else 2, figsize=(9, 7) if wide else (11, 5), squeeze=False)
    ax1, ax2 = axes.ravel()
    size = max(0.3, min(6.0, 2.0e4 / max(len(x), 1)))
    cmap = plt.get_cmap("tab10")
    for k in np.unique(phase):
        m = phase == k
        label = names[k] if 0 <= k < len(names) else f"phase {k}"
        colour = (0.55, 0.55, 0.55) if label == "wall" else cmap(int(k) % 10)
        ax1.scatter(x[m], z[m], s=size, color=colour, label=label, linewidths=0)
    ax1.legend(fontsize=7, markerscale=max(1.0, 4.0 / size), loc="upper right")
    ax1.set_title(f"{title}: phase, t = {float(attrs.get('time', math.nan)):.4g} s")
    ax2.scatter(x[~fluid], z[~fluid], s=size, color=(0.8, 0.8, 0.8), linewidths=0)
    sc = ax2.scatter(x[fluid], z[fluid], s=size, c=speed[fluid], cmap="viridis", linewidths=0)
    fig.colorbar(sc, ax=ax2, label="|v| [m/s]")
    ax2.set_title("speed")
    for ax in (ax1, ax2):
        ax.set_aspect("equal")
        ax.set(xlabel="x [m]", ylabel=f"{'yz'[dim - 2]} [m]")
    return [_save(fig, out / "particles.png")]


def plot_run(run: Path, out: Path | None = None, snapshot: int = -1) -> list[Path]:
    """Every PNG that the run directory's files allow; returns their paths."""
    if not run.is_dir():
        raise PlotError(f"{run}: not a run directory (give the --out of a `scourhpc run`)")
    out = out or run / "plots"
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise PlotError(f"cannot create {out} ({e.strerror or e}); give a writable --out") from None
    title = run.resolve().name
    paths: list[Path] = []
    if (run / "gauges.nc").is_file():
        with _open(run / "gauges.nc") as ds:
            paths += plot_gauges(ds, out, title)
    if (run / "profiles.nc").is_file():
        with _open(run / "profiles.nc") as ds:
            paths += plot_profiles(ds, out, title)
    if (run / "bed.nc").is_file():
        import contextlib

        with contextlib.ExitStack() as stack:
            bed = stack.enter_context(_open(run / "bed.nc"))
            prof = stack.enter_context(_open(run / "profiles.nc")) if (run / "profiles.nc").is_file() else None
            gauges = stack.enter_context(_open(run / "gauges.nc")) if (run / "gauges.nc").is_file() else None
            paths += plot_bed_map(bed, out, title, prof, gauges)
    snaps = _indexed_snapshots(run / PARTICLES_DIR)
    if snaps:
        if not -len(snaps) <= snapshot < len(snaps):
            raise PlotError(f"--snapshot {snapshot}: {run} has {len(snaps)} snapshot(s) (0..{len(snaps) - 1}, or "
                            "negative from the last)")
        paths += plot_particles(snaps[snapshot][1], out, title)
    if not paths:
        raise PlotError(f"{run}: no gauges.nc, profiles.nc, bed.nc or particles/snap_*.h5 to plot")
    return paths

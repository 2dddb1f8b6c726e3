#!/usr/bin/env python3
"""Plot gauges and bed profiles across a collected sweep (output of `scourhpc collect`).

    python postproc/plot_sweep.py runs/sweep-hbp_mn/sweep.nc --out figures/hbp_mn [--time 0.5]

Writes, where the dataset has them: water_level.png (one panel per gauge), pressure.png (per probe),
front_position.png, bed_profiles.png (bed level and free surface along x at one profile time, one panel
per section). One line per member, labelled with its parameters; members that failed are named in the title.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import xarray as xr  # noqa: E402

from scourhpc.sweep.analysis import failed_members, label_coords, member_labels, stack_members  # noqa: E402

LABELS = {"water_level": "water level", "pressure": "pressure", "front_position": "front position",
          "bed_level": "bed level", "free_surface": "free surface"}


def _ylabel(da: xr.DataArray, name: str) -> str:
    return f"{LABELS.get(name, name)} [{da.attrs.get('units', '-')}]"


def _title(ds: xr.Dataset, what: str) -> str:
    failed = failed_members(ds)
    t = f"{ds.attrs.get('sweep_name', ds.attrs.get('title', 'sweep'))}: {what}"
    return t + (f"\nnot completed: {', '.join(failed)}" if failed else "")


def plot_series(ds: xr.Dataset, var: str, label_dim: str | None, out: Path) -> Path | None:
    """Time series of `var`, one panel per gauge/probe, one line per member."""
    if var not in ds:
        return None
    da = ds[var]
    labels = [None] if label_dim is None else list(da[label_dim].values)
    fig, axes = plt.subplots(len(labels), 1, figsize=(7, 2.8 * len(labels) + 0.6), squeeze=False, sharex=True)
    dims = label_coords(ds)
    for ax, lab in zip(axes[:, 0], labels, strict=True):
        one = da if lab is None else da.sel({label_dim: lab})
        st = stack_members(one, ds)
        for i, name in enumerate(member_labels(st, dims)):
            y = st.isel(member=i)
            if y.notnull().any():
                ax.plot(ds["time"], y, label=name, lw=1.2)
        ax.set_ylabel(_ylabel(da, var))
        if lab is not None:
            ax.set_title(f"{label_dim} {lab}", fontsize=9)
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel(f"time [{ds['time'].attrs.get('units', 's')}]")
    axes[0, 0].legend(fontsize=7, ncol=2)
    fig.suptitle(_title(ds, LABELS.get(var, var)), fontsize=10)
    fig.tight_layout()
    path = out / f"{var}.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_profiles(ds: xr.Dataset, out: Path, time: float | None) -> Path | None:
    """Bed level (solid) and free surface (dashed) along x at one profile time, one line pair per member."""
    if "bed_level" not in ds and "free_surface" not in ds:
        return None
    tsel = {"profile_time": -1} if time is None else None
    some = ds["bed_level"] if "bed_level" in ds else ds["free_surface"]
    sections = list(some["section"].values)
    fig, axes = plt.subplots(len(sections), 1, figsize=(8, 3.2 * len(sections) + 0.6), squeeze=False)
    dims = label_coords(ds)
    t_used = float(ds["profile_time"][-1]) if time is None else float(
        ds["profile_time"].sel(profile_time=time, method="nearest"))
    for ax, sec in zip(axes[:, 0], sections, strict=True):
        for var, style in (("bed_level", "-"), ("free_surface", "--")):
            if var not in ds:
                continue
            da = ds[var].sel(section=sec)
            da = da.isel(tsel) if tsel else da.sel(profile_time=time, method="nearest")
            st = stack_members(da, ds)
            for i, name in enumerate(member_labels(st, dims)):
                y = st.isel(member=i)
                if y.notnull().any():
                    ax.plot(ds["x"], y, style, color=f"C{i % 10}", lw=1.2,
                            label=name if var == "bed_level" or "bed_level" not in ds else None)
        ax.set_ylabel(f"elevation [{some.attrs.get('units', 'm')}]")
        ax.set_xlabel(f"x [{ds['x'].attrs.get('units', 'm')}]")
        ax.set_title(f"section {sec}: bed level (solid), free surface (dashed)", fontsize=9)
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7, ncol=2)
    fig.suptitle(_title(ds, f"profiles at t = {t_used:.4g} s"), fontsize=10)
    fig.tight_layout()
    path = out / "bed_profiles.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("sweep", help="collected sweep netCDF")
    p.add_argument("--out", default=".", help="folder for the PNG files")
    p.add_argument("--time", type=float, default=None, help="profile time [s] (default: the last)")
    args = p.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    with xr.open_dataset(args.sweep) as ds:
        ds = ds.load()
    written = [plot_series(ds, "water_level", "gauge", out), plot_series(ds, "pressure", "probe", out),
               plot_series(ds, "front_position", None, out), plot_profiles(ds, out, args.time)]
    written = [w for w in written if w]
    if not written:
        print("nothing to plot: no gauges or profiles in the dataset", file=sys.stderr)
        return 1
    for w in written:
        print(f"wrote {w}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

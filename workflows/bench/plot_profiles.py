"""Figure of bed_level and free_surface profiles from a run's profiles.nc (one panel per profile time).

  python workflows/bench/plot_profiles.py RUN_DIR_OR_PROFILES_NC OUT.png [--xlim -0.5 1.0]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import xarray as xr  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("src")
    ap.add_argument("out")
    ap.add_argument("--xlim", type=float, nargs=2)
    ap.add_argument("--ylim", type=float, nargs=2)
    a = ap.parse_args()
    src = Path(a.src)
    ds = xr.open_dataset(src / "profiles.nc" if src.is_dir() else src)
    nt = ds.sizes["time"]
    fig, axes = plt.subplots(nt, 1, figsize=(8, 2.2 * nt), sharex=True)
    for k, ax in enumerate(axes if nt > 1 else [axes]):
        sec = ds.isel(time=k, section=0)
        ax.plot(ds.x, sec.free_surface, label="free surface")
        ax.plot(ds.x, sec.bed_level, label="sediment-water interface")
        ax.set_title(f"{ds.attrs.get('scene', '')}  t = {float(ds.time[k]):.2f} s", fontsize=9)
        ax.set_ylabel("height [m]")
        if a.xlim:
            ax.set_xlim(*a.xlim)
        if a.ylim:
            ax.set_ylim(*a.ylim)
        ax.legend(fontsize=7, loc="upper right")
    ax.set_xlabel("x [m]")
    fig.tight_layout()
    fig.savefig(a.out, dpi=120)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()

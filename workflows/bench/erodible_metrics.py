"""Surge and bed metrics of erodible_dambreak2d runs from their profiles.nc: a table per run and time.

  python workflows/bench/erodible_metrics.py RUN_DIR [RUN_DIR ...] [--json OUT.json]

Per profile time: the surge front (largest x where the water above the bed is deeper than 5 mm), the same front
of the Ritter solution for the 0.1 m column (x = (2 sqrt(g h0) - 3 sqrt(g 0.005)) t), the deepest scour and the
highest deposit of the interface against its initial level 0.6 m within |x| < 0.5 m (with their x), and the bed
level at the gate x = 0. The paper's Figs. 5.5-5.8 show a scour hole at the gate and a deposit downstream.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
import xarray as xr

BED0, H0, G, DEEP = 0.6, 0.1, 9.81, 0.005


def metrics(run: Path) -> list[dict]:
    ds = xr.open_dataset(run / "profiles.nc" if run.is_dir() else run)
    x = ds["x"].values
    rows = []
    for k, t in enumerate(ds["time"].values):
        bed = ds["bed_level"].isel(time=k, section=0).values
        fs = ds["free_surface"].isel(time=k, section=0).values
        depth = np.where(np.isfinite(fs) & np.isfinite(bed), fs - bed, 0.0)
        wet = np.nonzero(depth > DEEP)[0]
        near = (np.abs(x) < 0.5) & np.isfinite(bed)
        d = bed[near] - BED0
        xs = x[near]
        rows.append({
            "run": run.name, "time": float(t),
            "front_m": float(x[wet].max()) if wet.size else math.nan,
            "ritter_front_m": float((2 * math.sqrt(G * H0) - 3 * math.sqrt(G * DEEP)) * t),
            "scour_m": float(d.min()), "scour_x_m": float(xs[np.argmin(d)]),
            "deposit_m": float(d.max()), "deposit_x_m": float(xs[np.argmax(d)]),
            "bed_at_gate_m": float(np.interp(0.0, x[np.isfinite(bed)], bed[np.isfinite(bed)])),
        })
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--json", type=Path)
    a = ap.parse_args()
    rows = [r for run in a.runs for r in metrics(run)]
    print(f"{'run':>24} {'t [s]':>6} {'front':>7} {'Ritter':>7} {'scour [mm]':>10} {'at x':>6} "
          f"{'deposit [mm]':>12} {'at x':>6} {'bed(0)':>7}")
    for r in rows:
        print(f"{r['run']:>24} {r['time']:>6.3f} {r['front_m']:>7.3f} {r['ritter_front_m']:>7.3f} "
              f"{1e3 * r['scour_m']:>10.1f} {r['scour_x_m']:>6.3f} {1e3 * r['deposit_m']:>12.1f} "
              f"{r['deposit_x_m']:>6.3f} {r['bed_at_gate_m']:>7.4f}")
    if a.json:
        a.json.write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()

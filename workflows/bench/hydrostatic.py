"""Hydrostatic column at fine resolution (issue 2: bed pressure within 0.5 % of rho g H at fine resolution).

  python workflows/bench/hydrostatic.py [--dx 0.01 0.005] [--end 1.0] [--window 0.0] [--set KEY=VALUE]
                                       [--device cpu] [--out DIR]

Runs `hydrostatic2d` (0.4 m of water at rest, laminar + delta-SPH) to --end for each dx and measures the mean
pressure of the lowest fluid layer against rho0 g (H - dx/2) (that layer sits dx/2 above the bed), the
Shepard-interpolated mid-depth probe against rho0 g H/2, the water level at the centre gauge, the largest speed
and the kinetic energy. With --window W > 0 the pressures are also averaged over the last W seconds (snapshots
every W/10 for the bed layer, every gauge sample for the probe): the column keeps a slow sloshing and acoustic
motion long after the start-up (~0.03 m/s at 1 s, dx = 0.01), so a value at one instant carries that noise.
Prints a table and writes hydrostatic.json under --out.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np
import xarray as xr

from scourhpc.io.snapshots import read_snapshot
from scourhpc.scene import load_scene
from scourhpc.solver import Solver

H, RHO, G = 0.4, 1000.0, 9.81


def bed_error(h: dict, dx: float) -> float:
    """Mean pressure of the lowest fluid layer against the weight of the water above it."""
    water = h["phase"] == 0
    y = h["position"][water, 1]
    bottom = y < y.min() + 0.5 * dx
    p_ref = RHO * G * (H - 0.5 * dx)
    return float(h["pressure"][water][bottom].mean() - p_ref) / p_ref


def measure(dx: float, end: float, device: str, out: Path, window: float = 0.0, sets: list[str] | None = None) -> dict:
    extra = [f"output.snapshot_interval={window / 10}"] if window > 0 else []
    scene = load_scene("hydrostatic2d", [f"scene.dx={dx}", f"scene.end_time={end}", *extra, *(sets or [])])
    s = Solver(scene, device)
    t0 = time.perf_counter()
    info = s.run(out / f"hydrostatic_dx{dx:g}", progress=False)
    wall = time.perf_counter() - t0
    run = out / f"hydrostatic_dx{dx:g}"
    with xr.open_dataset(run / "gauges.nc") as ds:
        mid = ds.pressure.sel(probe="mid_depth")
        p_mid = float(mid.isel(time=-1))
        p_mid_avg = float(mid.where(ds.time >= end - window - 1e-9, drop=True).mean()) if window > 0 else p_mid
        level = float(ds.water_level.isel(time=-1, gauge=0))
    bed_avg = None
    if window > 0:
        snaps = sorted((run / "particles").glob("*.h5"))
        vals = []
        for f in snaps:
            fields, attrs = read_snapshot(f)
            if float(attrs["time"]) >= end - window - 1e-9:
                vals.append(bed_error({k: fields[k] for k in ("phase", "position", "pressure")}, dx))
        bed_avg = float(np.mean(vals)) if vals else None
    ref_mid = RHO * G * H / 2
    return {"dx": dx, "particles": int(s.state.n), "steps": info["steps"], "end_time": end, "wall_s": wall,
            "bed_pressure_error": bed_error(s.state.host(), dx),
            "mid_depth_error": (p_mid - ref_mid) / ref_mid, "window_s": window,
            "bed_pressure_error_mean": bed_avg, "mid_depth_error_mean": (p_mid_avg - ref_mid) / ref_mid,
            "sets": sets or [],
            "level_error_m": level - H, "max_speed": info["diagnostics"]["max_speed"],
            "kinetic_energy": info["diagnostics"]["kinetic_energy"],
            "mass_exact": info["mass_final"] == info["mass_initial"],
            "status": info["status"], "device": device, "date": time.strftime("%Y-%m-%d")}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dx", type=float, nargs="+", default=[0.01, 0.005])
    ap.add_argument("--end", type=float, default=1.0)
    ap.add_argument("--window", type=float, default=0.0, help="average the pressures over the last W seconds")
    ap.add_argument("--set", dest="sets", action="append", default=[], help="scene override KEY=VALUE")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--out", default=os.environ.get("OUT", "workflows/bench/results"))
    a = ap.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = [measure(dx, a.end, a.device, out, a.window, a.sets) for dx in a.dx]
    print(f"{'dx':>8} {'N':>7} {'steps':>7} {'bed p err':>10} {'mid p err':>10} {'bed mean':>9} {'mid mean':>9} "
          f"{'level err':>10} {'max |u|':>9} {'wall s':>8}")
    pc = lambda v: "-" if v is None else f"{100 * v:.3f}%"  # noqa: E731
    for r in rows:
        print(f"{r['dx']:8.4f} {r['particles']:7d} {r['steps']:7d} {pc(r['bed_pressure_error']):>10} "
              f"{pc(r['mid_depth_error']):>10} {pc(r['bed_pressure_error_mean']):>9} "
              f"{pc(r['mid_depth_error_mean']) if a.window > 0 else '-':>9} "
              f"{r['level_error_m']:10.2e} {r['max_speed']:9.2e} {r['wall_s']:8.1f}")
    (out / "hydrostatic.json").write_text(json.dumps(rows, indent=2) + "\n")
    print(f"-> {out / 'hydrostatic.json'}")


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()

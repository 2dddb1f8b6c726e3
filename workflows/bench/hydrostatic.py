"""Hydrostatic column at fine resolution (issue 2: bed pressure within 0.5 % of rho g H at fine resolution).

  python workflows/bench/hydrostatic.py [--dx 0.01 0.005] [--end 1.0] [--device cpu] [--out DIR]

Runs `hydrostatic2d` (0.4 m of water at rest, laminar + delta-SPH) to --end for each dx and measures, at the end:
the mean pressure of the lowest fluid layer against rho0 g (H - dx/2) (that layer sits dx/2 above the bed), the
Shepard-interpolated mid-depth probe against rho0 g H/2, the water level at the centre gauge, the largest speed
and the kinetic energy. Prints a table and writes hydrostatic.json under --out.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np
import xarray as xr

from scourhpc.scene import load_scene
from scourhpc.solver import Solver

H, RHO, G = 0.4, 1000.0, 9.81


def measure(dx: float, end: float, device: str, out: Path) -> dict:
    scene = load_scene("hydrostatic2d", [f"scene.dx={dx}", f"scene.end_time={end}"])
    s = Solver(scene, device)
    t0 = time.perf_counter()
    info = s.run(out / f"hydrostatic_dx{dx:g}", progress=False)
    wall = time.perf_counter() - t0
    h = s.state.host()
    water = h["phase"] == 0
    y = h["position"][water, 1]
    bottom = y < y.min() + 0.5 * dx
    p_ref = RHO * G * (H - 0.5 * dx)
    p_bed = float(h["pressure"][water][bottom].mean())
    with xr.open_dataset(out / f"hydrostatic_dx{dx:g}" / "gauges.nc") as ds:
        p_mid = float(ds.pressure.sel(probe="mid_depth").isel(time=-1))
        level = float(ds.water_level.isel(time=-1, gauge=0))
    return {"dx": dx, "particles": int(s.state.n), "steps": info["steps"], "end_time": end, "wall_s": wall,
            "bed_pressure_error": (p_bed - p_ref) / p_ref,
            "mid_depth_error": (p_mid - RHO * G * H / 2) / (RHO * G * H / 2),
            "level_error_m": level - H, "max_speed": info["diagnostics"]["max_speed"],
            "kinetic_energy": info["diagnostics"]["kinetic_energy"],
            "mass_exact": info["mass_final"] == info["mass_initial"],
            "status": info["status"], "device": device, "date": time.strftime("%Y-%m-%d")}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dx", type=float, nargs="+", default=[0.01, 0.005])
    ap.add_argument("--end", type=float, default=1.0)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--out", default=os.environ.get("OUT", "workflows/bench/results"))
    a = ap.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = [measure(dx, a.end, a.device, out) for dx in a.dx]
    print(f"{'dx':>8} {'N':>7} {'steps':>7} {'bed p err':>10} {'mid p err':>10} {'level err':>10} {'max |u|':>9} "
          f"{'wall s':>8}")
    for r in rows:
        print(f"{r['dx']:8.4f} {r['particles']:7d} {r['steps']:7d} {100 * r['bed_pressure_error']:9.3f}% "
              f"{100 * r['mid_depth_error']:9.3f}% {r['level_error_m']:10.2e} {r['max_speed']:9.2e} {r['wall_s']:8.1f}")
    (out / "hydrostatic.json").write_text(json.dumps(rows, indent=2) + "\n")
    print(f"-> {out / 'hydrostatic.json'}")


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()

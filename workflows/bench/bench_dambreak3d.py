"""GPU benchmark: dambreak3d (SPHERIC Test 2) ms/step, particle-steps/s and time per pass.

  python workflows/bench/bench_dambreak3d.py --dx 0.01 0.006 --steps 40 [--gauges-to 2.0] [--out DIR]

Settings: "laminar" (default scene: Newtonian stress form + delta-SPH), "artificial" (artificial viscosity +
delta-SPH only) and "dualsphysics" (DualSPHysics's own case and settings, below: the ratio to its ms/step on the same
card is in the row). Prints a table; writes JSON (and, with --gauges-to, a gauges.nc of H1-H4) under --out.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import time
from pathlib import Path

import warp as wp

from scourhpc.scene import load_scene
from scourhpc.solver import Solver

# DualSPHysics 5.4's SPHERIC Test 2 as measured on this workplace's H100/H200 (issue 25): h = 2 dp, artificial
# viscosity 0.02, density diffusion 0.1, CFL 0.2, coefsound 20 (c0 = 20 sqrt(g 0.55) = 46.5 m/s, our "auto"), DBC.
# Its case file is not here; its counts (1 371 858 particles at dp = 0.01, 4 989 696 at 0.006, "tank walls 2 m
# high") are met within 2 % by open-topped tank walls 2.2 m high of 3 layers: 1 357 k (-1.1 %) and 5 044 k
# (+1.1 %) (3 layers with a lid at 2 m: +2.7 / +3.8 %; 4 layers: +10 %). Our 3 layers cover 3 dx of the 4 dx
# support: the wall truncates the kernel as DBC with that many layers does.
DUALSPHYSICS = ['physics.viscosity="artificial"', "physics.artificial_alpha=0.02", "physics.delta_sph=0.1",
                "scene.h_over_dx=2.0", "scene.courant=0.2", "phases.water.c0=46.46",
                "walls.0.max=[3.22, 1.0, 2.2]", 'walls.0.sides=["x-", "x+", "y-", "y+", "z-"]', "walls.0.layers=3",
                "domain.max=[3.47, 1.25, 2.45]"]
DUALSPHYSICS_MS = {0.01: (1371858, 3.69), 0.006: (4989696, 14.16)}  # particles, ms/step on an H100 (issue 25)
SETTINGS = {"laminar": [], "artificial": ['physics.viscosity="artificial"', "physics.artificial_alpha=0.01"],
            "dualsphysics": DUALSPHYSICS,
            # the same with one evaluation per step (kernels/leapfrog.py), as DualSPHysics's Verlet takes
            "dualsphysics_leapfrog": DUALSPHYSICS + ['scene.integrator="leapfrog"']}


def bench(dx: float, setting: str, steps: int, device: str) -> dict:
    row = time_steps(load_scene("dambreak3d", [f"scene.dx={dx}"] + SETTINGS[setting]), steps, device)
    row = {"dx": dx, "setting": setting, **row}
    if setting.startswith("dualsphysics") and dx in DUALSPHYSICS_MS:
        n_d, ms_d = DUALSPHYSICS_MS[dx]
        row.update(dualsphysics_particles=n_d, count_vs_dualsphysics=row["particles"] / n_d - 1.0,
                   dualsphysics_ms_per_step=ms_d, ratio_to_dualsphysics=row["ms_per_step"] / ms_d)
    return row


def time_steps(scene, steps: int, device: str) -> dict:
    """ms/step of `steps` host steps after 3 warm-up steps (compile), with the time per pass."""
    t0 = time.perf_counter()
    s = Solver(scene, device)
    build = time.perf_counter() - t0
    for _ in range(3):  # compile + warm up
        s.step()
    wp.synchronize_device(device)
    s.timer.total.clear()
    t0 = time.perf_counter()
    for _ in range(steps):
        s.step()
    wp.synchronize_device(device)
    wall = time.perf_counter() - t0
    s.timer.resolve()
    n = s.state.n
    ms = 1e3 * wall / steps
    return {"particles": n, "steps": steps, "ms_per_step": ms, "particle_steps_per_s": n * steps / wall,
            "build_s": build, "fast_math": s.model.fast_math, "dt": s.dt, "dt_limit": s.dt_limit,
            "wall_s_per_simulated_s": 1e-3 * ms / s.dt,
            "ms_per_pass": {k: 1e3 * v / steps for k, v in s.timer.total.items()}, "solver": s}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--dx", type=float, nargs="+", default=[0.01, 0.006])
    ap.add_argument("--settings", nargs="+", default=list(SETTINGS))
    ap.add_argument("--steps", type=int, default=40)
    ap.add_argument("--device", default="cuda:0")
    ap.add_argument("--gauges-to", type=float, default=0.0, help="also run dx=0.01 to this time, keep gauges.nc")
    ap.add_argument("--out", default=os.environ.get("OUT", "workflows/bench/results"))
    a = ap.parse_args()
    wp.config.quiet = True
    wp.init()
    dev = wp.get_device(a.device)
    rows = []
    for dx in a.dx:
        for st in a.settings:
            r = bench(dx, st, a.steps, a.device)
            r.pop("solver")
            r.update(card=dev.name, warp=wp.__version__, date=time.strftime("%Y-%m-%d"), host=platform.node())
            rows.append(r)
            print(json.dumps(r), flush=True)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "bench_dambreak3d.json").write_text(json.dumps(rows, indent=2))
    if a.gauges_to > 0:
        scene = load_scene("dambreak3d", ["scene.dx=0.01", f"scene.end_time={a.gauges_to}",
                                          "output.snapshot_interval=100.0"])
        s = Solver(scene, a.device)
        t0 = time.perf_counter()
        info = s.run(out / "run_dx0.01", progress=False)
        print(f"gauge run: {info['steps']} steps, {time.perf_counter() - t0:.1f} s wall, status {info['status']}")
        shutil.copy(out / "run_dx0.01" / "gauges.nc", out / "dambreak3d_dx0.01_gauges.nc")
        shutil.copy(out / "run_dx0.01" / "run.json", out / "dambreak3d_dx0.01_run.json")
        shutil.rmtree(out / "run_dx0.01")
    print(f"\n{'dx':>6} {'setting':>10} {'particles':>10} {'ms/step':>8} {'Mpart-steps/s':>14}  passes (ms/step)")
    for r in rows:
        passes = " ".join(f"{k}={v:.2f}" for k, v in r["ms_per_pass"].items())
        print(f"{r['dx']:>6} {r['setting']:>10} {r['particles']:>10} {r['ms_per_step']:>8.2f} "
              f"{r['particle_steps_per_s'] / 1e6:>14.1f}  {passes}")


if __name__ == "__main__":
    main()

"""Host steps against device steps (dt on the device, captured CUDA graphs): ms/step and agreement.

  python workflows/bench/device_steps.py [--cases collapse:0.002:0.01 erodible:0.005:0.004] [--modes off graph]
                                         [--device cuda:0] [--out DIR]

Each case scene:dx:end runs the built-in scene (collapse = sediment_collapse2d, erodible = erodible_dambreak2d,
dambreak3d, dambreak2d) to `end` seconds through Solver.run once per SCOURHPC_DEVICE_STEPS mode (solver.py), after
one untimed warm-up run that compiles the kernels. Reported per run: steps, wall seconds, ms/step and the largest
position difference against the first mode's final state (particles matched by id; trajectories of the same
physics differ only by float32 rounding of dt and the time sum). Prints a table, writes device_steps.json.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np

SCENES = {"collapse": "sediment_collapse2d", "erodible": "erodible_dambreak2d", "dambreak3d": "dambreak3d",
          "dambreak2d": "dambreak2d"}


def run_once(scene_name: str, dx: float, end: float, device: str, mode: str) -> tuple[dict, np.ndarray]:
    from scourhpc.scene import load_scene
    from scourhpc.solver import Solver

    os.environ["SCOURHPC_DEVICE_STEPS"] = mode
    scene = load_scene(scene_name, [f"scene.dx={dx}", f"scene.end_time={end}", "output.snapshot_interval=100.0",
                                    "output.gauge_interval=100.0", "output.profile_times=[]"])
    s = Solver(scene, device)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        info = s.run(Path(tmp) / "run", progress=False)
        wall = time.perf_counter() - t0
    h = s.state.host()
    order = np.argsort(h["id"])
    row = {"scene": scene_name, "dx": dx, "end": end, "mode": mode, "particles": int(s.state.n),
           "steps": int(info["steps"]), "status": info["status"], "wall_s": wall,
           "ms_per_step": 1e3 * wall / max(info["steps"], 1), "device": device}
    return row, h["position"][order]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", nargs="+", default=["collapse:0.002:0.01", "erodible:0.005:0.004"])
    ap.add_argument("--modes", nargs="+", default=["off", "graph"])
    ap.add_argument("--device", default="cuda:0")
    ap.add_argument("--out", default=os.environ.get("OUT", "workflows/bench/results"))
    a = ap.parse_args()
    import warp as wp

    wp.config.quiet = True
    wp.init()
    rows = []
    for case in a.cases:
        key, dx, end = case.split(":")
        name = SCENES[key]
        run_once(name, float(dx), min(float(end), 20 * float(dx) ** 2), a.device, a.modes[0])  # compile, warm
        ref = None
        for mode in a.modes:
            try:
                row, x = run_once(name, float(dx), float(end), a.device, mode)
            except Exception as e:  # a mode that fails on this device is reported, the others still run
                print(json.dumps({"scene": name, "mode": mode, "error": repr(e)}), flush=True)
                continue
            if ref is None:
                ref = x
            row["max_position_difference_m"] = float(np.max(np.abs(x - ref))) if x.shape == ref.shape else None
            row.update(card=wp.get_device(a.device).name, warp=wp.__version__, date=time.strftime("%Y-%m-%d"))
            rows.append(row)
            print(json.dumps(row), flush=True)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "device_steps.json").write_text(json.dumps(rows, indent=2))
    print(f"\n{'scene':>20} {'dx':>6} {'mode':>6} {'particles':>9} {'steps':>7} {'ms/step':>8} {'max dx [m]':>10}")
    for r in rows:
        d = r["max_position_difference_m"]
        print(f"{r['scene']:>20} {r['dx']:>6} {r['mode']:>6} {r['particles']:>9} {r['steps']:>7} "
              f"{r['ms_per_step']:>8.3f} {d if d is None else f'{d:.2e}':>10}")


if __name__ == "__main__":
    main()

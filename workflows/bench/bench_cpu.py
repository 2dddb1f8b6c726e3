"""CPU benchmark: dambreak2d at ~20 k particles on one core (Warp's CPU device runs one thread).

  python workflows/bench/bench_cpu.py [--steps 30]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import warp as wp

from scourhpc.scene import load_scene
from scourhpc.solver import Solver


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=30)
    ap.add_argument("--out", default=os.environ.get("OUT", "workflows/bench/results"))
    a = ap.parse_args()
    wp.config.quiet = True
    rows = []
    for setting, sets in (("laminar", []), ("artificial", ['physics.viscosity="artificial"'])):
        scene = load_scene("dambreak2d", ["scene.dx=0.0005715"] + sets)  # a / 100: 20 000 water particles
        s = Solver(scene, "cpu")
        for _ in range(2):
            s.step()
        s.timer.total.clear()
        t0 = time.perf_counter()
        for _ in range(a.steps):
            s.step()
        wall = time.perf_counter() - t0
        r = {"setting": setting, "particles": s.state.n, "steps": a.steps, "ms_per_step": 1e3 * wall / a.steps,
             "particle_steps_per_s": s.state.n * a.steps / wall, "cpu": platform.processor() or platform.machine(),
             "date": time.strftime("%Y-%m-%d"), "ms_per_pass": {k: 1e3 * v / a.steps for k, v in s.timer.total.items()}}
        rows.append(r)
        print(f"{setting:>10} {r['particles']:>7} particles  {r['ms_per_step']:.1f} ms/step  "
              f"{r['particle_steps_per_s']:.3g} particle-steps/s  " +
              " ".join(f"{k}={v:.1f}" for k, v in r["ms_per_pass"].items()))
    Path(a.out).mkdir(parents=True, exist_ok=True)
    (Path(a.out) / "bench_cpu.json").write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()

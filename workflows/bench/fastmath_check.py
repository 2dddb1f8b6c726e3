"""Accuracy of the fast_math build on CUDA: the same dambreak3d run with and without it, compared by particle.

  python workflows/bench/fastmath_check.py --dx 0.02 --steps 300
"""

from __future__ import annotations

import argparse
import json
import os

import numpy as np
import warp as wp

from scourhpc.kernels import passes
from scourhpc.scene import load_scene
from scourhpc.solver import Solver


def run(dx: float, steps: int, fast: bool) -> dict:
    os.environ["SCOURHPC_FAST_MATH"] = "1" if fast else "0"
    s = Solver(load_scene("dambreak3d", [f"scene.dx={dx}"]), "cuda:0")
    for _ in range(steps):
        s.step()
    h = s.state.host()
    o = np.argsort(h["id"])
    return {k: v[o] for k, v in h.items()} | {"time": s.time}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--dx", type=float, default=0.02)
    ap.add_argument("--steps", type=int, default=300)
    a = ap.parse_args()
    wp.config.quiet = True
    exact, fast = run(a.dx, a.steps, False), run(a.dx, a.steps, True)
    assert passes.make_passes.cache_info().currsize >= 2
    moving = np.linalg.norm(exact["velocity"], axis=1) > 1e-3
    r = {"dx": a.dx, "steps": a.steps, "time_exact": exact["time"], "time_fast": fast["time"],
         "max_position_diff_m": float(np.abs(exact["position"] - fast["position"]).max()),
         "rms_velocity_diff_over_rms_velocity": float(
             np.sqrt(np.mean((exact["velocity"] - fast["velocity"])[moving] ** 2))
             / np.sqrt(np.mean(exact["velocity"][moving] ** 2))),
         "max_density_rel_diff": float(np.abs(exact["density"] / fast["density"] - 1).max())}
    print(json.dumps(r))


if __name__ == "__main__":
    main()

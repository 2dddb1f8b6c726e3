"""Bingham Poiseuille convergence (issue 3: L2 within 1 % of the analytic profile at H/40).

  python workflows/bench/poiseuille.py [--cases 40:30 20:100] [--end 0.5] [--length 16] [--device cpu] [--out DIR]

Each case N:m runs `poiseuille_bingham2d` at dx = H/N with HBP m = m [s] to --end (steady by ~0.4 s: the
start-up time rho H^2 / mu_B is 0.1 s). The channel is periodic in x, so its length does not change the steady
solution: it is cut to --length particle columns (default 16 = 5.3 h at h = 1.5 dx) to make H/40 affordable on a
CPU. Reported per case: the L2 error of the particle velocities against Bingham (FORMULAS.md section 2), against
the exact steady profile of the regularised model itself (eq. 3.35 with this m, a float64 1-D solve: what the SPH
can converge to), the plug speed over u_p, the largest cross-channel speed over u_p (0 when exact), the time step
and the wall time. Prints a table, writes
poiseuille.json under --out.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

from scourhpc.scene import apply_overrides, load_scene_dict, validate
from scourhpc.solver import Solver

H, G, MU, TAU0 = 0.01, 200.0, 1.0, 0.6  # the scene's half-width [m], rho g_x [Pa/m], mu_B [Pa s], tau0 [Pa]


def bingham(y: np.ndarray) -> np.ndarray:
    y0 = TAU0 / G
    up = G / (2 * MU) * (H - y0) ** 2
    return np.where(np.abs(y) > y0, G / (2 * MU) * ((H - y0) ** 2 - (np.abs(y) - y0) ** 2), up)


def model_profile(y: np.ndarray, m: float) -> np.ndarray:
    """Exact steady profile of eq. 3.35 in simple shear: |tau| = tau0 (1 - exp(-m |gamma| / 2)) + mu |gamma|
    (sqrt(II_D) = |gamma| / 2) equals G |y|; shear rate by bisection, velocity by integrating from the wall."""
    yy = np.linspace(0.0, H, 4001)
    tau = G * yy
    lo, hi = np.zeros_like(yy), np.full_like(yy, G * H / MU + 1.0)
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        f = TAU0 * -np.expm1(-m * mid / 2) + MU * mid - tau
        lo, hi = np.where(f < 0, mid, lo), np.where(f < 0, hi, mid)
    gam = 0.5 * (lo + hi)
    # u(y) = int_y^H gamma dy' (trapezoid from the wall inwards)
    seg = 0.5 * (gam[1:] + gam[:-1]) * np.diff(yy)
    u = np.r_[np.cumsum(seg[::-1])[::-1], 0.0]
    return np.interp(np.abs(y), yy, u)


def scene_for(n: int, m: float, end: float, columns: int, c0: float | None = None, sets: list[str] | None = None):
    d = load_scene_dict("poiseuille_bingham2d")
    dx = H / n
    L = columns * dx
    d["scene"].update(dx=dx, end_time=end)
    d["domain"]["max"][0] = L
    d["fluid"][0]["max"][0] = L
    d["walls"][0]["max"][0] = L
    d["probes"][0]["position"][0] = 0.5 * L
    d["phases"]["slurry"]["hbp_m"] = m
    if c0 is not None:
        d["phases"]["slurry"]["c0"] = c0
    d["output"]["snapshot_interval"] = end
    return validate(apply_overrides(d, sets or []))


def measure(n: int, m: float, end: float, columns: int, device: str, out: Path, c0: float | None = None,
            sets: list[str] | None = None, resume: str | None = None) -> dict:
    scene = scene_for(n, m, end, columns, c0, sets)
    start = 0.0
    if resume:  # continue a case from one of its snapshots (e.g. the last good one of a stopped run)
        from scourhpc.restart import particles_from_snapshot

        particles, start, _ = particles_from_snapshot(resume, scene)
        s = Solver(scene, device, particles=particles)
        s.time = start
    else:
        s = Solver(scene, device)
    t0 = time.perf_counter()
    info = s.run(out / (f"poiseuille_H{n}_m{m:g}" + ("_resumed" if resume else "")), progress=False)
    wall = time.perf_counter() - t0
    h = s.state.host()
    fl = h["phase"] == 0
    y, u = h["position"][fl, 1], h["velocity"][fl, 0]
    ub, um = bingham(y), model_profile(y, m)
    l2 = lambda ref: float(np.sqrt(np.mean((u - ref) ** 2)) / np.sqrt(np.mean(ref**2)))  # noqa: E731
    plug = np.abs(y) < 0.002
    return {"N": n, "dx": H / n, "m": m, "c0": s.model.table.c0.tolist()[0], "particles": int(s.state.n),
            "steps": info["steps"], "end_time": end,
            "start_time": start, "simulated_time": info["simulated_time"],
            "dt_mean": (info["simulated_time"] - start) / max(info["steps"], 1), "wall_s": wall,
            "l2_bingham": l2(ub), "l2_model": l2(um),
            "model_vs_bingham": float(np.sqrt(np.mean((um - ub) ** 2)) / np.sqrt(np.mean(ub**2))),
            "plug_over_up": float(u[plug].mean() / bingham(np.zeros(1))[0]),
            # cross-channel speed: 0 in the exact solution; large values mean the particles lost their order
            "cross_max_over_up": float(np.abs(h["velocity"][fl, 1]).max() / bingham(np.zeros(1))[0]),
            "status": info["status"],
            "device": device, "date": time.strftime("%Y-%m-%d")}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", nargs="+", default=["40:30", "20:100"], help="N:m pairs (dx = H/N, HBP m [s])")
    ap.add_argument("--end", type=float, default=0.5)
    ap.add_argument("--length", type=int, default=16, help="channel length in particle columns (periodic)")
    ap.add_argument("--c0", type=float, default=None, help="override the scene's sound speed [m/s]")
    ap.add_argument("--set", dest="sets", action="append", default=[], help="scene override KEY=VALUE")
    ap.add_argument("--resume", default=None, help="snapshot to continue the (single) case from")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--out", default=os.environ.get("OUT", "workflows/bench/results"))
    a = ap.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for c in a.cases:
        n, m = c.split(":")
        rows.append(measure(int(n), float(m), a.end, a.length, a.device, out, a.c0, a.sets, a.resume))
        rows[-1]["sets"] = a.sets
        (out / "poiseuille.json").write_text(json.dumps(rows, indent=2) + "\n")  # each case as it finishes
        r = rows[-1]
        print(f"H/{r['N']:<3d} m={r['m']:<5g} c0={r['c0']:<4g} N={r['particles']:5d} steps={r['steps']:7d} "
              f"dt={r['dt_mean']:.2e} "
              f"L2 Bingham {100 * r['l2_bingham']:.2f}%  L2 model {100 * r['l2_model']:.2f}%  "
              f"(model vs Bingham {100 * r['model_vs_bingham']:.2f}%)  plug {r['plug_over_up']:.3f} u_p  "
              f"max|v| {r['cross_max_over_up']:.2e} u_p  "
              f"{r['wall_s']:.0f} s  t = {r['simulated_time']:.4g} s, {r['status']}", flush=True)
    print(f"-> {out / 'poiseuille.json'}")


if __name__ == "__main__":
    main()

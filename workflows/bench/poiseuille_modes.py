"""Where a cross-channel disturbance of the Poiseuille channel lives and which term feeds it (BENCHMARKS.md).

  python workflows/bench/poiseuille_modes.py [--n 24] [--m 30] [--cols 16] [--times 0.19 0.21 0.23] [--set K=V]

Drives `Solver.step` to each time and prints per fluid row (the 8 next to each wall): the rms v_y / u_p, the
dominant x-wavenumber of v_y (k = cols / 2 is the 2 dx mode) and the power sum v_y a_y / sum v_y^2 [1/s] of the
pressure, the wall-ghost (Morris) viscous and the fluid-fluid stress-form viscous accelerations, split by
relaunching the rates pass with tau, mu or p zeroed. A term whose power is positive feeds the disturbance.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import warp as wp

sys.path.insert(0, str(Path(__file__).parent))
from poiseuille import H, bingham, scene_for  # noqa: E402

from scourhpc.kernels.passes import launch  # noqa: E402
from scourhpc.solver import Solver  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=24)
    ap.add_argument("--m", type=float, default=30.0)
    ap.add_argument("--cols", type=int, default=16)
    ap.add_argument("--times", type=float, nargs="+", default=[0.19, 0.21, 0.23])
    ap.add_argument("--set", dest="sets", action="append", default=[])
    a = ap.parse_args()
    s = Solver(scene_for(a.n, a.m, max(a.times), a.cols, None, a.sets), "cpu")
    m, st, c = s.model, s.state, s.cells
    up, dx = float(bingham(np.zeros(1))[0]), H / a.n
    g = np.array(s.scene.gravity[:2])

    def rates(vel, tau_a, tau_b, mu):
        acc, drho = wp.zeros_like(st.acc), wp.zeros_like(st.drho)
        launch(m.passes.rates, st.n, st, m, c, device="cpu", vel=vel, tau_a=tau_a, tau_b=tau_b, mu_eff=mu, acc=acc,
               drho=drho)
        return acc.numpy()[: st.n, :2].astype(np.float64) - g

    s.neighbours()
    for t_end in sorted(a.times):
        while s.time < t_end - 1e-12:
            s.step()
        s.neighbours()
        s.rates()
        z3, zmu = wp.zeros_like(st.tau_a), wp.zeros_like(st.mu_eff)
        v_nop = st.vel.numpy().copy()
        v_nop[:, 3] = 0.0
        v_nop = wp.array(v_nop, dtype=wp.vec4, device="cpu")
        a_all = rates(st.vel, st.tau_a, st.tau_b, st.mu_eff)
        a_p = rates(st.vel, z3, z3, zmu)  # pressure only
        a_w = rates(v_nop, z3, z3, st.mu_eff)  # the fluid-wall Morris term only
        a_ff = a_all - a_p - a_w  # the fluid-fluid stress-form viscous term
        h = st.host()
        fl = h["phase"] == 0
        x, y, vy = h["position"][:, 0], h["position"][:, 1], h["velocity"][:, 1]
        rows = np.round((y + H) / dx - 0.5).astype(int)
        tot = np.sum(vy[fl] ** 2)
        print(f"\nt = {s.time:.4f} s, step {s.step_count}: max |v_y| = {np.abs(vy[fl]).max() / up:.2e} u_p")
        print(" row  y [mm]  rms v_y/u_p   k  power: pressure  wall-visc  ff-visc [1/s]")
        for r in list(range(8)) + list(range(2 * a.n - 8, 2 * a.n)):
            sel = fl & (rows == r)
            if not sel.any():
                continue
            v = vy[sel][np.argsort(x[sel])]
            k = int(np.argmax(np.abs(np.fft.rfft(v))))
            pw = [np.sum(vy[sel] * t[sel, 1]) / tot for t in (a_p, a_w, a_ff)]
            print(f"{r:4d} {y[sel].mean() * 1e3:+7.3f} {np.sqrt(np.mean(v**2)) / up:10.2e} {k:3d}   "
                  f"{pw[0]:+9.2e} {pw[1]:+9.2e} {pw[2]:+9.2e}")
        pw = [np.sum(vy[fl] * t[fl, 1]) / tot for t in (a_p, a_w, a_ff)]
        print(f"all fluid: pressure {pw[0]:+.3e}  wall-visc {pw[1]:+.3e}  ff-visc {pw[2]:+.3e} 1/s", flush=True)


if __name__ == "__main__":
    main()

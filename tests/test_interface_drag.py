"""workflows/bench/interface_drag.py: the pressure force of eq. 3.5 on the water, checked against a hand-written
float64 reference, Newton's third law, a symmetric lattice, and the momentum budget of a real short run."""

import json
import math

import numpy as np
from bench import BENCH, bench_module

from scourhpc.scene import load_scene
from scourhpc.solver import Solver

drag = bench_module("interface_drag")


def _pair_force_by_hand(xi, xj, mi, mj, pi, pj, ri, rj, h):
    """Eq. 3.5's pressure part for one 2-D pair, with the Wendland C2 derivative written out (alpha = 7/(4 pi h^2))."""
    dx, dz = xi[0] - xj[0], xi[1] - xj[1]
    r = math.hypot(dx, dz)
    q = r / h
    if q >= 2.0 or r == 0.0:
        return 0.0, 0.0
    dwdr = 7.0 / (4.0 * math.pi * h * h) * (-5.0 * q * (1.0 - q / 2.0) ** 3) / h
    s = -mi * mj * (pi + pj) / (ri * rj) * dwdr / r
    return s * dx, s * dz


def test_pair_forces_match_the_hand_formula_and_newtons_third_law():
    rng = np.random.default_rng(3)
    h = 0.015
    pos = rng.uniform(0.0, 0.05, (40, 2))
    rho = rng.uniform(990.0, 1560.0, 40)
    p = rng.uniform(-200.0, 3000.0, 40)
    mass = rng.uniform(0.09, 0.16, 40)
    i, j = drag.pairs_within(pos, np.arange(40), 2 * h)
    f = drag.pressure_forces(pos, rho, p, mass, h, i, j)
    ref = np.array([_pair_force_by_hand(pos[a], pos[b], mass[a], mass[b], p[a], p[b], rho[a], rho[b], h)
                    for a, b in zip(i, j)])
    assert len(i) > 100
    np.testing.assert_allclose(f, ref, rtol=1e-12, atol=1e-12)
    assert np.abs(f.sum(axis=0)).max() < 1e-9 * np.abs(f).sum()  # every pair appears both ways


def test_a_uniform_pressure_on_a_full_lattice_pushes_nothing():
    dx, h = 0.01, 0.015
    g = np.arange(-4, 5) * dx
    pos = np.array([(a, b) for a in g for b in g])
    centre = np.array([np.argmin((pos**2).sum(1))])
    i, j = drag.pairs_within(pos, centre, 2 * h)
    f = drag.pressure_forces(pos, np.full(len(pos), 1000.0), np.full(len(pos), 500.0), np.full(len(pos), 0.1), h,
                             i, j)
    assert len(i) == 24 and np.abs(f.sum(axis=0)).max() < 1e-9


def test_the_budget_of_a_dam_break_accounts_for_its_momentum(tmp_path):
    """Over a rigid floor the water's x-momentum grows at the rate of the pressure forces on it (its viscosity is
    1e-6 Pa s): the mean force over the snapshots matches dP_x/dt, and the back wall does most of the pushing."""
    scene = load_scene(str(BENCH / "rigid_bed_dambreak2d.toml"),
                       ["scene.dx=0.02", "scene.end_time=0.1", "output.snapshot_interval=0.025",
                        "output.profile_times=[]"])
    Solver(scene, device="cpu").run(tmp_path, progress=False)
    out = tmp_path / "drag.json"
    assert drag.main([str(tmp_path), "--json", str(out)]) == 0
    rows = json.loads(out.read_text())["rows"]
    t = np.array([r["time"] for r in rows])
    px = np.array([r["water_px"] for r in rows])
    force = np.array([r["back_wall_fx"] + r["wall_fx"] for r in rows])
    assert len(rows) == 5 and rows[0]["tip_m"] < 0.0 < rows[-1]["tip_m"]
    rate = (px[-1] - px[0]) / (t[-1] - t[0])
    mean = np.trapezoid(force, t) / (t[-1] - t[0])
    assert rate > 20.0 and abs(mean - rate) < 0.15 * rate, (mean, rate)
    assert all(r["back_wall_fx"] > 40.0 for r in rows)  # rho g H^2 / 2 = 49 N/m on the back wall


def test_top_row_roughness_reads_the_top_layer_only():
    """An alternating +-A top row about P: the mean is P and the deviation from the 5-particle running mean is
    +-(A - A/5), so its rms is 0.8 A; a rougher row below it and particles outside [x0, x1) are not read."""
    dx = 0.01
    x = np.arange(40) * dx
    top = np.c_[x, np.zeros(40)]
    below = np.c_[x, np.full(40, -dx)]
    pos = np.vstack([top, below])
    p = np.concatenate([700.0 + 300.0 * (-1.0) ** np.arange(40), np.random.default_rng(1).normal(0, 5e3, 40)])
    p[:10] = 1e6  # x < 0.1: outside the span
    mean, rms = drag.top_row_roughness(pos, p, np.ones(80, bool), 0.1 - 1e-9, 0.4 - 1e-9, dx)
    assert abs(mean - 700.0) < 1e-9 and abs(rms - 240.0) < 1e-9
    assert all(np.isnan(drag.top_row_roughness(pos, p, np.ones(80, bool), 0.1, 0.13, dx)))  # too few to smooth

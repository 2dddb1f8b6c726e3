"""Droplet impact on a flat plate (section 5.1, Fig. 5.1), coarse: delta-SPH with and without particle shifting.

dx = 8e-5 m (~350 drop particles; 2e-5 m is the paper's), plate narrowed to +-3 mm for speed, run to 370 us
after impact. Metrics (workflows/bench/droplet.py, `droplet_metrics`) are averaged over 13 states from 190 to
370 us after impact: single states ring with the acoustic waves. Measured (CPU, Warp 1.19), with / without:
  free-surface fraction (outer surface + void rims)  0.338 / 0.335
  nearest-neighbour maximum (voids), interior, in dx 0.82 / 0.79
  nearest-neighbour minimum (clumping), in dx        0.487 / 0.418 (ratio 1.16)
  pressure noise  std(p - <p>) / (rho0 V^2)          0.116 / 0.121 (ratio 0.96)
  pressure asymmetry about the axis / (rho0 V^2)     0.238 / 0.273 (ratio 0.87)
  lowest liquid above the plate surface, in dx       0.71 / 0.77 (minimum over the states)
  loose liquid (nearest neighbour beyond h)          0 / 0 in every state; lamella tips at |x| <= 2.76 / 2.89 mm
At this resolution neither run forms voids (no interior nearest neighbour beyond 0.82 dx): the bound below
says so; the clumping and pressure gains are what shifting adds here. Before the liquid's free-surface row was
exempted from shifting (effects/shifting.py), the shifted run looked better on the pressure metrics (noise
0.087, asymmetry 0.186, free-surface fraction 0.284) while it sprayed its lamella: 16 loose liquid particles at
370 us, tips thrown to |x| = 3.56 mm, past the plate's end; test_shifting_keeps_the_lamella_together catches it.
The bounds below leave margin on each."""

from __future__ import annotations

import math

import numpy as np
import pytest
from bench import bench_module

from scourhpc.scene import apply_overrides, load_scene, load_scene_dict, validate
from scourhpc.solver import Solver

bench = bench_module("droplet")

DX = 8e-5
HALF_PLATE = 3e-3
TIMES = np.linspace(190e-6, 370e-6, 13)  # after impact
KEYS = ("free_surface_fraction", "nn_min", "nn_max", "pressure_noise", "pressure_asymmetry")


def coarse(shifting: bool):
    d = apply_overrides(load_scene_dict("droplet_impact2d"),
                        [f"scene.dx={DX}", f"physics.shifting={'true' if shifting else 'false'}"])
    d["walls"][0]["min"][0], d["walls"][0]["max"][0] = -HALF_PLATE, HALF_PLATE
    return validate(d)


@pytest.fixture(scope="module")
def runs() -> dict[bool, dict]:
    out = {}
    for on in (True, False):
        sc = coarse(on)
        s = Solver(sc, "cpu")
        t_i = bench.impact_time(sc)
        ms = []
        for ta in TIMES:
            end = t_i + ta
            while s.time < end * (1 - 1e-12):
                s.step(t_cap=end - s.time)
            s.check_stable()
            ms.append(bench.droplet_metrics(s.state.host(), sc, s.model.table))
        out[on] = {"mean": {k: float(np.mean([m[k] for m in ms])) for k in KEYS},
                   "min_y": min(m["min_y_liquid_over_dx"] for m in ms),
                   "n_loose": max(m["n_loose"] for m in ms), "n_ejected": max(m["n_ejected"] for m in ms),
                   "half_width": max(m["half_width"] for m in ms),
                   "finite": all(m["all_finite"] for m in ms), "n": s.state.n, "n0": s.particles.n,
                   "stats": s.shifter.pop_stats() if s.shifter else None, "time": s.time - t_i}
    return out


def test_scene_full_resolution_matches_the_paper():
    """dx = 2e-5 m: a 5660-particle disc plus the plate, 9836 particles (the paper: 9835); rho, mu, no gravity."""
    from scourhpc.build import build_particles
    from scourhpc.phases import build_table

    sc = load_scene("droplet_impact2d")
    t = build_table(sc)
    p = build_particles(sc, t)
    assert abs(p.n - 9835) <= 5
    assert int(np.sum(p.phase == 0)) == 5660
    liq = sc.phase("liquid")
    assert (liq.rho0, liq.viscosity, sc.dx, sc.fluid[0].radius) == (1680.0, 6.4e-3, 2e-5, 8.5e-4)
    assert sc.gravity == (0.0, 0.0) and sc.physics.shifting and sc.physics.delta_sph == 0.1
    v = math.hypot(*sc.fluid[0].velocity)
    assert t.c0[0] >= 30.0 * v  # eq. 3.8 with the lamella's ~3 V (measured 99th percentile of |u|)
    assert sc.end_time == pytest.approx(bench.impact_time(sc) + 370e-6, rel=1e-6)
    assert load_scene("droplet_impact2d", ["physics.shifting=false"]).physics.shifting is False


def test_runs_are_finite_and_keep_every_particle(runs):
    for r in runs.values():
        assert r["finite"] and r["n"] == r["n0"]
        assert r["time"] == pytest.approx(TIMES[-1], rel=1e-9)
    st = runs[True]["stats"]
    assert 0.0 < st["max_shift_dx"] <= 0.2 + 1e-6 and 0.05 < st["free_surface_fraction"] < 0.6


def test_no_liquid_crosses_the_plate(runs):
    """Plate surface at y = 0 (top wall particles at -dx/2): the liquid stays above it (measured >= 0.65 dx)."""
    for r in runs.values():
        assert r["min_y"] > 0.25


def test_shifting_keeps_the_lamella_together(runs):
    """Issue 4: free-surface particles are not ejected. In every sampled state no liquid particle has its nearest
    neighbour beyond 2h, nor beyond h, and the lamella stays on the plate (|x| < 3 mm)."""
    for r in runs.values():
        assert r["n_ejected"] == 0 and r["n_loose"] == 0
        assert r["half_width"] < HALF_PLATE
    assert runs[True]["half_width"] < runs[False]["half_width"] + 2 * DX  # shifting does not spread the sheet


def test_shifting_no_voids_and_less_clumping(runs):
    w, wo = runs[True]["mean"], runs[False]["mean"]
    assert w["nn_max"] < 1.0  # no void: no interior particle without a neighbour within dx
    assert w["free_surface_fraction"] < 0.36 and w["free_surface_fraction"] < 1.05 * wo["free_surface_fraction"]
    assert w["nn_min"] > 0.45 and w["nn_min"] > 1.1 * wo["nn_min"]


def test_shifting_gives_a_smoother_more_symmetric_pressure(runs):
    w, wo = runs[True]["mean"], runs[False]["mean"]
    assert w["pressure_noise"] < wo["pressure_noise"]
    assert w["pressure_asymmetry"] < 0.93 * wo["pressure_asymmetry"]

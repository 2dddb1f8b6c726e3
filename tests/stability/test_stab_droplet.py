"""Violent impact (issue 7): the droplet of section 5.1 hitting the plate without gravity, with and without
shifting, at a coarse dx (R / dx = 10.6). Common checks (stab_common) plus the case's own bounds; with an
injected NaN (aligned with a check: CLI exit 3, run.json, resume; and between two checks)."""

from __future__ import annotations

import numpy as np
import pytest
from stab_common import (
    assert_healthy,
    fault_round_trip,
    initial_of,
    sample_at_checks,
    scene_dict,
    solver_for,
    unaligned_fault,
    write_scene,
)

CE = 10
V = 3.0  # impact speed of the scene


def droplet(shifting: bool, dx: float = 8e-5, end: float = 1.5e-4, half: float = 4.0e-3) -> dict:
    """droplet_impact2d at dx = 8e-5 m (352 liquid particles) on a plate shortened to +-4 mm, for 150 us (the
    drop flattens by V t = 0.45 mm, half its radius)."""
    d = scene_dict("droplet_impact2d", [f"scene.dx={dx}", f"scene.end_time={end}", f"stability.check_every={CE}",
                                        f"output.snapshot_interval={end / 2}", f"output.gauge_interval={end / 10}",
                                        f"physics.shifting={'true' if shifting else 'false'}"])
    d["domain"]["min"][0], d["domain"]["max"][0] = -half - 4e-4, half + 4e-4
    d["walls"][0]["min"][0], d["walls"][0]["max"][0] = -half, half
    d["probes"] = [p for p in d["probes"] if abs(p["position"][0]) < half]
    return d


def nearest(x: np.ndarray) -> np.ndarray:
    dd = np.sum((x[:, None, :] - x[None, :, :]) ** 2, axis=-1)
    np.fill_diagonal(dd, np.inf)
    return np.sqrt(dd.min(axis=1))


def interior_nearest(x: np.ndarray, support: float, dx: float) -> float:
    """Closest spacing among interior liquid particles: those with at least 80 % of a full lattice's neighbours
    within the support (the free-surface rows, which are not shifted, are left out)."""
    dd = np.sqrt(np.sum((x[:, None, :] - x[None, :, :]) ** 2, axis=-1))
    np.fill_diagonal(dd, np.inf)
    full = np.pi * (support / dx) ** 2
    inner = np.sum(dd < support, axis=1) >= 0.8 * full
    return float(dd[inner].min()) if inner.any() else np.inf


@pytest.fixture(scope="module", params=[True, False], ids=["shifting", "no_shifting"])
def impact(request, tmp_path_factory):
    d = droplet(request.param)
    s = solver_for(d)
    ini = initial_of(s)
    dx = s.scene.dx
    x0 = s.particles.position[s.particles.phase == 0]

    def probe(s, r):
        h = s.state.host()
        x = h["position"][h["phase"] == 0]
        return (s.time, r["kinetic_energy"], r["max_speed"], r["max_density_deviation"], float(nearest(x).min() / dx),
                float(x[:, 1].min()), float(x[:, 0].mean()), float(np.ptp(x[:, 0])),
                interior_nearest(x, 2.0 * s.model.sim.h, dx) / dx)

    rec = sample_at_checks(s, probe)
    info = s.run(tmp_path_factory.mktemp("drop") / "run", progress=False)
    return request.param, d, s, ini, float(np.ptp(x0[:, 0])), np.array(rec), info


def test_violent_impact(impact):
    """Measured on the dev VM (420 steps; with shifting / without): the lamella reaches 14.5 / 12.4 m/s (4.8 /
    4.1 V); the densities stay within 4.0 / 2.9 % of rho0 (water hammer V / c0 = 3 % at the scene's c0 = 100
    m/s); the kinetic energy only falls (0.0170 J at the start, at most 0.963 of it at the checks, 0.0139 /
    0.0125 J at the end); the drop spreads to 2.05 / 1.83 times its width, symmetric to 3e-6 / 4e-8 dx; no
    liquid particle comes closer to the plate than 0.36 dx. Closest pair after the contact: among interior
    particles 0.447 dx with shifting, 0.411 dx without; over all liquid 0.009 / 0.013 dx, pairs in the 2-3
    particle thick lamella's free-surface rows, which shifting leaves alone (effects/shifting.py: shifting them
    sprayed the lamella). Bounds: speed <= 8 V; density within 6 %; KE <= its initial value; spread >= 1.5 x;
    |mean x| <= 1e-3 dx; nothing below the plate surface; with shifting, the closest interior pair >= 0.43 dx
    (above the unshifted run's 0.411)."""
    shifting, d, s, ini, w0, rec, info = impact
    assert info["status"] == "completed", info.get("diagnostic")
    h = s.state.host()
    num = assert_healthy(h, s.model.table, s.scene.stability.density_band, ini, info.get("outflow"), info, "droplet")
    dx = s.scene.dx
    t, ke, umax, dev, nn, ymin, xmean, width, nn_in = rec.T
    m = s.model.table.mass[0] * ini["counts"]["liquid"]
    ke0 = 0.5 * m * V**2
    after = t > 2 * dx / V  # after the first contact
    print(f"\nimpact ({'shifting' if shifting else 'no shifting'}): {info['steps']} steps; max speed {umax.max():.2f} "
          f"m/s ({umax.max() / V:.2f} V); max density dev {dev.max():.4f}; KE {ke0:.4e} -> {ke[-1]:.4e} J (max "
          f"{ke.max() / ke0:.4f} KE0); spread {width[-1] / w0:.3f}; |mean x| {np.abs(xmean).max() / dx:.2e} dx; "
          f"lowest liquid {ymin.min() / dx:.3f} dx; closest pair after contact {nn[after].min():.3f} dx (interior "
          f"{nn_in[after].min():.3f} dx); final "
          f"density dev {num['density_deviation']:.4f}")
    assert umax.max() <= 8 * V
    assert dev.max() <= 0.06  # 2 x the water hammer
    assert ke.max() <= ke0
    assert width[-1] >= 1.5 * w0
    assert np.abs(xmean).max() <= 1e-3 * dx
    assert ymin.min() >= 0.0
    if shifting:
        assert nn_in[after].min() >= 0.43


@pytest.mark.parametrize("shifting", [True, False], ids=["shifting", "no_shifting"])
def test_fault_caught_and_resumed(shifting, tmp_path):
    d = droplet(shifting, end=3.0e-5)
    scene = write_scene(d, tmp_path / "droplet.toml")
    s = solver_for(d)
    pid = int(np.sum(s.particles.phase == 0)) // 2
    got = fault_round_trip(scene, tmp_path, pid, 2 * CE, CE, s.model.table, s.scene.stability.density_band)
    print(f"\ndroplet ({shifting=}): NaN at step {2 * CE} in particle {pid}: {got}")


@pytest.mark.parametrize("shifting", [True, False], ids=["shifting", "no_shifting"])
def test_fault_between_checks(shifting, tmp_path):
    d = droplet(shifting)
    pid = int(np.sum(solver_for(d).particles.phase == 0)) // 2
    dg = unaligned_fault(d, tmp_path, pid, CE + 3, CE, 3.0e-5)
    print(f"\ndroplet ({shifting=}): NaN at step {CE + 3}: {dg['check']} at {dg['step']}")

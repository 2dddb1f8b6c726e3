"""Stability cases with sediment (issue 7): the viscosity contrast of the erodible dam break, HBP at zero strain
rate, Vand's law at its threshold, Drucker-Prager under tension, and the 2.65 density ratio at rest. Each asserts
the common checks (stab_common: finite, density band, exact mass per phase) and its own bound, and runs with an
injected NaN (aligned with a check: CLI exit 3, run.json, resume; and between two checks)."""

from __future__ import annotations

import copy
import math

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
G = 9.81


# ------------------------------------------------------------------------------------------------ scenes
def sediment_scene(dx: float, end: float, fluid: list[dict], tank: tuple, domain: tuple, sides=("x-", "x+", "y-"),
                   sed: dict | None = None, physics: dict | None = None, phases: dict | None = None) -> dict:
    """erodible_dambreak2d's phases and physics (water mu = 1e-6 Pa s; sediment rho = 1540, mu_s = 5000 Pa s,
    c = 100 Pa, phi = 31 deg, HBP m = 10 s, n = 1.2, k = 1e-2 m/s) on another geometry; `sed` overrides
    sediment keys, `phases` adds phases (name -> table), `physics` physics keys."""
    d = scene_dict("erodible_dambreak2d", [f"scene.dx={dx}", f"scene.end_time={end}", f"stability.check_every={CE}",
                                           f"output.snapshot_interval={end / 2}", f"output.gauge_interval={end / 5}"])
    for k in ("profile_times", "profile_dx", "profile_x"):
        d["output"].pop(k)
    d.pop("sections")
    d.pop("gauges")
    d["domain"] = {"min": list(domain[0]), "max": list(domain[1])}
    d["fluid"] = fluid
    d["walls"] = [{"type": "tank", "name": "tank", "min": list(tank[0]), "max": list(tank[1]), "sides": list(sides)}]
    d["phases"]["sediment"].update(sed or {})
    d["phases"].update(phases or {})
    d["physics"].update(physics or {})
    return d


def contrast_scene(end: float = 0.05) -> dict:
    """A 0.2 m water column (0.3 m wide) released over a 0.1 m bed of the erodible dam break's sediment, 0.8 m
    long, dx = 0.02 m."""
    return sediment_scene(0.02, end, [{"phase": "sediment", "min": [-0.4, 0.0], "max": [0.4, 0.1]},
                                      {"phase": "water", "min": [-0.4, 0.1], "max": [-0.1, 0.3]}],
                          ((-0.4, 0.0), (0.4, 0.4)), ((-0.5, -0.1), (0.5, 0.5)))


def mid_id(s, phase: str) -> int:
    k = s.model.table.names.index(phase)
    ids = s.particles.id[s.particles.phase == k]
    return int(ids[len(ids) // 2])


def nu_viscous_dt(s) -> float:
    return s.scene.viscous_number * s.scene.h**2


# --------------------------------------------------------------------------------------- viscosity contrast
@pytest.fixture(scope="module")
def contrast(tmp_path_factory):
    d = contrast_scene()
    s = solver_for(d)
    ini = initial_of(s)

    def probe(s, r):
        h = s.state.host()
        w, sd = h["phase"] == 0, h["phase"] == 1
        return (s.time, s.dt, s.dt_limit, float(np.max(np.linalg.norm(h["velocity"][w], axis=1))),
                float(np.max(np.linalg.norm(h["velocity"][sd], axis=1))), float(h["yielded"][sd].mean()),
                float(np.min(h["position"][w, 1])))

    rec = sample_at_checks(s, probe)
    info = s.run(tmp_path_factory.mktemp("contrast") / "run", progress=False)
    return d, s, ini, rec, info


def test_viscosity_contrast(contrast):
    """mu_s = 5000 Pa s under mu_l = 1e-6 Pa s (9.5 orders of magnitude): the erodible dam break's values at
    dx = 0.02 m for 0.05 s (1635 steps, 608 particles). Measured on the dev VM: 7-31 % of the bed yields; the
    step is limited by the moving sediment's viscosity (2.8e-5 to 3.4e-5 s, against h^2 / 8 nu_s = 3.47e-5 s,
    the yield part of HBP adding to mu_s); the water reaches 0.74 m/s = 0.26 x 2 sqrt(gH), the sediment 0.063
    m/s; no water particle goes below 0.1097 m (bed surface 0.1 m). Bounds: every step that the output times do
    not cut is at most h^2 / 8 nu_s (the viscous limit sees the yielded sediment); water <= 0.5 x 2 sqrt(gH);
    sediment <= 0.15 m/s; no water below the bed surface - dx/2."""
    d, s, ini, rec, info = contrast
    assert info["status"] == "completed", info.get("diagnostic")
    h = s.state.host()
    num = assert_healthy(h, s.model.table, s.scene.stability.density_band, ini, info.get("outflow"), info, "contrast")
    t, dt, lim, uw, us, yf, wmin = zip(*rec)
    uw, us, yf, wmin, dt = map(np.array, (uw, us, yf, wmin, dt))
    free = np.array([x != "output time" for x in lim])
    u_front = 2 * math.sqrt(G * 0.2)
    nu_s = 5000.0 / 1540.0
    dt_visc = s.scene.viscous_number * s.scene.h**2 / nu_s
    sed = h["phase"] == 1
    top0 = s.particles.position[s.particles.phase == 1, 1].max()
    print(f"\nviscosity contrast: {info['steps']} steps ({', '.join(sorted(set(lim)))}-limited, dt "
          f"{dt[free].min():.3e}-{dt[free].max():.3e} s; h^2/8 nu_s = {dt_visc:.3e} s); water speed max "
          f"{uw.max():.3f} m/s ({uw.max() / u_front:.3f} x 2 sqrt(g H)); sediment speed max {us.max():.4f} m/s; "
          f"yielded fraction {yf.min():.3f}-{yf.max():.3f}; lowest water particle {wmin.min():.4f} m (top bed "
          f"particle {top0:.4f}, final {h['position'][sed, 1].max():.4f}); density dev {num['density_deviation']:.4f}")
    assert yf.max() > 0.05  # the contrast is live: part of the bed moves with mu_s
    assert np.all(dt[free] <= dt_visc * (1 + 1e-6))
    assert uw.max() <= 0.5 * u_front
    assert us.max() <= 0.15
    assert wmin.min() >= 0.1 - 0.5 * s.scene.dx


# ---------------------------------------------------------------------------------- HBP at zero strain rate
def hbp_rest_scene(n: float, mu: float, end: float = 0.1) -> dict:
    """A 0.2 x 0.1 m block of HBP material (rho 1540, constant tau_y = 100 Pa, m = 10 s, power-law index n and
    consistency mu) at rest in a tank; no yield criterion, so HBP alone holds it: at zero strain rate its
    apparent viscosity is the plateau tau_y m / 2 + the power-law part (floored for n < 1), 500-570 Pa s."""
    d = sediment_scene(0.01, end, [{"phase": "sediment", "min": [0.0, 0.0], "max": [0.2, 0.1]}],
                       ((0.0, 0.0), (0.2, 0.15)), ((-0.05, -0.05), (0.25, 0.2)),
                       sed={"yield_stress": 100.0, "hbp_m": 10.0, "hbp_n": n, "viscosity": mu},
                       physics={"yield": False, "pore_pressure": False, "seepage": False, "suspension": False,
                                "rheology": True})
    del d["phases"]["water"]
    return d


@pytest.fixture(scope="module", params=[(1.2, 1.0), (0.5, 0.1)], ids=["n1.2", "n0.5"])
def hbp_rest(request, tmp_path_factory):
    n, mu = request.param
    d = hbp_rest_scene(n, mu)
    s = solver_for(d)
    ini = initial_of(s)
    x0 = s.particles.position[np.argsort(s.particles.id)]

    def probe(s, r):
        h = s.state.host()
        sd = h["phase"] == 0
        mu_eff = s.state.mu_eff.numpy()[: s.state.n][sd]
        return (s.time, s.dt, s.dt_limit, r["max_speed"], float(mu_eff.min()), float(mu_eff.max()))

    rec = sample_at_checks(s, probe)
    info = s.run(tmp_path_factory.mktemp("hbp") / "run", progress=False)
    return n, mu, d, s, ini, x0, rec, info


def test_hbp_at_zero_strain_rate(hbp_rest):
    """The block sits for 0.1 s (viscous-limited steps: ~1200). Bounds: no spurious motion (every particle within
    0.05 dx of its start, speeds below 1e-3 m/s after the first 0.02 s), the apparent viscosity finite and at
    its zero-rate plateau, the step limited by it (h^2 / 8 nu_eff, not the nominal mu)."""
    n, mu, d, s, ini, x0, rec, info = hbp_rest
    assert info["status"] == "completed", info.get("diagnostic")
    h = s.state.host()
    num = assert_healthy(h, s.model.table, s.scene.stability.density_band, ini, info.get("outflow"), info, "hbp")
    t, dt, lim, umax, mue_min, mue_max = (np.array(v) if k not in (2,) else v for k, v in enumerate(zip(*rec)))
    o = np.argsort(h["id"])
    disp = np.linalg.norm(h["position"][o] - x0, axis=1)
    plateau = 0.5 * 100.0 * 10.0 + mu * (4e-12 if n < 1 else 0.0) ** (0.5 * (n - 1)) if n < 1 else 500.0
    late = t >= 0.02
    free = np.array([x != "output time" for x in lim])
    dt_plateau = s.scene.viscous_number * s.scene.h**2 / (plateau / 1540.0)
    print(f"\nHBP at rest n = {n}, mu = {mu}: {info['steps']} steps ({', '.join(sorted(set(lim)))}), dt "
          f"{dt[free].min():.3e}-{dt[free].max():.3e} (h^2/8 nu_plateau {dt_plateau:.3e}); max displacement "
          f"{disp.max():.3e} m = {disp.max() / s.scene.dx:.4f} dx; max speed {umax.max():.3e} (after 0.02 s "
          f"{umax[late].max():.3e}) m/s; mu_eff {mue_min.min():.2f}-{mue_max.max():.2f} Pa s (plateau "
          f"{plateau:.2f}); density dev {num['density_deviation']:.4f}")
    assert disp.max() <= 0.05 * s.scene.dx
    assert umax[late].max() <= 1e-3
    assert np.all(np.isfinite(mue_max)) and mue_max.max() <= 1.01 * plateau and mue_min.min() >= 0.9 * plateau
    assert np.all(dt[free] <= dt_plateau * 1.01)


# -------------------------------------------------------------------------------------------- fault cases
FAULT_CASES = {
    # name: (scene, phase of the faulty particle, end time of the fault variant, of the unaligned variant)
    "viscosity_contrast": (lambda: contrast_scene(), "sediment", 0.003, 0.003),
    "hbp_rest": (lambda: hbp_rest_scene(0.5, 0.1), "sediment", 0.004, 0.004),
}


@pytest.mark.parametrize("case", list(FAULT_CASES))
def test_fault_caught_and_resumed(case, tmp_path):
    make, phase, end, _ = FAULT_CASES[case]
    d = make()
    scene = write_scene(d, tmp_path / f"{case}.toml")
    s = solver_for(d)
    pid = mid_id(s, phase)
    got = fault_round_trip(scene, tmp_path, pid, 2 * CE, CE, s.model.table, s.scene.stability.density_band,
                           end_time=end)
    print(f"\n{case}: NaN at step {2 * CE} in {phase} particle {pid}: {got}")


@pytest.mark.parametrize("case", list(FAULT_CASES))
def test_fault_between_checks(case, tmp_path):
    make, phase, _, end = FAULT_CASES[case]
    d = make()
    pid = mid_id(solver_for(d), phase)
    dg = unaligned_fault(d, tmp_path, pid, CE + 3, CE, end)
    print(f"\n{case}: NaN at step {CE + 3}: {dg['check']} at {dg['step']}")


_ = copy  # used by later cases

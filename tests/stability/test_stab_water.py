"""Stability cases of one liquid (issue 7): long rest, dry-bed front, outflow through an open side, float32 far
from the origin. Each asserts the common checks (stab_common: finite, density band, exact mass per phase) and
its own bound; each also runs with an injected NaN (aligned with a monitor check: CLI exit 3, run.json, resume;
and between two checks: the monitor's latency)."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
from references import front_errors, martin_moyce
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

CE = 10  # stability.check_every of every case here
A = 0.05715  # dambreak2d column width a (height 2a)
G = 9.81


# ------------------------------------------------------------------------------------------------ scenes
def rest_tank(H: float = 0.2, dx: float = 0.02, end: float = 0.5) -> dict:
    """hydrostatic2d shrunk to an H x H column (c0 = 10 x 2 sqrt(gH) = 28 m/s: a sound crossing H / c0 = 7 ms)."""
    d = scene_dict("hydrostatic2d", [f"scene.dx={dx}", f"scene.end_time={end}", f"stability.check_every={CE}",
                                     f"output.snapshot_interval={end / 2}", f"output.gauge_interval={end / 10}"])
    d["fluid"][0]["max"] = [H, H]
    d["walls"][0]["max"] = [H, H + 0.05]
    d["domain"]["max"] = [H + 0.05, H + 0.1]
    d["gauges"][0]["position"] = [H / 2]
    d["probes"] = [{"name": "bed", "position": [H / 2, 0.0]}]
    return d


def dam(dx: float = A / 8, end: float = 0.15, length: float = 0.5, open_x: bool = False) -> dict:
    """dambreak2d at a coarse dx (8 particles across a); with open_x the floor ends at x = length, the x+ side of
    the domain, which is open."""
    d = scene_dict("dambreak2d", [f"scene.dx={dx}", f"scene.end_time={end}", f"stability.check_every={CE}",
                                  f"output.snapshot_interval={end / 2}", f"output.gauge_interval={end / 20}"])
    d["walls"][0]["max"] = [length, 0.18]
    d["domain"]["max"] = [length + 0.04, 0.2]  # walls of 3 dx beyond the tank face stay inside
    if open_x:
        d["walls"][0]["sides"] = ["x-", "y-"]
        d["domain"]["max"] = [length, 0.2]
        d["domain"]["open"] = ["x+"]
    return d


def translated(d: dict, off: float) -> dict:
    """The same scene moved by `off` along x (a multiple of dx: the same lattice)."""
    d = copy.deepcopy(d)
    for t in [d["domain"], *d["fluid"], *d["walls"]]:
        t["min"][0] += off
        t["max"][0] += off
    for g in d.get("gauges", []):
        g["position"][0] += off
    for p in d.get("probes", []):
        p["position"][0] += off
    return d


def mid_fluid_id(s) -> int:
    n_fluid = int(np.sum(s.model.table.mobile[s.particles.phase] > 0))
    return n_fluid // 2


# -------------------------------------------------------------------------------------------- long rest
@pytest.fixture(scope="module")
def rest(tmp_path_factory):
    d = rest_tank()
    s = solver_for(d)
    ini = initial_of(s)
    ke = sample_at_checks(s, lambda s, r: (s.time, r["kinetic_energy"], r["max_speed"]))
    info = s.run(tmp_path_factory.mktemp("rest") / "run", progress=False)
    return d, s, ini, np.array(ke), info


def test_long_rest(rest):
    """A 0.2 m column at rest for 0.5 s = 70 sound-crossing times (1560 steps). Measured on the dev VM: KE peaks
    at 4.8e-5 J = 6.1e-7 m g H in the start-up transient and decays to 1.05e-5 J = 1.3e-7 m g H (max speed
    2 mm/s, 1.4e-3 sqrt(gH)). Without delta-SPH the end value is 5.5e-5 J, with the uncorrected (Molteni) delta
    term 3.5e-5 J. Bounds: KE <= 1.2e-6 m g H throughout, <= 2.5e-7 m g H over the last fifth."""
    d, s, ini, ke, info = rest
    assert info["status"] == "completed", info.get("diagnostic")
    h = s.state.host()
    assert_healthy(h, s.model.table, s.scene.stability.density_band, ini, info.get("outflow"), info, "long rest")
    H = 0.2
    m = s.model.table.mass[0] * ini["counts"]["water"]
    crossings = s.time / (H / s.model.table.c0[0])
    scale = m * G * H
    late = ke[:, 0] >= 0.8 * s.time
    print(f"\nlong rest: {info['steps']} steps, {crossings:.0f} sound crossings; KE max {ke[:, 1].max():.3e} J "
          f"({ke[:, 1].max() / scale:.2e} mgH), last fifth max {ke[late, 1].max():.3e} J "
          f"({ke[late, 1].max() / scale:.2e} mgH), end {ke[-1, 1]:.3e} J; max speed {ke[:, 2].max():.3e} m/s")
    assert crossings >= 50
    assert ke[:, 1].max() <= 1.2e-6 * scale
    assert ke[late, 1].max() <= 2.5e-7 * scale
    assert ke[late, 2].max() <= 5e-3 * math.sqrt(G * H)


# ----------------------------------------------------------------------------------------- dry-bed front
@pytest.fixture(scope="module")
def front(tmp_path_factory):
    d = dam()
    s = solver_for(d)
    ini = initial_of(s)
    two_h = 2 * s.scene.h

    def tip(s, r):
        h = s.state.host()
        w = h["phase"] == 0
        x = h["position"][w]
        k = int(np.argmax(x[:, 0]))
        nb = int(np.sum(np.sum((x - x[k]) ** 2, axis=1) < two_h**2)) - 1  # water neighbours of the tip
        e = r["kinetic_energy"] + r["potential_energy"]
        return (s.time, float(x[k, 0]), nb, float(h["density"][w][k]), float(np.linalg.norm(h["velocity"][w][k])),
                r["max_speed"], e, r["max_density_deviation"])

    rec = sample_at_checks(s, tip)
    info = s.run(tmp_path_factory.mktemp("front") / "run", progress=False)
    return d, s, ini, np.array(rec), info


def test_dry_bed_front(front):
    """Martin & Moyce dam break at a / 8 (128 water particles) to T = t sqrt(2g/a) = 2.78 over a dry bed (1000
    steps). Measured on the dev VM: the tip particle has 5-13 water neighbours after T = 0.5, its density stays
    within 0.22 % of rho0; Z(2.78) = 3.33, 0-2.8 % ahead of the 1952 data and 0.12 behind Ritter at its closest;
    max speed 1.55 m/s = 0.73 x the Ritter front speed 2 sqrt(g 2a); total energy grows by at most 2.3e-3 J =
    6.4e-4 m g a after the first check (session 17: 4-13 neighbours, errors at the four data points T <= 2.78 of
    +0.3, +2.9, +1.8, +0.8 %, 1.3 % after dT = 0.03). Bounds: Z <= 1 + 2T + 0.05 (Ritter); |Z / Z_MM - 1| <= 15 %
    along the run and at the data points, <= 5 % after one fitted time offset |dT| <= 0.4 (the experiment's release
    took a finite time); tip density within 2 %; speed <= the Ritter front speed; energy growth <= 2e-3 m g a (a
    dam break only dissipates). (This replaced test_dambreak's unshifted a / 20 front, which asserted the same
    bounds less strictly; the a / 20 front is still held to the data with shifting, test_dambreak.)"""
    d, s, ini, rec, info = front
    assert info["status"] == "completed", info.get("diagnostic")
    h = s.state.host()
    band = s.scene.stability.density_band
    num = assert_healthy(h, s.model.table, band, ini, info.get("outflow"), info, "dry-bed front")
    t, xf, nb, rho_tip, u_tip, umax, e, dev = rec.T
    T = t * math.sqrt(2 * G / A)
    Z = xf / A
    u_ritter = 2 * math.sqrt(G * 2 * A)
    MM = martin_moyce(T[-1])  # reference/martin_moyce_1952: the data points within the run
    assert len(MM) >= 4
    mm = np.interp(T, MM[:, 0], MM[:, 1])
    ok = (T >= MM[0, 0]) & (T <= MM[-1, 0])
    raw, fitted, shift = front_errors(T, Z, T[-1])
    e0 = e[0]
    m = s.model.table.mass[0] * ini["counts"]["water"]
    print(f"\ndry-bed front: {info['steps']} steps to T = {T[-1]:.2f}; Z(T_end) = {Z[-1]:.3f} (Ritter "
          f"{1 + 2 * T[-1]:.3f}); max Z - (1 + 2T) = {np.max(Z - 1 - 2 * T):.3f}; "
          f"tip neighbours {int(nb[T > 0.5].min())}-{int(nb[T > 0.5].max())}; "
          f"tip density dev {np.max(np.abs(rho_tip / 1000 - 1)):.4f}; max speed {umax.max():.3f} m/s "
          f"({umax.max() / u_ritter:.3f} Ritter); Z / MM - 1 in [{np.min(Z[ok] / mm[ok] - 1):.3f}, "
          f"{np.max(Z[ok] / mm[ok] - 1):.3f}], at the data points {np.round(raw, 3)}, {fitted:.3f} after dT = "
          f"{shift:.2f}; energy growth {np.max(e - e0):.3e} J (m g a = "
          f"{m * G * A:.3e} J); final density dev {num['density_deviation']:.4f}")
    assert np.all(Z <= 1 + 2 * T + 0.05)
    assert np.all(np.abs(Z[ok] / mm[ok] - 1) <= 0.15)
    assert np.all(np.abs(raw) <= 0.15) and fitted <= 0.05  # within 5 % of every data point after one release delay
    assert np.all(np.abs(rho_tip / 1000.0 - 1) <= 0.02)
    assert np.all(nb[T > 0.5] >= 1)  # the tip is part of the front, not a lone particle ahead of it
    assert umax.max() <= u_ritter
    assert np.max(e - e0) <= 2e-3 * m * G * A


# ------------------------------------------------------------------------------------ open-side outflow
@pytest.fixture(scope="module")
def outflow(tmp_path_factory):
    d = dam(length=0.15, end=0.25, open_x=True)
    s = solver_for(d)
    ini = initial_of(s)
    info = s.run(tmp_path_factory.mktemp("outflow") / "run", progress=False)
    return d, s, ini, info


def test_outflow_through_open_side(outflow):
    """The dam break (dx = a / 8) runs off the end of a 0.15 m floor through the open x+ side for 0.25 s (1320
    steps): the particles beyond it are removed and counted, the rest is conserved exactly, nothing remains
    outside the domain. Measured on the dev VM: 51 of the 128 water particles (2.60 of 6.53 kg) leave, no wall
    particle; densities within 0.42 %. Bounds: at least 20 % and not all of the water leaves; exactly the
    counted particles (ids) are gone; the counted mass is their count times the particle mass."""
    d, s, ini, info = outflow
    assert info["status"] == "completed", info.get("diagnostic")
    h = s.state.host()
    num = assert_healthy(h, s.model.table, s.scene.stability.density_band, ini, info["outflow"], info, "outflow")
    gone = info["outflow"].get("water", 0)
    print(f"\noutflow: {gone} of {ini['counts']['water']} water particles left through x+ "
          f"({info['outflow_mass'].get('water', 0.0):.4f} kg of {info['mass_initial']['water']:.4f}); walls "
          f"{info['outflow'].get('wall', 0)}; density dev {num['density_deviation']:.4f}")
    assert 0.2 * ini["counts"]["water"] <= gone < ini["counts"]["water"]
    assert info["outflow"].get("wall", 0) == 0
    assert info["outflow_mass"].get("water", 0.0) == pytest.approx(gone * s.model.table.mass[0], rel=1e-12)
    assert np.all(h["position"][:, 0] <= d["domain"]["max"][0])
    removed = np.setdiff1d(ini["ids"], h["id"])
    assert len(removed) == gone


def test_closed_side_is_a_failure(tmp_path):
    """The same flow without the open side: leaving through a closed side stops the run (left_domain; measured:
    at step 800, t = 0.12 s), naming particles beyond the side."""
    d = dam(length=0.15, end=0.25, open_x=True)
    del d["domain"]["open"]
    s = solver_for(d)
    info = s.run(tmp_path / "run", progress=False)
    assert info["status"] == "unstable"
    dg = info["diagnostic"]
    assert dg["check"] == "left_domain", dg
    assert all(w["position"][0] > d["domain"]["max"][0] for w in dg["worst"])
    print(f"\nclosed side: left_domain at step {dg['step']}, t = {dg['time']:.4f} s")


# ---------------------------------------------------------------------------------------- float32 far
@pytest.fixture(scope="module")
def far(tmp_path_factory):
    base = tmp_path_factory.mktemp("far")
    dx = 0.0075  # 30 m = 4000 dx: the translated lattice is the same lattice
    d0 = dam(dx=dx, end=0.05)
    d1 = translated(d0, 4000 * dx)
    out = []
    for k, d in enumerate((d0, d1)):
        s = solver_for(d)
        ini = initial_of(s)
        info = s.run(base / f"r{k}", progress=False)
        out.append((d, s, ini, info))
    return out


def test_float32_far_from_origin(far):
    """dambreak2d at dx = 7.5 mm for 0.05 s (320 steps), and the same scene 30 m (4000 dx) along x. Measured on
    the dev VM: positions relative to the domain origin agree to 2e-14 m, velocities and pressures bit for bit.
    Bounds: positions within 3e-8 m (half a float32 ulp at 0.5 m), velocities within 1e-5 m/s, pressures within
    1e-5 of the largest. Rounding the working positions to float32 at 30 m (ulp 1.9e-6 m) instead moves them by
    3.2e-7 m, the velocities by 4.5e-5 m/s and the pressures by 1.2e-4 in the same 320 steps."""
    res = []
    for d, s, ini, info in far:
        assert info["status"] == "completed", info.get("diagnostic")
        h = s.state.host()
        assert_healthy(h, s.model.table, s.scene.stability.density_band, ini, info.get("outflow"), info, "far")
        o = np.argsort(h["id"])
        res.append({k: v[o] for k, v in h.items()} | {"origin": np.array(d["domain"]["min"]),
                                                     "steps": info["steps"], "time": info["simulated_time"]})
    a, b = res
    assert np.array_equal(a["id"], b["id"])
    ra, rb = a["position"] - a["origin"], b["position"] - b["origin"]
    dpos = float(np.max(np.abs(ra - rb)))
    dvel = float(np.max(np.abs(a["velocity"] - b["velocity"])))
    dp = float(np.max(np.abs(a["pressure"] - b["pressure"])) / np.max(np.abs(a["pressure"])))
    moved = float(np.max(np.linalg.norm(a["position"] - np.asarray(solver_for(far[0][0]).particles.position)[
        np.argsort(far[0][1].particles.id)], axis=1)))
    print(f"\nfloat32 far: steps {a['steps']} / {b['steps']}, max |dx_rel| = {dpos:.3e} m, max |du| = {dvel:.3e} m/s, "
          f"max |dp| / p_max = {dp:.3e}; particles moved up to {moved:.3f} m")
    assert a["steps"] == b["steps"] and a["time"] == pytest.approx(b["time"], rel=1e-12)
    assert moved > 0.01  # the flow did move
    assert dpos <= 3e-8  # half a float32 ulp at 0.5 m
    assert dvel <= 1e-5
    assert dp <= 1e-5


# -------------------------------------------------------------------------------------- injected faults
FAULT_CASES = {
    # name: (scene, end time of the fault variant [s], end time of the unaligned variant)
    "long_rest": (lambda: rest_tank(), 0.015, 0.006),
    "dry_bed_front": (lambda: dam(), 0.008, 0.003),
    "outflow": (lambda: dam(length=0.15, end=0.25, open_x=True), 0.008, 0.003),
    "float32_far": (lambda: translated(dam(dx=0.0075, end=0.05), 30.0), 0.008, 0.003),
}


@pytest.mark.parametrize("case", list(FAULT_CASES))
def test_fault_caught_and_resumed(case, tmp_path):
    make, end, _ = FAULT_CASES[case]
    d = make()
    scene = write_scene(d, tmp_path / f"{case}.toml")
    s = solver_for(d)
    pid = mid_fluid_id(s)
    got = fault_round_trip(scene, tmp_path, pid, 2 * CE, CE, s.model.table, s.scene.stability.density_band,
                           end_time=end)
    print(f"\n{case}: NaN at step {2 * CE} in particle {pid}: {got}")


@pytest.mark.parametrize("case", list(FAULT_CASES))
def test_fault_between_checks(case, tmp_path):
    make, _, end = FAULT_CASES[case]
    d = make()
    pid = mid_fluid_id(solver_for(d))
    dg = unaligned_fault(d, tmp_path, pid, CE + 3, CE, end)
    print(f"\n{case}: NaN at step {CE + 3}: {dg['check']} at {dg['step']}")


def test_cli_process_exits_3(tmp_path):
    """The same through a real `python -m scourhpc run` process: exit status 3, the reason on stderr."""
    from stab_common import cli_subprocess, run_json

    d = rest_tank()
    scene = write_scene(d, tmp_path / "rest.toml")
    r = cli_subprocess(["run", str(scene), "--device", "cpu", "--out", str(tmp_path / "run"), "--no-progress",
                        "--end-time", "0.015"], fault=f"nan:{2 * CE}:50")
    assert r.returncode == 3, r.stderr
    assert "unstable at step 20" in r.stderr and "non-finite" in r.stderr
    assert run_json(tmp_path / "run")["status"] == "unstable"


@pytest.mark.parametrize("dx", [0.0028575, A / 8, 0.0075])
def test_validated_scene_starts_inside_its_domain(dx):
    """Whatever scene.validate accepts must not trip the closed-side guard at the first check: at t = 0 no
    particle lies outside the domain (walls included: the monitor counts them)."""
    d = scene_dict("dambreak2d", [f"scene.dx={dx}"])
    s = solver_for(d)
    out = s.monitor.reduce()["outside"]
    x = s.particles.position
    print(f"\ndambreak2d dx = {dx}: {out} particle(s) outside the domain at t = 0 (largest x {x[:, 0].max():.5f}, "
          f"domain max {d['domain']['max'][0]})")
    assert out == 0

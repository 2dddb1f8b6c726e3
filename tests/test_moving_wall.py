"""Moving box walls (walls[].velocity: a gate lifted at a speed) and walls a --set puts in (walls[].active): the
gate's particles move at exactly their prescribed velocity (float64 positions against v t), the water they held
runs out under them, and once past the domain's top they leave the run (run.json's outflow)."""

import json

import numpy as np
import pytest

from scourhpc.params import SceneError
from scourhpc.scene import validate
from scourhpc.solver import Solver

DX = 0.01
V = 2.0  # m/s upwards


def _scene(active: bool = True, end: float = 0.05) -> dict:
    return {
        "scene": {"name": "gate", "dim": 2, "dx": DX, "h_over_dx": 1.5, "end_time": end},
        "domain": {"min": [-0.05, -0.05], "max": [0.45, 0.2]},
        "phases": {"water": {"kind": "liquid", "rho0": 1000.0, "viscosity": 1e-3, "c0": "auto"}},
        "fluid": [{"phase": "water", "min": [0.0, 0.0], "max": [0.1, 0.1]}],
        "walls": [{"type": "tank", "name": "tank", "min": [0.0, 0.0], "max": [0.4, 0.15]},
                  {"type": "box", "name": "gate", "min": [0.1, 0.0], "max": [0.13, 0.15], "velocity": [0.0, V],
                   "active": active}],
        "output": {"gauge_interval": 0.01, "snapshot_interval": 1.0},
        "physics": {"viscosity": "artificial", "delta_sph": 0.1},
    }


def _gate(h: dict, ids: np.ndarray) -> np.ndarray:
    return np.isin(h["id"], ids)


def test_an_inactive_wall_is_not_built():
    on, off = Solver(validate(_scene(True)), "cpu"), Solver(validate(_scene(False)), "cpu")
    assert on.particles.n - off.particles.n == 3 * 15  # 3 x 15 lattice nodes of the gate
    assert [w.name for w in validate(_scene(False)).walls] == ["tank"]


def test_the_gate_moves_at_its_velocity_and_the_water_runs_under_it():
    s = Solver(validate(_scene()), "cpu")
    h0 = s.state.host()
    wall = s.model.table.wall_index
    moving = (h0["phase"] == wall) & (h0["velocity"][:, 1] > 0)
    ids = h0["id"][moving]
    y0 = dict(zip(h0["id"][moving], h0["position"][moving, 1]))
    x0 = dict(zip(h0["id"][moving], h0["position"][moving, 0]))
    while s.time < 0.06:
        s.step()
    h = s.state.host()
    g = _gate(h, ids)
    dy = h["position"][g, 1] - np.array([y0[i] for i in h["id"][g]])
    np.testing.assert_allclose(dy, V * s.time, rtol=1e-9)  # every step moves it by v dt, in float64
    np.testing.assert_array_equal(h["position"][g, 0], [x0[i] for i in h["id"][g]])
    water = h["phase"] == 0
    assert h["position"][water, 0].max() > 0.11  # the water runs under the lifted gate (its face at 0.10) ...
    d = _scene()
    d["walls"][1]["velocity"] = [0.0, 0.0]
    held = Solver(validate(d), "cpu")
    while held.time < 0.06:
        held.step()
    hh = held.state.host()
    assert hh["position"][hh["phase"] == 0, 0].max() < 0.1  # ... which, at rest, holds it


def test_the_gate_leaves_the_run_past_the_top(tmp_path):
    s = Solver(validate(_scene(end=0.12)), "cpu")
    info = s.run(tmp_path / "run", progress=False)
    assert info["status"] == "completed"
    # the gate's bottom rose 0.24 m: every gate particle (y < 0.15 at the start) is past the top (0.2)
    assert info["outflow"].get("wall") == 3 * 15, info["outflow"]
    run = json.loads((tmp_path / "run" / "run.json").read_text())
    assert run["outflow"]["wall"] == 45


def test_a_moving_tank_is_refused():
    d = _scene()
    d["walls"][0]["velocity"] = [1.0, 0.0]
    with pytest.raises(SceneError, match="a tank does not move"):
        validate(d)

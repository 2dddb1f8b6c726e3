"""Malformed scenes: each gives one clear message naming the key, and `scourhpc check` exits 2."""

import copy
import subprocess
import sys

import pytest
import tomli_w

from scourhpc.scene import DELETE, SceneError, load_scene_dict, set_key, validate

BASE = load_scene_dict("dambreak2d")


def _set(d, path, value):
    d = copy.deepcopy(d)
    set_key(d, path, value)
    return d


CASES = [
    ("scene.dx", -0.01, "scene.dx = -0.01: must be > 0"),
    ("scene.dx", 0.0, "scene.dx = 0.0: must be > 0"),
    ("scene.dx", "fine", "scene.dx: expected a number, got str"),
    ("scene.dim", 4, "scene.dim: '4' is not one of 2, 3"),
    ("scene.end_time", DELETE, "scene.end_time: missing"),
    ("scene.colour", "blue", "scene.colour: unknown key"),
    ("scene.h_over_dx", 5.0, "scene.h_over_dx = 5.0: use a value in [1, 3]"),
    ("scene.courant", 1.5, "scene.courant = 1.5: must be <= 1"),
    ("scene.gravity", [0.0, -9.81, 0.0], "scene.gravity: expected a list of 2 numbers"),
    ("domain.max", [-1.0, 0.2], "domain.max: domain max[0] = -1.0 must exceed min[0]"),
    ("phases.water.kind", "gas", "phases.water.kind: 'gas' is not one of liquid, sediment"),
    ("phases.water.rho0", -1000.0, "phases.water.rho0 = -1000.0: must be > 0"),
    ("phases.water.gamma", 9.0, "phases.water.gamma = 9.0: the polytropic index must lie in [1, 7]"),
    ("phases.water.c0", "fast", "phases.water.c0 = 'fast': give a speed in m/s or \"auto\""),
    ("phases.water.viscosity", True, "phases.water.viscosity: expected a number, got a boolean"),
    ("fluid.0.phase", "oil", "fluid[0].phase = 'oil': no such phase"),
    ("fluid.0.max", [2.0, 0.1143], "fluid[0]: block (0.0, 0.0)..(2.0, 0.1143) lies outside the domain"),
    ("fluid.0.min", [-0.01, 0.0], "fluid[0] crosses the wall of tank 'flume' on side x-"),
    ("walls.0.type", "ramp", "walls[0].type: 'ramp' is not one of tank, box"),
    ("walls.0.sides", ["x-", "w+"], "walls[0].sides: 'w+' is not a side"),
    ("walls.0.max", [0.6, 0.18], "walls[0] (flume): its particles (with 3 layers of dx) reach outside the domain"),
    ("gauges.0.position", [0.1, 0.2], "gauges[0].position: expected a list of 1 numbers"),
    ("probes.0.position", [5.0, 0.01], "probes[0] (P_back) at (5.0, 0.01) is outside the domain"),
    ("physics.viscosity", "magic", "physics.viscosity: 'magic' is not one of laminar, artificial, none"),
    ("physics.seepage", True, "physics.seepage = true: this scene has no sediment phase"),
    ("physics.delta_sph", -0.1, "physics.delta_sph = -0.1: must be >= 0"),
    ("output.profile_times", [5.0], "output.profile_times: 5.0 must be a time in [0, scene.end_time"),
    ("output.gauge_interval", 0, "output.gauge_interval = 0.0: must be > 0"),
    ("physics.gradient_correction", "yes", "physics.gradient_correction: expected true/false, got str 'yes'"),
    ("physics.boundary", "mirror", "physics.boundary: 'mirror' is not one of dbc, mdbc"),
]


@pytest.mark.parametrize("path,value,message", CASES, ids=[c[0] + "=" + repr(c[1])[:12] for c in CASES])
def test_bad_scene_message(path, value, message):
    with pytest.raises(SceneError) as e:
        validate(_set(BASE, path, value))
    assert message in str(e.value)


def test_overlapping_fluid_and_obstacle():
    d = copy.deepcopy(BASE)
    d["walls"].append({"type": "box", "min": [0.02, 0.0], "max": [0.04, 0.03]})
    with pytest.raises(SceneError, match=r"fluid\[0\] overlaps the solid box"):
        validate(d)


def test_gradient_correction_needs_the_stress_form():
    d = _set(_set(BASE, "physics.viscosity", "artificial"), "physics.gradient_correction", True)
    with pytest.raises(SceneError, match="physics.gradient_correction = true corrects the strain rate"):
        validate(d)


def test_interface_viscosity_needs_two_phases():
    d = _set(BASE, "physics.interface_viscosity", True)  # one liquid phase
    with pytest.raises(SceneError, match="physics.interface_viscosity = true couples two phases"):
        validate(d)
    assert validate(BASE).physics.interface_viscosity is False


def test_unknown_table_and_bad_toml(tmp_path):
    d = copy.deepcopy(BASE)
    d["physic"] = {}
    with pytest.raises(SceneError, match="physic: unknown table"):
        validate(d)
    bad = tmp_path / "bad.toml"
    bad.write_text("[scene\nname = 1")
    from scourhpc.scene import load_scene

    with pytest.raises(SceneError, match="not valid TOML"):
        load_scene(str(bad))


@pytest.mark.parametrize("path,value,message", CASES[:3] + CASES[15:17])
def test_cli_exit_code_2_without_traceback(tmp_path, path, value, message):
    f = tmp_path / "scene.toml"
    f.write_text(tomli_w.dumps(_set(BASE, path, value)))
    r = subprocess.run([sys.executable, "-m", "scourhpc", "check", str(f)], capture_output=True, text=True)
    assert r.returncode == 2
    assert message in r.stderr
    assert "Traceback" not in r.stderr

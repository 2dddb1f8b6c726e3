"""Device steps (solver.py): the time step taken on the device equals the host's eq. 3.9, and a run stepped
without host reads follows the host-stepped run."""

from __future__ import annotations

import math

import numpy as np
import pytest
import warp as wp
from references import assert_scene_mass

from scourhpc.kernels.reduce import DT_CODES, select_dt
from scourhpc.scene import load_scene
from scourhpc.solver import Solver


@pytest.mark.parametrize("fm, nu_static, measured, t_left", [
    ((4.0e2, 0.0, 0.0), 1e-6, 0, math.inf),      # force limit
    ((1e-8, 0.0, 0.0), 0.0, 0, math.inf),        # sound limit
    ((1.0, 3.0e-3, 0.0), 1e-6, 1, math.inf),     # measured (HBP) viscosity
    ((0.0, 0.0, 2.0), 0.0, 1, 1e-7),             # output-time cap; non-finite count carried
])
def test_select_dt_matches_host_limits(fm, nu_static, measured, t_left):
    scene = load_scene("hydrostatic2d")
    s = Solver(scene, "cpu")
    m = s.model
    m.nu_max = nu_static
    fmax = wp.array(np.array(fm, np.float32), dtype=float, device="cpu")
    dts = wp.zeros(1, dtype=float, device="cpu")
    t0 = 0.25
    clock = wp.array(np.array([t0, t0 + t_left, math.inf, 0.0, 0.0, 0.0, 0.0]), dtype=wp.float64, device="cpu")
    wp.launch(select_dt, 1, inputs=[fmax, scene.h, scene.courant, scene.viscous_number, m.c_max, m.nu_max,
                                    measured], outputs=[dts, clock], device="cpu")
    # host reference (Model.dt_limits, float64) from the float32 maxima
    f32 = np.array(fm, np.float32).astype(np.float64)
    lim = m.dt_limits(math.sqrt(f32[0]), f32[1] if measured else None)
    name = min(lim, key=lim.get)
    dt = lim[name]
    if t_left < dt:
        dt, name = t_left, "output time"
    c = clock.numpy()
    assert dts.numpy()[0] == np.float32(dt)
    assert DT_CODES[int(c[5])] == name
    assert c[0] == t0 + float(np.float32(dt))
    assert c[3] == f32[2]
    assert (c[2] == math.inf) == (name == "output time")


@pytest.mark.parametrize("name, sets", [
    ("dambreak2d", ["scene.end_time=0.03"]),
    ("sediment_collapse2d", ["scene.dx=0.01", "scene.end_time=0.01", "output.profile_times=[]"]),
])
def test_device_steps_follow_host_steps(name, sets, tmp_path, monkeypatch):
    """No output time inside the run: both runs take the same float32 dt every step (the host's from float64
    limits, the device's in the same float64 arithmetic), so they agree to the rounding of the time sum that
    caps the last step."""
    out = {}
    sets = sets + ["output.gauge_interval=100.0", "output.snapshot_interval=100.0"]
    for mode in ("off", "plain"):
        monkeypatch.setenv("SCOURHPC_DEVICE_STEPS", mode)
        s = Solver(load_scene(name, sets), "cpu")
        info = s.run(tmp_path / mode, progress=False)
        assert info["status"] == "completed"
        if mode == "plain":
            assert info["time_per_pass"]["device_steps"] > 0  # the chunks did run
            assert_scene_mass(info, s.scene)
        h = s.state.host()
        k = np.argsort(h["id"])
        out[mode] = (s.time, h["position"][k], h["velocity"][k])
    assert out["plain"][0] == pytest.approx(out["off"][0], abs=1e-12)
    assert np.max(np.abs(out["plain"][1] - out["off"][1])) < 1e-9
    assert np.max(np.abs(out["plain"][2] - out["off"][2])) < 1e-6


def test_auto_mode_takes_the_graph_where_it_was_measured_to_win(monkeypatch):
    """auto: the graph for sediment plans on CUDA (BENCHMARKS.md, H100), off for water plans and on the CPU."""
    from scourhpc.stepper import device_steps_mode

    monkeypatch.delenv("SCOURHPC_DEVICE_STEPS", raising=False)
    assert device_steps_mode("cuda:0", sediment=True) == "graph"
    assert device_steps_mode("cuda:0", sediment=False) == "off"
    assert device_steps_mode("cpu", sediment=True) == "off"
    monkeypatch.setenv("SCOURHPC_DEVICE_STEPS", "graph")
    assert device_steps_mode("cpu", sediment=True) == "plain"

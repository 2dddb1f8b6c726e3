"""The leapfrog integrator (scene.integrator = "leapfrog", kernels/leapfrog.py; issue 25): its kernel against a
float64 reference, a still tank that stays still, dambreak2d against the predictor-corrector, a resumed run and a
2-rank run bit for bit against one run on one rank, and the plans it refuses."""

import numpy as np
import pytest
import warp as wp
from test_parallel import assert_identical, compare_runs, mpi, mpirun, run_json

from scourhpc.kernels.leapfrog import leapfrog, leapfrog_np
from scourhpc.kernels.rows import PhaseRow
from scourhpc.params import SceneError
from scourhpc.scene import load_scene
from scourhpc.solver import Solver

LEAP = ["--set", 'scene.integrator="leapfrog"']


@pytest.mark.parametrize("start", [0, 1])
def test_kernel_matches_the_float64_reference(start):
    rng = np.random.default_rng(start)
    n = 64
    mobile = (np.arange(n) % 4 != 0).astype(float)  # every fourth a wall
    x, u, uh = rng.normal(size=(n, 3)), rng.normal(size=(n, 3)), rng.normal(size=(n, 3))
    rho, rh, d = 1000 + rng.normal(size=n), 1000 + rng.normal(size=n), rng.normal(size=n) * 100
    a = rng.normal(size=(n, 3)) * 10
    dt = 1e-3
    rows = []
    for m in (1.0, 0.0):
        r = PhaseRow()
        r.mobile, r.rho0, r.b, r.gamma, r.rho_min = m, 1000.0, 1e5, 7.0, 1000.0 if m == 0 else 0.0
        rows.append(r)
    phase = np.where(mobile > 0, 0, 1).astype(np.int32)
    f3 = lambda v: wp.array(v.astype(np.float32), dtype=wp.vec3)  # noqa: E731
    posd = wp.array(x, dtype=wp.vec3d)
    pos = wp.zeros(n, dtype=wp.vec4)
    vel = wp.array(np.c_[u, np.zeros(n)].astype(np.float32), dtype=wp.vec4)
    rhod = wp.array(rho, dtype=wp.float64)
    vh, rhh = f3(uh), wp.array(rh, dtype=wp.float64)
    wp.launch(leapfrog, n, inputs=[posd, pos, vel, wp.array(phase), wp.array(rows, dtype=PhaseRow), f3(a),
                                   wp.array(d.astype(np.float32)), wp.array([dt], dtype=float), wp.vec3d(0, 0, 0),
                                   wp.float64(0.0), rhod, vh, rhh, start], device="cpu")
    u32, a32, uh32 = (v.astype(np.float32).astype(np.float64) for v in (u, a, uh))
    xe, ue, re, uhe, rhe = leapfrog_np(x, u32, uh32, rho, rh, a32, d.astype(np.float32), dt, start, mobile,
                                       np.where(mobile > 0, 0.0, 1000.0))
    np.testing.assert_allclose(posd.numpy(), xe, rtol=0, atol=1e-9)
    np.testing.assert_allclose(vel.numpy()[:, :3], ue, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(rhod.numpy(), re, rtol=1e-9)
    np.testing.assert_allclose(vh.numpy(), uhe, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(rhh.numpy(), rhe, rtol=1e-9)
    walls = mobile == 0
    np.testing.assert_array_equal(vel.numpy()[walls, :3], u32[walls])  # walls keep their prescribed velocity


def test_a_still_tank_stays_still():
    s = Solver(load_scene("hydrostatic2d", ['scene.integrator="leapfrog"', "scene.dx=0.02"]), "cpu")
    for _ in range(300):
        s.step()
    d = s.diagnostics()
    assert d["max_speed"] < 0.05 and d["max_density_deviation"] < 0.01, d


def test_dambreak_follows_the_predictor_corrector():
    """dambreak2d (laminar, delta-SPH) to t = 0.05 s: the leapfrog's front and energies within a few percent of
    the predictor-corrector's, at half the evaluations."""
    runs = {}
    for integ in ("predictor_corrector", "leapfrog"):
        s = Solver(load_scene("dambreak2d", [f'scene.integrator="{integ}"']), "cpu")
        while s.time < 0.05:
            s.step(0.05 - s.time)
        h = s.state.host()
        runs[integ] = (h["position"][h["phase"] == 0, 0].max(), s.diagnostics(), s.timer.total)
    (x_pc, d_pc, t_pc), (x_lf, d_lf, t_lf) = runs["predictor_corrector"], runs["leapfrog"]
    assert abs(x_lf - x_pc) < 0.02 * x_pc
    assert abs(d_lf["kinetic_energy"] - d_pc["kinetic_energy"]) < 0.03 * d_pc["kinetic_energy"]
    assert t_lf["rates"] < 0.75 * t_pc["rates"]  # one rates pass per step, not two


def test_a_resumed_run_is_bit_for_bit(tmp_path):
    args = ["dambreak2d", "--end-time", "0.012", "--set", "output.snapshot_interval=0.006", *LEAP]
    full = mpirun(1, tmp_path / "full", args)
    assert full.returncode == 0, full.stderr
    half = mpirun(1, tmp_path / "half", ["dambreak2d", "--end-time", "0.006", "--set",
                                          "output.snapshot_interval=0.006", *LEAP])
    assert half.returncode == 0, half.stderr
    res = mpirun(1, tmp_path / "res", [*args, "--resume", str(tmp_path / "half")])
    assert res.returncode == 0, res.stderr
    from test_parallel import by_id, snapshots
    a, _ = by_id(snapshots(tmp_path / "full")[-1])
    b, _ = by_id(snapshots(tmp_path / "res")[-1])
    for k in ("position", "velocity", "density", "velocity_half", "density_half"):
        assert np.array_equal(a[k], b[k]), k


@mpi
@pytest.mark.mpi
def test_two_ranks_match_one(tmp_path):
    args = ["dambreak2d", "--end-time", "0.012", "--set", "output.snapshot_interval=0.006", *LEAP]
    for n in (1, 2):
        r = mpirun(n, tmp_path / f"n{n}", args)
        assert r.returncode == 0, r.stdout + r.stderr
    assert run_json(tmp_path / "n2")["steps"] == run_json(tmp_path / "n1")["steps"] > 100
    assert_identical(compare_runs(tmp_path / "n1", tmp_path / "n2"))


def test_sediment_plans_are_refused():
    with pytest.raises(SceneError, match="leapfrog"):
        load_scene("erodible_dambreak2d", ['scene.integrator="leapfrog"'])

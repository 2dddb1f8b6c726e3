"""Mirror-pressure walls (physics.boundary = "mdbc", effects/mirror_boundary.py): the wall pressure is the fluid's
linear fit at the mirror point extrapolated to the wall particle, and fluid arriving on a dry wall lies on it
(plain DBC walls that start dry hold it ~1.6 dx off, the gap that kept sediment_collapse2d from coming to rest)."""

import numpy as np
import pytest
import warp as wp

from scourhpc.effects.eos import tait_b, tait_density, tait_density_np, tait_pressure_np
from scourhpc.effects.mirror_boundary import wall_pressure_np, wall_pressure_value
from scourhpc.plan import resolve
from scourhpc.scene import SceneError, validate
from scourhpc.solver import Solver


@wp.kernel
def _fit(xm: wp.array(dtype=wp.vec3), xw: wp.array(dtype=wp.vec3), xj: wp.array(dtype=wp.vec3),
         pj: wp.array(dtype=float), wj: wp.array(dtype=float), h: float, head: float, out: wp.array(dtype=float)):
    s0 = wp.vec2()
    sd = wp.vec3()
    sdd = wp.mat33()
    spd = wp.vec3()
    lo = float(1.0e30)
    hi = float(-1.0e30)
    for j in range(xj.shape[0]):
        d = (xj[j] - xm[0]) / h
        s0 += wp.vec2(wj[j] * pj[j], wj[j])
        sd += wj[j] * d
        sdd += wj[j] * wp.outer(d, d)
        spd += (wj[j] * pj[j]) * d
        lo = wp.min(lo, pj[j])
        hi = wp.max(hi, pj[j])
    out[0] = wall_pressure_value(s0, sd, sdd, spd, (xw[0] - xm[0]) / h, lo, hi, head)


def _warp_fit(xm, xw, xj, pj, wj, h, head) -> float:
    z = np.zeros((len(xj), 1))
    arr = [wp.array(np.hstack([np.atleast_2d(a), np.zeros((np.atleast_2d(a).shape[0], 1))]), dtype=wp.vec3)
           for a in (xm, xw)]
    out = wp.zeros(1, dtype=float)
    wp.launch(_fit, 1, inputs=[*arr, wp.array(np.hstack([xj, z]), dtype=wp.vec3), wp.array(pj, dtype=float),
                               wp.array(wj, dtype=float), h, head], outputs=[out])
    return float(out.numpy()[0])


def _neighbourhood(rng, n=14, h=0.015):
    xm = np.array([0.3, 0.005])
    xj = xm + rng.uniform(-2 * h, 2 * h, (n, 2)) * [1.0, 0.5] + [0.0, 0.5 * h]  # fluid from the mirror point up
    wj = rng.uniform(0.01, 0.1, n)
    return xm, xm - [0.0, 0.01], xj, wj, h


def test_linear_pressure_extrapolates_exactly():
    rng = np.random.default_rng(1)
    xm, xw, xj, wj, h = _neighbourhood(rng)
    p = 500.0 - 9810.0 * (xj[:, 1] - xm[1]) + 300.0 * (xj[:, 0] - xm[0])  # a hydrostatic field with a slope
    exact = 500.0 - 9810.0 * (xw[1] - xm[1])
    head = 1000.0 * 9.81 * (xm[1] - xw[1])
    ref = wall_pressure_np(xm, xw, xj, p, wj, h, head)
    assert ref == pytest.approx(exact, rel=1e-3)  # the ridge of 1e-4 h^2 is the only bias
    assert _warp_fit(xm, xw, xj, p, wj, h, head) == pytest.approx(ref, rel=2e-4, abs=1e-2)


def test_noisy_pressure_matches_reference_and_is_clamped():
    rng = np.random.default_rng(2)
    for _ in range(20):
        xm, xw, xj, wj, h = _neighbourhood(rng, n=int(rng.integers(3, 20)))
        p = rng.uniform(-200.0, 3000.0, len(xj))
        head = float(rng.uniform(0.0, 200.0))
        ref = wall_pressure_np(xm, xw, xj, p, wj, h, head)
        assert 0.0 <= ref <= p.max() + head
        assert _warp_fit(xm, xw, xj, p, wj, h, head) == pytest.approx(ref, rel=1e-3, abs=0.05 * (p.max() - p.min()))


def test_dry_wall_is_at_rest_pressure():
    xm, xw = np.array([0.3, 0.005]), np.array([0.3, -0.005])
    xj, pj, wj = np.array([[0.31, 0.03]]), np.array([800.0]), np.array([0.01])  # a weight sum below DRY_WEIGHT
    assert wall_pressure_np(xm, xw, xj, pj, wj, 0.015, 100.0) == 0.0
    assert _warp_fit(xm, xw, xj, pj, wj, 0.015, 100.0) == 0.0


@wp.kernel
def _inv(p: wp.array(dtype=float), rho0: float, b: float, gamma: float, out: wp.array(dtype=float)):
    i = wp.tid()
    out[i] = tait_density(p[i], rho0, b, gamma)


def test_tait_density_inverts_the_eos():
    p = np.array([-50.0, 0.0, 10.0, 1.0e3, 5.0e4])
    b = float(tait_b(1000.0, 15.0, 7.0))
    out = wp.zeros(len(p), dtype=float)
    wp.launch(_inv, len(p), inputs=[wp.array(p, dtype=float), 1000.0, b, 7.0], outputs=[out])
    ref = tait_density_np(np.maximum(p, 0.0), 1000.0, b, 7.0)
    assert np.allclose(out.numpy(), ref, rtol=1e-6)
    assert np.allclose(tait_pressure_np(ref, 1000.0, b, 7.0), np.maximum(p, 0.0), atol=1e-6 * b)


def _spreading_layer(boundary: str) -> dict:
    return {"scene": {"name": "gap", "dim": 2, "dx": 0.01, "end_time": 0.3},
            "domain": {"min": [-0.04, -0.04], "max": [0.54, 0.2]},
            "phases": {"water": {"kind": "liquid", "rho0": 1000.0, "viscosity": 1.0e-3, "c0": 15.0}},
            "fluid": [{"phase": "water", "min": [0.0, 0.0], "max": [0.1, 0.1]}],
            "walls": [{"type": "tank", "name": "t", "min": [0.0, 0.0], "max": [0.5, 0.15],
                       "sides": ["x-", "x+", "y-"]}],
            "physics": {"boundary": boundary, "viscosity": "artificial"}}


def test_fluid_arriving_on_a_dry_floor_lies_on_it():
    """A water column collapses onto a floor that starts dry beyond x = 0.1 m. After 0.3 s the spread layer's
    bottom row sits dx/2 above the floor with mDBC; DBC holds it 1.6 dx off under a 4-8x wall pressure."""
    rows = {}
    for boundary in ("dbc", "mdbc"):
        s = Solver(validate(_spreading_layer(boundary)), "cpu")
        while s.time < 0.3:
            s.step()
        h = s.state.host()
        x, z, p = h["position"][:, 0], h["position"][:, 1], h["pressure"]
        far = (h["phase"] == 0) & (x > 0.15)
        floor = (h["phase"] == 1) & (z > -0.006) & (x > 0.15) & (x < 0.45)
        rows[boundary] = (np.median(np.sort(z[far])[:10]), p[floor].mean())
    dx = 0.01
    assert rows["mdbc"][0] < 0.6 * dx  # on the floor (the lattice puts it at 0.5 dx)
    assert rows["dbc"][0] > 1.2 * dx  # the DBC gap this boundary exists to remove
    assert rows["mdbc"][1] < 0.25 * rows["dbc"][1]


def test_boundary_key_is_validated_and_selects_the_effect():
    with pytest.raises(SceneError, match="physics.boundary"):
        validate(_spreading_layer("mirror"))
    names = {e.name for e in resolve(validate(_spreading_layer("mdbc")))[1]}
    assert "mirror_boundary" in names and "boundary" not in names
    plan, eff = resolve(validate(_spreading_layer("dbc")))
    assert not plan.mirror_boundary and "boundary" in {e.name for e in eff}

"""Interface viscosity (effects/interface_viscosity.py): the harmonic mean against numpy, and a pair of two
phases that conserves momentum, only dissipates, and is bounded by the weaker phase's viscosity."""

import numpy as np
import warp as wp

from scourhpc.build import Particles
from scourhpc.effects.interface_viscosity import interface_viscosity, interface_viscosity_np
from scourhpc.scene import validate
from scourhpc.solver import Solver


@wp.kernel
def _k(a: wp.array(dtype=float), b: wp.array(dtype=float), out: wp.array(dtype=float)):
    i = wp.tid()
    out[i] = interface_viscosity(a[i], b[i])


def _harmonic(a, b):
    out = wp.zeros(len(a), dtype=float, device="cpu")
    wp.launch(_k, dim=len(a), inputs=[wp.array(np.float32(a), dtype=float, device="cpu"),
                                      wp.array(np.float32(b), dtype=float, device="cpu"), out], device="cpu")
    return out.numpy().astype(np.float64)


def test_harmonic_mean_matches_numpy_and_its_bounds():
    rng = np.random.default_rng(3)
    a = 10.0 ** rng.uniform(-6, 4, 200)
    b = 10.0 ** rng.uniform(-6, 4, 200)
    a[:3], b[:3] = [0.0, 2.0, 0.0], [1.0, 0.0, 0.0]
    got = _harmonic(a, b)
    ref = interface_viscosity_np(a, b)
    assert np.allclose(got, ref, rtol=1e-5, atol=0.0)
    assert np.array_equal(got[:3], [0.0, 0.0, 0.0])  # no coupling where one side is inviscid
    assert np.allclose(_harmonic(b, a), got, rtol=1e-6)  # symmetric
    assert np.all(ref <= 2.0 * np.minimum(a, b) * (1 + 1e-12))  # the weaker phase bounds it
    assert np.allclose(interface_viscosity_np(a, a), a)  # equal viscosities: the viscosity itself


def _pair(mu_a: float, mu_b: float, ifv: bool):
    d = {
        "scene": {"name": "pair", "dim": 2, "dx": 0.01, "end_time": 0.01, "gravity": [0.0, 0.0]},
        "domain": {"min": [-0.05, -0.05], "max": [0.05, 0.05]},
        "phases": {"water": {"kind": "liquid", "rho0": 1000.0, "viscosity": mu_a, "c0": 20.0},
                   "mud": {"kind": "liquid", "rho0": 1500.0, "viscosity": mu_b, "c0": 20.0}},
        "fluid": [{"phase": "water", "min": [0.0, 0.0], "max": [0.01, 0.01]},
                  {"phase": "mud", "min": [0.01, 0.0], "max": [0.02, 0.01]}],
        "physics": {"interface_viscosity": ifv, "delta_sph": 0.0},
    }
    scene = validate(d)
    parts = Particles(position=np.array([[0.001, 0.002], [0.0125, 0.0052]]),
                      velocity=np.array([[0.3, -0.2], [-0.4, 0.5]]), density=np.array([1000.0, 1500.0]),
                      phase=np.array([0, 1], np.int32), id=np.arange(2, dtype=np.int32))
    s = Solver(scene, "cpu", particles=parts)
    s.neighbours()
    s.rates()
    order = np.argsort(s.state.host()["id"])
    acc = s.state.acc.numpy()[: s.state.n][order][:, :2]
    return acc, s.model.table.mass[:2], parts.velocity


def test_pair_of_two_phases_conserves_momentum_and_dissipates():
    acc, m, u = _pair(0.01, 1.0e4, True)
    assert np.abs(acc).max() > 1e-3  # the pair interacts
    assert np.allclose(m[0] * acc[0] + m[1] * acc[1], 0.0, atol=1e-6 * m.max() * np.abs(acc).max())
    assert np.dot(acc[0] - acc[1], u[0] - u[1]) < 0.0  # relative motion loses energy
    # mu_ij of (0.01, 1e4) is 0.02: the same pair with 0.02 on both sides feels the same force; eq. 3.5 as
    # printed lets the 1e4 Pa s side drag far harder
    same, _, _ = _pair(0.02, 0.02, True)
    assert np.allclose(acc, same, rtol=1e-3)
    printed, _, _ = _pair(0.01, 1.0e4, False)
    assert np.abs(printed).max() > 1e3 * np.abs(acc).max()

"""Wendland kernel (eq. 2.2) and Tait EOS (eqs. 3.6-3.7) against float64 numpy references."""

import numpy as np
import pytest
import warp as wp

from scourhpc.effects import eos, kernel


@wp.kernel
def _eval_kernel(q: wp.array(dtype=float), ad: float, inv_h2: float, w: wp.array(dtype=float),
                 f: wp.array(dtype=float)):
    i = wp.tid()
    w[i] = kernel.wendland_w(q[i], ad)
    f[i] = kernel.wendland_f(q[i], ad, inv_h2)


@wp.kernel
def _eval_eos(rho: wp.array(dtype=float), rho0: float, b: float, gamma: float, p: wp.array(dtype=float)):
    i = wp.tid()
    p[i] = eos.tait_pressure(rho[i], rho0, b, gamma)


@pytest.mark.parametrize("dim", [2, 3])
def test_normalisation_on_lattice(dim):
    h, dx = 1.0, 0.1
    k = np.arange(-25, 26) * dx
    grids = np.meshgrid(*([k] * dim), indexing="ij")
    x = np.stack([g.ravel() for g in grids], axis=1) + 0.013  # off-centre: not a symmetric sample
    total = np.sum(kernel.w_np(np.linalg.norm(x, axis=1), h, dim)) * dx**dim
    assert abs(total - 1.0) < 1e-4


@pytest.mark.parametrize("dim", [2, 3])
def test_gradient_antisymmetric_and_matches_derivative(dim):
    rng = np.random.default_rng(1)
    h = 0.7
    xij = rng.uniform(-1.3, 1.3, (200, dim))
    g = kernel.grad_w_np(xij, h, dim)
    assert np.allclose(g, -kernel.grad_w_np(-xij, h, dim), atol=0, rtol=0)
    r = np.linalg.norm(xij, axis=1)
    eps = 1e-6
    dwdr = (kernel.w_np(r + eps, h, dim) - kernel.w_np(r - eps, h, dim)) / (2 * eps)
    inside = r < 2 * h - 1e-3
    assert np.allclose(g[inside], (dwdr / r)[inside, None] * xij[inside], rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("dim", [2, 3])
def test_warp_kernel_matches_numpy(dim):
    h = 0.013
    q = np.linspace(0.0, 1.999, 301)
    ad = kernel.alpha_d(dim, h)
    w = wp.zeros(len(q), dtype=float)
    f = wp.zeros(len(q), dtype=float)
    wp.launch(_eval_kernel, len(q), inputs=[wp.array(q.astype(np.float32)), ad, 1 / h**2], outputs=[w, f])
    assert np.allclose(w.numpy(), kernel.w_np(q * h, h, dim), rtol=2e-6, atol=1e-6 * ad)
    x = np.c_[q * h, np.zeros((len(q), dim - 1))]
    ref = kernel.grad_w_np(x, h, dim)[:, 0]
    assert np.allclose(f.numpy() * q * h, ref, rtol=2e-5, atol=1e-6 * abs(ref).max())


def test_eos_round_trip_and_warp():
    rho0, c0, gamma = 1000.0, 25.0, 7.0
    b = float(eos.tait_b(rho0, c0, gamma))
    p = np.linspace(-1e3, 5e4, 50)
    rho = eos.tait_density_np(p, rho0, b, gamma)
    assert np.allclose(eos.tait_pressure_np(rho, rho0, b, gamma), p, rtol=1e-12, atol=1e-8)
    assert np.isclose(b, c0**2 * rho0 / gamma)
    out = wp.zeros(len(p), dtype=float)
    wp.launch(_eval_eos, len(p), inputs=[wp.array(rho.astype(np.float32)), rho0, b, gamma], outputs=[out])
    assert np.allclose(out.numpy(), p, atol=b * 1e-5)


def test_monitor_internal_energy_matches_quadrature():
    """The monitor's energy budget books the Tait compression energy sum m int_rho0^rho p / rho'^2 drho' (the
    closed form in kernels/reduce.py) against an independent float64 quadrature, on the hydrostatic column with
    its densities perturbed both ways (compression and tension)."""
    from scourhpc.scene import load_scene
    from scourhpc.solver import Solver

    s = Solver(load_scene("hydrostatic2d"), "cpu")
    st, t = s.state, s.model.table
    pos = st.pos.numpy()
    rng = np.random.default_rng(3)
    pos[: st.n, 3] *= 1.0 + rng.uniform(-3e-3, 3e-3, st.n)
    st.pos.assign(pos)
    st.rhod.assign(pos[:, 3].astype(np.float64))  # the float64 master copy the host fields read
    got = s.monitor.reduce()["internal_energy"]
    h = st.host()
    mob = t.mobile[h["phase"]] > 0.5
    ref = 0.0
    for ph, rho in zip(h["phase"][mob], h["density"][mob], strict=True):
        r = np.linspace(t.rho0[ph], rho, 2001)
        p = t.B[ph] * ((r / t.rho0[ph]) ** t.gamma[ph] - 1.0)
        ref += t.mass[ph] * np.trapezoid(p / r**2, r)
    assert ref > 0
    assert got == pytest.approx(ref, rel=1e-5)

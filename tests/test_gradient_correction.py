"""Moment-corrected velocity gradient (effects/gradient_correction.py) against float64 numpy."""

import numpy as np
import pytest
import warp as wp

from scourhpc.effects import gradient_correction as gc
from scourhpc.effects import kernel


@wp.kernel
def _correct(g: wp.array(dtype=wp.mat33), lm: wp.array(dtype=wp.mat33), dim: int, out: wp.array(dtype=wp.mat33)):
    i = wp.tid()
    out[i] = gc.corrected_gradient(g[i], lm[i], dim)


def _sph_sums(dim, h_over_dx, jitter, seed=0):
    """G = sum V (u_j - u_i) (x) grad W and L = sum V (x_j - x_i) (x) grad W at the centre particle of a jittered
    lattice, for the linear field u = A x; float64 numpy."""
    rng = np.random.default_rng(seed)
    dx, h = 1.0, h_over_dx
    k = np.arange(-4, 5)
    grid = np.stack(np.meshgrid(*([k] * dim), indexing="ij"), -1).reshape(-1, dim).astype(float)
    x = np.zeros((len(grid), 3))
    x[:, :dim] = grid * dx + rng.uniform(-jitter, jitter, grid.shape) * (np.abs(grid).sum(1, keepdims=True) > 0)
    a = np.zeros((3, 3))
    a[:dim, :dim] = rng.normal(size=(dim, dim))
    u = x @ a.T
    i = np.argmin(np.linalg.norm(x, axis=1))
    xij = x[i] - x
    r = np.linalg.norm(xij, axis=1)
    q = r / h
    f = np.where((q < 2) & (r > 0), -5.0 * kernel.alpha_d(dim, h) * (1 - q / 2) ** 3 / h**2, 0.0)
    gw = f[:, None] * xij
    vol = dx**dim
    g = vol * np.einsum("ja,jb->ab", u - u[i], gw)
    lm = vol * np.einsum("ja,jb->ab", -xij, gw)
    return g, lm, a


@pytest.mark.parametrize("dim", [2, 3])
def test_corrected_gradient_is_exact_for_linear_fields(dim):
    g, lm, a = _sph_sums(dim, 1.5, 0.2)
    assert np.max(np.abs(g - a)) > 1e-3 * np.max(np.abs(a))  # the plain SPH gradient is not exact ...
    assert np.allclose(gc.corrected_gradient_np(g, lm, dim), a, atol=1e-12)  # ... the corrected one is


@wp.kernel
def _lattice_moment(x: wp.array(dtype=wp.vec3), vol: float, h: float, ad: float, out: wp.array(dtype=wp.mat33)):
    """L_i at the lattice centre (x[0]) summed with the code's pair functions: wendland_f and moment_pair."""
    j = wp.tid()
    xij = x[0] - x[j]
    r = wp.length(xij)
    if r > 0.0 and r < 2.0 * h:
        gw = kernel.wendland_f(r / h, ad, 1.0 / (h * h)) * xij
        wp.atomic_add(out, 0, gc.moment_pair(vol, xij, gw))


def _lattice_moment_warp(dim: int, h_over_dx: float) -> np.ndarray:
    m = int(np.ceil(2 * h_over_dx))
    k = np.arange(-m, m + 1)
    grid = np.stack(np.meshgrid(*([k] * dim), indexing="ij"), -1).reshape(-1, dim).astype(float)
    grid = np.r_[np.zeros((1, dim)), grid[np.any(grid != 0, axis=1)]]  # the centre first
    x = np.zeros((len(grid), 3), np.float32)
    x[:, :dim] = grid
    out = wp.zeros(1, dtype=wp.mat33, device="cpu")
    wp.launch(_lattice_moment, len(x), inputs=[wp.array(x, dtype=wp.vec3, device="cpu"), 1.0, h_over_dx,
                                               kernel.alpha_d(dim, h_over_dx)], outputs=[out], device="cpu")
    return out.numpy()[0].astype(np.float64)


def _lattice_moment_ref(dim: int, h: float) -> float:
    """l of L = l I on the unit lattice, float64, from eq. 2.2 written out here (a_d = 7 / 4 pi h^2, 21 / 16 pi
    h^3): l = -sum_j x_ij,0 dW/dr x_ij,0 / r = sum_j 5 a_d (1 - q/2)^3 x_j,0^2 / h^2."""
    m = int(np.ceil(2 * h))
    k = np.arange(-m, m + 1, dtype=np.float64)
    g = np.stack(np.meshgrid(*([k] * dim), indexing="ij"), -1).reshape(-1, dim)
    q = np.linalg.norm(g, axis=1) / h
    ad = 7.0 / (4.0 * np.pi * h * h) if dim == 2 else 21.0 / (16.0 * np.pi * h**3)
    return float(np.sum(np.where(q < 2.0, 5.0 * ad * (1 - q / 2) ** 3 / h**2 * g[:, 0] ** 2, 0.0)))


@pytest.mark.parametrize("dim, h_over_dx, l_ref", [(2, 1.5, 0.99740), (2, 1.3, 0.974), (3, 1.5, None)])
def test_lattice_moment(dim, h_over_dx, l_ref):
    """The moment matrix the pass sums (moment_pair of wendland_f) on a regular lattice is l I, with l the float64
    lattice sum of eq. 2.2: the factor the correction removes (module docstring: 0.9974 at h = 1.5 dx, 0.974 at
    1.3 dx in 2-D). The continuous integral -int x (x) grad W dV is I exactly, and the lattice sum tends to it as
    the support holds more particles."""
    lm = _lattice_moment_warp(dim, h_over_dx)
    l = _lattice_moment_ref(dim, h_over_dx)
    assert np.allclose(lm[:dim, :dim], l * np.eye(dim), rtol=0, atol=2e-6), (lm, l)
    assert np.all(lm[dim:, :] == 0.0) and np.all(lm[:, dim:] == 0.0)
    if l_ref is not None:
        assert l == pytest.approx(l_ref, abs=1e-4 if l_ref == 0.974 else 2e-5)
    assert abs(_lattice_moment_ref(dim, 3.0) - 1) < abs(l - 1) and abs(_lattice_moment_ref(dim, 3.0) - 1) < 1e-3


@pytest.mark.parametrize("dim", [2, 3])
def test_warp_matches_numpy(dim):
    rng = np.random.default_rng(3)
    g = rng.normal(size=(64, 3, 3))
    lm = np.eye(3) + 0.3 * rng.normal(size=(64, 3, 3))
    lm[:8] *= 0.4  # some with det L below DET_MIN: the plain gradient is kept
    out = wp.zeros(64, dtype=wp.mat33, device="cpu")
    wp.launch(_correct, 64, inputs=[wp.array(g, dtype=wp.mat33, device="cpu"),
                                    wp.array(lm, dtype=wp.mat33, device="cpu"), dim], outputs=[out], device="cpu")
    ref = gc.corrected_gradient_np(g, lm, dim)
    assert np.allclose(out.numpy(), ref, rtol=2e-4, atol=2e-4)
    l2 = lm.copy()
    if dim == 2:
        l2[:, 2, :] = l2[:, :, 2] = 0.0
        l2[:, 2, 2] = 1.0
    kept = np.linalg.det(l2) < gc.DET_MIN
    assert kept.any() and (~kept).any()
    assert np.array_equal(ref[kept], g[kept])

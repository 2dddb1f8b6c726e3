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


def test_lattice_moment_at_h_1_5_dx():
    """The plain gradient's factor on a regular 2-D lattice at h = 1.5 dx: what the correction removes."""
    _, lm, _ = _sph_sums(2, 1.5, 0.0)
    assert lm[0, 0] == pytest.approx(0.99740, abs=2e-5) and lm[1, 1] == pytest.approx(lm[0, 0], rel=1e-12)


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

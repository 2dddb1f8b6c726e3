"""Free-surface detection for particle shifting (section 3.3.3; Lind et al. 2012, Mokos 2014).

Position divergence div r_i = sum_j V_j (x_j - x_i) . grad_i W_ij = -sum_j V_j F_ij r_ij^2 (grad_i W = F x_ij).
A full support gives the space dimension (2 or 3, a little less on a coarse lattice: 1.93 at h = 1.2 dx); on a
lattice with h/dx in [1.2, 2] the top row gives 1.2-1.3 (2-D) and 1.9-2.1 (3-D), the row below 1.6-1.9 and
2.6-2.9. A particle is free surface if div r < 1.5 (2-D, Lind et al. 2012) or 2.4 (3-D, our choice: 0.8 of the
bulk value, between the top-row and second-row values), so both flag the top row only.
The surface normal is n = -<grad C> / |<grad C>| with <grad C>_i = sum_j V_j W_ij grad C_j (grad C from
shifting.grad_c_pair, i included), pointing out of the fluid. The kernel average is needed: a normal built from
the particle's own grad C is parallel to its own shift -D' grad C, so eq. 3.18's s and b components would vanish
identically and every band particle would stop; averaged, only the part of the shift along the mean surface
normal is removed. The near-surface band whose shift loses its normal part is the set of particles with a
free-surface particle within the kernel support 2h (our reading of Lind's "close to the free surface"); the
free-surface particles themselves are not shifted at all (shifting.py says why). Both
come from one second neighbour pass after grad C and div r: near_i = max_j is_free_surface_j and
<grad C>_i += normal_pair(V_j, W_ij, grad C_j) (see near_surface_np, smoothed_grad_c_np).
"""

from __future__ import annotations

import numpy as np
import warp as wp
from numpy.typing import ArrayLike

FS_THRESHOLD_2D = 1.5
FS_THRESHOLD_3D = 2.4
_GRAD_C_MIN = wp.constant(1.0e-20)  # |grad C|^2 below this: no defined normal (bulk particle)


def free_surface_threshold(dim: int) -> float:
    """Band of eq. 3.18: div r threshold below which a particle is free surface: 1.5 in 2-D, 2.4 in 3-D."""
    if dim == 2:
        return FS_THRESHOLD_2D
    if dim == 3:
        return FS_THRESHOLD_3D
    raise ValueError(f"dim must be 2 or 3, got {dim}")


@wp.func
def div_r_pair(vol_j: float, f: float, r2: float) -> float:
    """Surface detection for eq. 3.18: neighbour j's part of div r_i, -V_j x_ij . grad_i W_ij = -V_j F r^2 > 0."""
    return -vol_j * f * r2


@wp.func
def is_free_surface(div_r: float, threshold: float) -> float:
    """Surface detection for eq. 3.18: 1.0 if div r < threshold (free surface), else 0.0."""
    return wp.where(div_r < threshold, 1.0, 0.0)


@wp.func
def normal_pair(vol_j: float, w_ij: float, grad_c_j: wp.vec3) -> wp.vec3:
    """n of eq. 3.18: neighbour j's part of the kernel-averaged <grad C>_i = sum_j V_j W_ij grad C_j."""
    return (vol_j * w_ij) * grad_c_j


@wp.func
def surface_normal(grad_c: wp.vec3) -> wp.vec3:
    """n of eq. 3.18: outward unit normal n = -g / |g| for g = <grad C>; zero where g vanishes (no direction)."""
    g2 = wp.dot(grad_c, grad_c)
    if g2 < _GRAD_C_MIN:
        return wp.vec3(0.0, 0.0, 0.0)
    return -grad_c / wp.sqrt(g2)


def pair_terms_np(x: ArrayLike, h: float, dim: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eq. 3.18 helpers: all-pairs (x_ij, r_ij^2, F_ij) in float64 (F = 0 outside 2h; x_ii = 0)."""
    from scourhpc.effects.kernel import alpha_d

    x = np.asarray(x, np.float64)
    xij = x[:, None, :] - x[None, :, :]
    r2 = np.sum(xij**2, axis=2)
    q = np.sqrt(r2) / h
    f = np.where(q < 2.0, -5.0 * alpha_d(dim, h) * (1 - q / 2) ** 3 / h**2, 0.0)
    return xij, r2, f


def div_r_np(x: ArrayLike, vol: ArrayLike, h: float, dim: int) -> np.ndarray:
    """Surface detection for eq. 3.18: div r for every particle of x (rows, 3 components), all pairs, float64."""
    _, r2, f = pair_terms_np(x, h, dim)
    return -np.sum(np.asarray(vol, np.float64)[None, :] * f * r2, axis=1)


def is_free_surface_np(div_r: ArrayLike, threshold: float) -> np.ndarray:
    """Float64 reference of is_free_surface (eq. 3.18 band)."""
    return np.where(np.asarray(div_r, np.float64) < threshold, 1.0, 0.0)


def surface_normal_np(grad_c: ArrayLike) -> np.ndarray:
    """Float64 reference of surface_normal (n of eq. 3.18)."""
    g = np.asarray(grad_c, np.float64)
    n = np.linalg.norm(g, axis=-1, keepdims=True)
    return np.where(n**2 < 1.0e-20, 0.0, -g / np.where(n > 0, n, 1.0))


def smoothed_grad_c_np(x: ArrayLike, vol: ArrayLike, grad_c: ArrayLike, h: float, dim: int) -> np.ndarray:
    """n of eq. 3.18: <grad C>_i = sum_j V_j W_ij grad C_j (i included), all pairs, float64."""
    from scourhpc.effects.kernel import w_np

    x = np.asarray(x, np.float64)
    w = w_np(np.linalg.norm(x[:, None, :] - x[None, :, :], axis=2), h, dim)
    return np.einsum("j,ij,jk->ik", np.asarray(vol, np.float64), w, np.asarray(grad_c, np.float64))


def near_surface_np(x: ArrayLike, fs_flag: ArrayLike, radius: float) -> np.ndarray:
    """Band of eq. 3.18: 1.0 for particles with a free-surface particle (fs_flag = 1) within radius (self included)."""
    x = np.asarray(x, np.float64)
    d2 = np.sum((x[:, None, :] - x[None, :, :]) ** 2, axis=2)
    return np.where(np.any((d2 < radius * radius) & (np.asarray(fs_flag)[None, :] > 0.5), axis=1), 1.0, 0.0)

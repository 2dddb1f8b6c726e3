"""Fickian particle shifting, eqs. 3.18-3.19 (Lind et al. 2012; Skillen et al. 2013; Mokos 2014 in 3-D).

delta r_i = -D'_i grad C_i with grad C_i = sum_j V_j grad_i W_ij (V_j = m_j / rho_j) and D'_i = A h |u_i| dt
(eq. 3.19, A = 2 after Skillen et al.), moving particles from high to low concentration. In the near-surface band
(free_surface.py) eq. 3.18 keeps only the tangent s and bitangent b components: delta r <- (I - n n^T) delta r,
n the outward normal from the kernel-averaged grad C (free_surface.py says why), so surface particles slide
along the surface instead of leaving the fluid. A shift longer than MAX_SHIFT_FRAC dx = 0.2 dx is scaled back to
that length (cap_shift): D' grows with |u|, and one step must not move a particle by a sizeable part of the
spacing (our safeguard, not in the paper).
"""

from __future__ import annotations

import numpy as np
import warp as wp
from numpy.typing import ArrayLike

from scourhpc.effects.free_surface import pair_terms_np

SHIFT_A = 2.0  # A of eq. 3.19 (Skillen et al. 2013)
MAX_SHIFT_FRAC = 0.2  # cap on |delta r| in units of dx


@wp.func
def grad_c_pair(vol_j: float, f: float, x_ij: wp.vec3) -> wp.vec3:
    """Eq. 3.18: neighbour j's part of grad C_i = sum_j V_j grad_i W_ij, grad_i W_ij = F x_ij (section 3.3.3)."""
    return (vol_j * f) * x_ij


@wp.func
def shift_coef(a: float, h: float, u: wp.vec3, dt: float) -> float:
    """D' = A h |u| dt, eq. 3.19 (m^2)."""
    return a * h * wp.length(u) * dt


@wp.func
def shift_vector(grad_c: wp.vec3, normal: wp.vec3, near_surface: float, d_coef: float) -> wp.vec3:
    """delta r = -D' grad C (eq. 3.18), with the normal part removed where near_surface > 0.5 (Mokos 2014)."""
    dr = -d_coef * grad_c
    if near_surface > 0.5:
        dr = dr - wp.dot(dr, normal) * normal
        # once more: one float32 projection leaves ~1e-7 |dr| of normal part, large next to a small tangent part
        dr = dr - wp.dot(dr, normal) * normal
    return dr


@wp.func
def cap_shift(dr: wp.vec3, max_len: float) -> wp.vec3:
    """Safeguard on eq. 3.18: dr scaled down to length max_len (= MAX_SHIFT_FRAC dx) if longer, direction kept."""
    l2 = wp.dot(dr, dr)
    if l2 > max_len * max_len:
        return dr * (max_len / wp.sqrt(l2))
    return dr


def grad_c_np(x: ArrayLike, vol: ArrayLike, h: float, dim: int) -> np.ndarray:
    """Eq. 3.18: grad C for every particle of x (rows, 3 components), all pairs, float64."""
    xij, _, f = pair_terms_np(x, h, dim)
    return np.einsum("j,ij,ijk->ik", np.asarray(vol, np.float64), f, xij)


def shift_coef_np(a: float, h: float, u: ArrayLike, dt: float) -> np.ndarray:
    """Float64 reference of shift_coef, eq. 3.19."""
    return a * h * np.linalg.norm(np.asarray(u, np.float64), axis=-1) * dt


def shift_vector_np(grad_c: ArrayLike, normal: ArrayLike, near_surface: ArrayLike, d_coef: ArrayLike) -> np.ndarray:
    """Float64 reference of shift_vector (one exact projection), eq. 3.18."""
    g = np.asarray(grad_c, np.float64)
    n = np.asarray(normal, np.float64)
    dr = -np.asarray(d_coef, np.float64)[..., None] * g
    dn = np.sum(dr * n, axis=-1, keepdims=True) * n
    return np.where((np.asarray(near_surface) > 0.5)[..., None], dr - dn, dr)


def cap_shift_np(dr: ArrayLike, max_len: float) -> np.ndarray:
    """Float64 reference of cap_shift (eq. 3.18 safeguard)."""
    dr = np.asarray(dr, np.float64)
    ln = np.linalg.norm(dr, axis=-1, keepdims=True)
    return np.where(ln > max_len, dr * (max_len / np.where(ln > 0, ln, 1.0)), dr)

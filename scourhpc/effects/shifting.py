"""Fickian particle shifting, eqs. 3.18-3.19 (Lind et al. 2012; Skillen et al. 2013; Mokos 2014 in 3-D).

delta r_i = -D'_i grad C_i with grad C_i = sum_j V_j grad_i W_ij (V_j = m_j / rho_j) and D'_i = A h |u_i| dt
(eq. 3.19, A = 2 after Skillen et al.), moving particles from high to low concentration. Three tiers for the
liquid (free_surface.py detects the surface and builds the band and the normal):
  - free-surface particles (div r below the threshold: the surface row itself) are not shifted;
  - the near-surface band (a free-surface particle within 2h) keeps only the tangent s and bitangent b components
    of eq. 3.18: delta r <- (I - n n^T) delta r, n the outward normal from the kernel-averaged grad C;
  - everything else shifts by the full -D' grad C.
Why the surface row gets nothing: there -D' grad C is the kernel-truncation gradient, along the normal. Its
"tangential" remainder exists only through the tilt between the particle's own grad C and the averaged normal
(against its own grad C the s and b parts vanish identically), and it points along the surface towards lower
concentration: into convex tips, thin sheets and corners. Applied every step it carries surface particles out
along the surface and off the fluid. Measured on dambreak2d at dx = a/20: the surge tip broke into a row of loose
particles running ahead of the body (up to 10 liquid particles with no neighbour closer than h), and the front
led Martin & Moyce by 11-19 % instead of the unshifted 9-14 %; a free liquid block grew by ~0.2 dx per side
under 300 shifts; droplet_impact2d's lamella was sprayed past the plate's end. Narrower restrictions did not
cure it (tangential shift only where the two normals agree within 18 deg, only with >= 3 non-surface neighbours,
or with any outward part removed: worst front error still 16-18 %). With the row exempted, all three match their
unshifted behaviour (tests/test_dambreak.py, test_shifting_pass.py, test_droplet.py); the row is still carried
by the flow, and the band below it is kept regular. The same tiers are the practice of DualSPHysics' shifting
(no shift below its free-surface threshold, ShiftTFS) and of the delta+-SPH shifting of Sun et al. (2017).
A shift longer than MAX_SHIFT_FRAC dx = 0.2 dx is scaled back to that length (cap_shift): D' grows with |u|, and
one step must not move a particle by a sizeable part of the spacing (our safeguard, not in the paper).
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
def shift_vector(grad_c: wp.vec3, normal: wp.vec3, near_surface: float, free_surface: float,
                 d_coef: float) -> wp.vec3:
    """delta r = -D' grad C (eq. 3.18): zero where free_surface > 0.5 (the surface row), the normal part removed
    where near_surface > 0.5 (the band, Mokos 2014), full elsewhere."""
    if free_surface > 0.5:
        return wp.vec3(0.0, 0.0, 0.0)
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


def shift_vector_np(grad_c: ArrayLike, normal: ArrayLike, near_surface: ArrayLike, free_surface: ArrayLike,
                    d_coef: ArrayLike) -> np.ndarray:
    """Float64 reference of shift_vector (one exact projection), eq. 3.18."""
    g = np.asarray(grad_c, np.float64)
    n = np.asarray(normal, np.float64)
    dr = -np.asarray(d_coef, np.float64)[..., None] * g
    dn = np.sum(dr * n, axis=-1, keepdims=True) * n
    dr = np.where((np.asarray(near_surface) > 0.5)[..., None], dr - dn, dr)
    return np.where((np.asarray(free_surface) > 0.5)[..., None], 0.0, dr)


def cap_shift_np(dr: ArrayLike, max_len: float) -> np.ndarray:
    """Float64 reference of cap_shift (eq. 3.18 safeguard)."""
    dr = np.asarray(dr, np.float64)
    ln = np.linalg.norm(dr, axis=-1, keepdims=True)
    return np.where(ln > max_len, dr * (max_len / np.where(ln > 0, ln, 1.0)), dr)

"""Corrected velocity gradient of the strain rate (physics.gradient_correction = true, plan flag
`gradient_correction`; Bonet & Lok 1999).

The SPH gradient of eq. 3.12, G_i = sum_j V_j (u_j - u_i) (x) grad_i W_ij, returns A L_i for a linear field
u = A x, with the moment matrix L_i = -sum_j V_j x_ij (x) grad_i W_ij. On a full lattice L_i = l I, and l is not
1: 0.9974 for the 2-D Wendland kernel at h = 1.5 dx, 0.974 at 1.3 dx. The viscous term of eq. 3.5 is the
divergence of a stress built from that gradient, so it carries l twice: the shear stress of a Poiseuille channel
is 0.52 % weak at h = 1.5 dx, at every dx, and the channel flows 0.5 % fast (BENCHMARKS.md). G_i L_i^-1 is exact
for linear fields wherever the neighbourhood is full, walls included (their ghost velocities enter G_i), and
follows the local L_i where it is not. The divergence of eq. 3.5 keeps its antisymmetric form, so momentum stays
conserved (its own moment, one factor l, remains). A neighbourhood so thin that det L_i < DET_MIN (an isolated
particle or a thin film) keeps the plain gradient rather than invert an ill-conditioned L_i.
"""

from __future__ import annotations

import numpy as np
import warp as wp

DET_MIN = wp.constant(0.25)


@wp.func
def moment_pair(vol_j: float, xij: wp.vec3, gw: wp.vec3) -> wp.mat33:
    """One neighbour's part of L_i."""
    return -vol_j * wp.outer(xij, gw)


@wp.func
def corrected_gradient(g: wp.mat33, lm: wp.mat33, dim: int) -> wp.mat33:
    """G L^-1; in 2-D the z row and column of L (zero) are set to the identity's."""
    if dim == 2:
        lm = wp.mat33(lm[0, 0], lm[0, 1], 0.0, lm[1, 0], lm[1, 1], 0.0, 0.0, 0.0, 1.0)
    if wp.determinant(lm) < DET_MIN:
        return g
    return g * wp.inverse(lm)


def corrected_gradient_np(g: np.ndarray, lm: np.ndarray, dim: int) -> np.ndarray:
    """float64 reference of corrected_gradient for stacks (..., 3, 3)."""
    lm = np.array(lm, dtype=np.float64)
    if dim == 2:
        lm[..., 2, :] = 0.0
        lm[..., :, 2] = 0.0
        lm[..., 2, 2] = 1.0
    ok = np.linalg.det(lm) >= DET_MIN
    inv = np.linalg.inv(np.where(ok[..., None, None], lm, np.eye(3)))
    return np.where(ok[..., None, None], g @ inv, g)

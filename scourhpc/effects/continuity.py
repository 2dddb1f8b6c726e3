"""Continuity, eq. 3.4: d rho_i / dt = rho_i sum_j (m_j / rho_j) (u_i - u_j) . grad_i W_ij."""

from __future__ import annotations

import numpy as np
import warp as wp


@wp.func
def continuity_pair(rho_i: float, vol_j: float, u_ij: wp.vec3, grad_w: wp.vec3) -> float:
    return rho_i * vol_j * wp.dot(u_ij, grad_w)


def continuity_np(rho_i, vol_j, u_ij, grad_w):
    return rho_i * np.sum(vol_j * np.sum(u_ij * grad_w, axis=-1))

"""Pressure part of the stress-form momentum equation, eq. 3.5 with sigma = -p I (eq. 3.3):
du_i/dt += -sum_j m_j (p_i + p_j) / (rho_i rho_j) grad_i W_ij. Antisymmetric in (i, j): conserves momentum."""

from __future__ import annotations

import numpy as np
import warp as wp


@wp.func
def pressure_pair(m_j: float, p_i: float, p_j: float, rho_i: float, rho_j: float, grad_w: wp.vec3) -> wp.vec3:
    return -(m_j * (p_i + p_j) / (rho_i * rho_j)) * grad_w


def pressure_np(m_j, p_i, p_j, rho_i, rho_j, grad_w):
    return np.sum(-(m_j * (p_i + p_j) / (rho_i * rho_j))[:, None] * grad_w, axis=0)

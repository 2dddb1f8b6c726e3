"""delta-SPH density diffusion, eqs. 3.15-3.17 (Molteni & Colagrossi 2009), applied per phase (section 3.3.2:
the liquid's diffusion ignores sediment and walls, and vice versa).

D_i = delta h c0 sum_j (m_j / rho_j) psi_ij . grad_i W_ij,  psi_ij = 2 (rho_j - rho_i) x_ji / (|x_ij|^2 + 0.1 h^2).
The paper prints x_ij; with x_ij = x_i - x_j (our convention for grad_i W) the diffusive sign needs x_ji, so
the term below uses -x_ij: with grad_i W = F x_ij (F < 0), psi . grad W = 2 (rho_j - rho_i) (-F r^2) / (r^2 + eta^2)
which moves density from dense to light neighbours.
"""

from __future__ import annotations

import numpy as np
import warp as wp


@wp.func
def delta_pair(coef: float, vol_j: float, rho_i: float, rho_j: float, f: float, r2: float, eta2: float) -> float:
    # coef = delta_d h c0_i
    return coef * vol_j * 2.0 * (rho_j - rho_i) * (-f * r2) / (r2 + eta2)


def delta_np(coef, vol_j, rho_i, rho_j, xij, grad_w, h):
    psi = 2.0 * (rho_j - rho_i)[:, None] * (-xij) / (np.sum(xij**2, axis=1) + 0.1 * h * h)[:, None]
    return coef * np.sum(vol_j * np.sum(psi * grad_w, axis=1))

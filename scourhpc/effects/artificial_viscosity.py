"""Monaghan artificial viscosity (Monaghan 1992), the usual DualSPHysics setting, as an alternative to the
Newtonian stress of eqs. 3.11-3.13: du_i/dt += -sum_j m_j Pi_ij grad_i W_ij with, for u_ij . x_ij < 0,
Pi_ij = -alpha cbar_ij mu_ij / rhobar_ij, mu_ij = h u_ij . x_ij / (r_ij^2 + 0.01 h^2)."""

from typing import Any

import numpy as np
import warp as wp

from scourhpc.effects.layer import Declaration


@wp.func
def artificial_pair(alpha: float, h: float, m_j: float, c_i: float, c_j: float, rho_i: float, rho_j: float,
                    u_ij: wp.vec3, x_ij: wp.vec3, r2: float, eta2: float, grad_w: wp.vec3) -> wp.vec3:
    ux = wp.dot(u_ij, x_ij)
    pi = 0.0
    if ux < 0.0:
        mu = h * ux / (r2 + eta2)
        pi = -alpha * 0.5 * (c_i + c_j) * mu / (0.5 * (rho_i + rho_j))
    return -(m_j * pi) * grad_w


def artificial_np(alpha, h, m_j, c_i, c_j, rho_i, rho_j, u_ij, x_ij, grad_w):
    ux = np.sum(u_ij * x_ij, axis=1)
    mu = h * ux / (np.sum(x_ij**2, axis=1) + 0.01 * h * h)
    pi = np.where(ux < 0, -alpha * 0.5 * (c_i + c_j) * mu / (0.5 * (rho_i + rho_j)), 0.0)
    return np.sum(-(m_j * pi)[:, None] * grad_w, axis=0)


def rate_pair(plan: Any, t: Any) -> Any:
    @wp.func
    def artificial_term(j: int, c: t.ctx, p: t.pair, a: t.acc) -> t.acc:
        a.acc += artificial_pair(c.sim.alpha, c.sim.h, p.m_j, c.c_i, p.jt[1], c.rho_i, p.rho_j, p.uij, p.xij, p.r2,
                                 c.sim.eta2_av, p.gw)
        return a

    return artificial_term


DECLARATION = Declaration(name="artificial_viscosity", active=lambda plan: plan.artificial, reads_i=("pos", "vel"),
                          reads_j=("pos", "vel", "phase"), writes=("acc",), rate_pair=rate_pair)

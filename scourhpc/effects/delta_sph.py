"""delta-SPH density diffusion, eqs. 3.15-3.17 (Molteni & Colagrossi 2009), applied per phase (section 3.3.2:
the liquid's diffusion ignores sediment and walls, and vice versa).

D_i = delta h c0 sum_j (m_j / rho_j) psi_ij . grad_i W_ij,  psi_ij = 2 (rho_j - rho_i) x_ji / (|x_ij|^2 + 0.1 h^2).
The paper prints x_ij; with x_ij = x_i - x_j (our convention for grad_i W) the diffusive sign needs x_ji, so
the term below uses -x_ij: with grad_i W = F x_ij (F < 0), psi . grad W = 2 (rho_j - rho_i) (-F r^2) / (r^2 + eta^2)
which moves density from dense to light neighbours.

Variant "fourtakas" (default; Fourtakas et al. 2019, the DualSPHysics DDT 2): diffuse only the departure from
hydrostatics, rho_j - rho_i - (rho_j^H - rho_i^H). The plain eq. 3.17 ("molteni") diffuses the hydrostatic
gradient itself where the kernel is truncated at the free surface, which lowers the bed pressure of a column at
rest by ~4 % at 20 particles per depth (measured with hydrostatic2d); the correction removes that drift.
Hydrostatics gives dp = -rho g . dx and the Tait EOS dp = c^2 drho with c^2 = c0^2 (rho / rho0)^(gamma - 1), so
over one pair rho_j^H - rho_i^H = -rho_h g . x_ij / c0^2 with rho_h = rho0 (rho_i / rho0)^(2 - gamma). The
first-order form rho_h = rho0 (the DualSPHysics one) overstates the slope by 5 % at the bed of a 0.4 m column
with c0 = 20 m/s (rho = 1.0095 rho0): the diffusion then holds the column in a density profile steeper than
the momentum balance wants, which kept the bed pressure of hydrostatic2d ~0.9 % high at every resolution.
"""

from typing import Any

import numpy as np
import warp as wp

from scourhpc.effects.layer import Declaration


@wp.func
def delta_pair(coef: float, vol_j: float, rho_i: float, rho_j: float, drho_h: float, f: float, r2: float,
               eta2: float) -> float:
    # coef = delta_d h c0_i; drho_h = rho_j^H - rho_i^H (0 for the plain eq. 3.17)
    return coef * vol_j * 2.0 * (rho_j - rho_i - drho_h) * (-f * r2) / (r2 + eta2)


@wp.func
def hydrostatic_scale(rho_i: float, rho0: float, gamma: float) -> float:
    """rho_h = rho0 (rho_i / rho0)^(2 - gamma): the density scale of the local hydrostatic density slope."""
    return rho0 * wp.pow(rho_i / rho0, 2.0 - gamma)


@wp.func
def hydrostatic_drho(rho_h: float, c0: float, gravity: wp.vec3, xij: wp.vec3) -> float:
    """rho_j^H - rho_i^H over one pair (x_ij = x_i - x_j), rho_h from hydrostatic_scale."""
    return -rho_h * wp.dot(gravity, xij) / (c0 * c0)


def delta_np(coef, vol_j, rho_i, rho_j, xij, grad_w, h, drho_h=0.0):
    psi = 2.0 * (rho_j - rho_i - drho_h)[:, None] * (-xij) / (np.sum(xij**2, axis=1) + 0.1 * h * h)[:, None]
    return coef * np.sum(vol_j * np.sum(psi * grad_w, axis=1))


def rate_pair(plan: Any, t: Any) -> Any:
    DHYD = plan.delta_hydrostatic

    @wp.func
    def delta_term(j: int, c: t.ctx, p: t.pair, a: t.acc) -> t.acc:
        if p.ph_j == c.ph_i:  # per phase, section 3.3.2
            dh = float(0.0)
            if wp.static(DHYD):
                dh = hydrostatic_drho(c.rho_h, c.c_i, c.sim.gravity, p.xij)
            a.drho += delta_pair(c.dcoef, p.vol_j, c.rho_i, p.rho_j, dh, p.f, p.r2, c.sim.eta2_delta)
        return a

    return delta_term


DECLARATION = Declaration(name="delta_sph", active=lambda plan: plan.delta_sph, reads_i=("pos", "phase"),
                          reads_j=("pos", "phase"), writes=("drho",), rate_pair=rate_pair)

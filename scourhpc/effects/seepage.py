"""Darcy seepage force on yielded sediment, eqs. 3.36-3.39.

S = K (u_w - u_s) (eq. 3.36) per unit volume, K = n_r gamma_w / k (eq. 3.37) with gamma_w = rho_w g the unit weight
of water and k the hydraulic conductivity (m/s), so K is in kg m^-3 s^-1 and S / rho is an acceleration (eq. 3.38).

SPH form, eq. 3.39, our reading: the bracket u_ij^a x_ij^a / ((x_ij^a)^2 + 0.01 h^2) sums over a (a dot product and
r_ij^2), and x_ij^b W_ij gives the direction, i.e. the relative velocity projected on the line of centres:
  S_i / rho_i = -sum_j (m_j / (rho_i rho_j)) K_ij (u_ij . x_ij) / (r_ij^2 + 0.01 h^2) x_ij W_ij,
with u_ij = u_i - u_j, x_ij = x_i - x_j. The leading minus is ours: printed with + and our u_ij, the term would
push sediment i along its velocity relative to the water (u_s - u_w), against the drag of eq. 3.36; with the minus
it is K (u_w - u_s) projected, a drag that removes relative kinetic energy for any neighbour layout. The sum runs
over all neighbours j irrespective of phase, for yielded sediment i only (section 3.4.4); K_ij is the K of i's
sediment phase (water has no K), passed by the caller.
"""

from typing import Any

import numpy as np
import warp as wp
from numpy.typing import ArrayLike

from scourhpc.effects.kernel import wendland_w
from scourhpc.effects.layer import Declaration


def darcy_k(porosity: float, rho_w: float, g: float, permeability: float) -> float:
    """K = n_r rho_w g / k, eq. 3.37 (kg m^-3 s^-1); permeability = hydraulic conductivity k in m/s."""
    if not 0.0 < porosity < 1.0:
        raise ValueError(f"porosity {porosity} must lie in (0, 1)")
    if permeability <= 0.0:
        raise ValueError(f"hydraulic conductivity k = {permeability} m/s must be > 0")
    return porosity * rho_w * g / permeability


def permeability_from_d50(d50: float, porosity: float, rho_w: float = 1000.0, g: float = 9.81,
                          mu_w: float = 1.0e-3) -> float:
    """k of eq. 3.37 from the grain size: hydraulic conductivity (m/s) by Kozeny-Carman for packed spheres of
    diameter d50 (m), intrinsic permeability d50^2 n^3 / (180 (1 - n)^2) (m^2) times rho_w g / mu_w. Not from the
    paper (it takes k as a soil property); valid for sands, order 1e-2 m/s for d50 = 1 mm, n = 0.4."""
    if d50 <= 0.0:
        raise ValueError(f"d50 = {d50} m must be > 0")
    if not 0.0 < porosity < 1.0:
        raise ValueError(f"porosity {porosity} must lie in (0, 1)")
    return (rho_w * g / mu_w) * d50 * d50 * porosity**3 / (180.0 * (1.0 - porosity) ** 2)


@wp.func
def seepage_pair(m_j: float, rho_i: float, rho_j: float, k_ij: float, u_ij: wp.vec3, x_ij: wp.vec3, r2: float,
                 h2: float, w_ij: float) -> wp.vec3:
    """Contribution of neighbour j to S_i / rho_i (m s^-2), eq. 3.39 with the drag sign (module docstring)."""
    return (-(m_j / (rho_i * rho_j)) * k_ij * wp.dot(u_ij, x_ij) / (r2 + 0.01 * h2) * w_ij) * x_ij


def seepage_np(m_j: ArrayLike, rho_i: ArrayLike, rho_j: ArrayLike, k_ij: ArrayLike, u_ij: ArrayLike, x_ij: ArrayLike,
               h: float, w_ij: ArrayLike) -> np.ndarray:
    """Sum over rows j of seepage_pair, eq. 3.39 with the drag sign (float64)."""
    r2 = np.sum(x_ij**2, axis=1)
    c = -(m_j / (rho_i * rho_j)) * k_ij * np.sum(u_ij * x_ij, axis=1) / (r2 + 0.01 * h * h) * w_ij
    return np.sum(c[:, None] * x_ij, axis=0)


def rate_pair(plan: Any, t: Any) -> Any:
    @wp.func
    def seepage_term(j: int, c: t.ctx, p: t.pair, a: t.acc) -> t.acc:
        # eq. 3.39, c.k_i = K of yielded sediment i (0 otherwise)
        w = wendland_w(wp.sqrt(p.r2) * c.sim.inv_h, c.sim.ad)
        a.acc += seepage_pair(p.m_j, c.rho_i, p.rho_j, c.k_i, p.uij, p.xij, p.r2, c.sim.h * c.sim.h, w)
        return a

    return seepage_term


DECLARATION = Declaration(name="seepage", active=lambda plan: plan.seepage, reads_i=("pos", "vel", "yielded"),
                          reads_j=("pos", "vel", "phase"), writes=("acc",), rate_pair=rate_pair)

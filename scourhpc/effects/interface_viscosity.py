"""Viscous coupling across a phase interface (plan flag `interface_viscosity`; implied where a scene declares two
or more phases and the stress form; physics.interface_viscosity = false restores eq. 3.5 over every pair as printed).

Why (a departure from eqs. 3.5 and 3.12 as printed). The SPH velocity gradient of eq. 3.12 over all neighbours
spreads the velocity jump at an interface over the kernel. A sediment particle of the erodible bed then takes the
water's slip over it as its own strain rate, and its HBP stress 2 mu_eff eps (mu_eff ~ 5000 Pa s) reaches the
water within 2h through sigma_i + sigma_j: the bed acts as a 5000 Pa s film on the water. Measured
(erodible_dambreak2d, BENCHMARKS.md): the surge front reached 58 % (dx = 0.02) and 55 % (dx = 0.01) of the same
column's front over a rigid floor, and the slowdown followed mu_s. Scaling only the cross-phase pairs in eq. 3.5
is not enough: the top sediment particle's slip-made stress still acts on its sediment neighbours, with no
reaction on the water, and the run gained energy without a source (unstable at t = 0.15 s, dx = 0.02).

What. A continuum has one velocity field per phase and a continuous shear stress across the interface:
- each particle's strain rate (3.12), so its stress (3.13, 3.35, 3.42), is taken over its own phase and the
  walls (whose ghost velocities keep the no-slip); pairs of one phase keep the stress form of eq. 3.5;
- a pair of two mobile phases takes the viscous term of Morris et al. (1997) with the harmonic-mean viscosity
  mu_ij = 2 mu_i mu_j / (mu_i + mu_j) (the two layers in series; it equals mu for equal viscosities and is
  below 2 min(mu_i, mu_j)): m_j 2 mu_ij / (rho_i rho_j) (x_ij . grad W) / (r^2 + eta^2) u_ij. It is antisymmetric,
  so momentum is conserved, and it only removes kinetic energy of the pair's relative motion;
- the rate criterion of eq. 3.30 takes the sediment's own strain rate; at the interface the bed yields under the
  flow's traction measured as a stress (effects/interface_traction.py, eq. 3.21). Until session 15 the criterion
  took the whole neighbourhood's strain rate, the water's slip included: with the HBP viscosity at rest
  (m tau_y / 2) that yielded the two rows within 2h of the water under any flow (issue 22). The liquid's eddy
  viscosity (eq. 3.14) still takes the whole neighbourhood's strain rate: the shear against the bed.
"""

from __future__ import annotations

import numpy as np
import warp as wp
from numpy.typing import ArrayLike


@wp.func
def interface_viscosity(mu_i: float, mu_j: float) -> float:
    """Harmonic mean 2 mu_i mu_j / (mu_i + mu_j); 0 when either is 0."""
    s = mu_i + mu_j
    if s <= 0.0:
        return 0.0
    return 2.0 * mu_i * mu_j / s


def interface_viscosity_np(mu_i: ArrayLike, mu_j: ArrayLike) -> np.ndarray:
    """Float64 reference of interface_viscosity."""
    mi = np.asarray(mu_i, np.float64)
    mj = np.asarray(mu_j, np.float64)
    s = mi + mj
    return np.where(s > 0.0, 2.0 * mi * mj / np.where(s > 0.0, s, 1.0), 0.0)

"""Smagorinsky eddy viscosity, the mu_tau of eq. 3.14 (mu = mu_d + mu_tau), in the WCSPH form of Dalrymple &
Rogers (2006): nu_t = (C_s Delta)^2 |S|, |S| = sqrt(2 eps:eps), with C_s = 0.12 and Delta = dx (initial particle
spacing), and mu_tau = rho nu_t. eps is the strain-rate deviator of eq. 3.12 (viscosity.strain_rate), equal to the
strain rate for divergence-free flow; the SPS isotropic part (C_I) of Dalrymple & Rogers is not used, as in
eq. 3.14. In 2-D the same expression is read as the mixing-length model the paper mentions (length l = C_s dx,
nu_t = l^2 |S|); only the in-plane components of eps are non-zero there.
"""

from __future__ import annotations

import numpy as np
import warp as wp
from numpy.typing import ArrayLike

CS = 0.12  # Smagorinsky constant (Dalrymple & Rogers 2006)


def smagorinsky_cs_delta2(dx: float, cs: float = CS) -> float:
    """(C_s Delta)^2 of eq. 3.14's eddy viscosity, Delta = dx (m^2): the constant passed to smagorinsky_nu."""
    if dx <= 0.0 or cs < 0.0:
        raise ValueError(f"need dx > 0 and C_s >= 0, got dx = {dx}, C_s = {cs}")
    return (cs * dx) ** 2


@wp.func
def smagorinsky_nu(eps: wp.mat33, cs_delta2: float) -> float:
    """nu_t = (C_s Delta)^2 sqrt(2 eps:eps) (m^2/s), eq. 3.14's eddy part per unit density."""
    return cs_delta2 * wp.sqrt(2.0 * wp.ddot(eps, eps))


@wp.func
def smagorinsky_mu(rho: float, eps: wp.mat33, cs_delta2: float) -> float:
    """mu_tau = rho nu_t (Pa s), to add to mu_d in eq. 3.14."""
    return rho * smagorinsky_nu(eps, cs_delta2)


def smagorinsky_nu_np(eps: ArrayLike, cs_delta2: ArrayLike) -> np.ndarray:
    """Float64 reference of smagorinsky_nu, eq. 3.14."""
    return cs_delta2 * np.sqrt(2.0 * np.sum(np.asarray(eps, np.float64) ** 2, axis=(-2, -1)))

"""Drucker-Prager yield surface for the saturated sediment, eqs. 3.27-3.30 (compression positive).

The DP surface f = sqrt(J2) + (alpha p - kappa) = 0 (eq. 3.28) is matched to Mohr-Coulomb on the deviatoric
plane (eq. 3.29). With the paper's sign convention alpha < 0, so the yield strength tau_y = -alpha p + kappa
grows with the skeleton (effective) pressure p of eq. 3.31. With sqrt(J2) = 2 mu sqrt(II_D) (eq. 3.25) a
particle yields when tau_y < 2 mu sqrt(II_D) (eqs. 3.27 and 3.30).
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp
from numpy.typing import ArrayLike


def dp_alpha_kappa(phi_deg: float, c: float) -> tuple[float, float]:
    """(alpha, kappa) of eq. 3.29 for friction angle phi (degrees) and cohesion c (Pa); alpha <= 0, kappa in Pa."""
    if not 0.0 <= phi_deg < 90.0:
        raise ValueError(f"friction angle phi = {phi_deg} deg: use 0 <= phi < 90")
    if c < 0.0:
        raise ValueError(f"cohesion c = {c} Pa must be >= 0")
    s = math.sin(math.radians(phi_deg))
    co = math.cos(math.radians(phi_deg))
    return -2.0 * math.sqrt(3.0) * s / (3.0 - s), 2.0 * math.sqrt(3.0) * c * co / (3.0 - s)


@wp.func
def yield_strength(alpha: float, kappa: float, p_eff: float) -> float:
    """tau_y = -alpha p_eff + kappa, the left side of eq. 3.30 (eq. 3.22: Coulomb + cohesive parts).

    A granular skeleton carries no tension: p_eff < 0 (possible in weakly compressible SPH) is clamped to 0 in
    the friction part, so the strength falls back to the cohesion kappa and is never negative."""
    return wp.max(0.0, -alpha * wp.max(p_eff, 0.0) + kappa)


@wp.func
def is_yielded(tau_y: float, mu: float, ii_d: float) -> float:
    """1.0 if tau_y < 2 mu sqrt(II_D) (eqs. 3.27, 3.30), else 0.0; a float so it can scale du/dt without a branch
    (un-yielded sediment gets du/dt = 0, section 3.4.3). Equality counts as un-yielded (strict inequality)."""
    return wp.where(tau_y < 2.0 * mu * wp.sqrt(wp.max(ii_d, 0.0)), 1.0, 0.0)


def yield_strength_np(alpha: ArrayLike, kappa: ArrayLike, p_eff: ArrayLike) -> np.ndarray:
    """Float64 reference of yield_strength, eq. 3.30 left side."""
    p = np.maximum(np.asarray(p_eff, np.float64), 0.0)
    return np.maximum(0.0, -np.asarray(alpha, np.float64) * p + kappa)


def is_yielded_np(tau_y: ArrayLike, mu: ArrayLike, ii_d: ArrayLike) -> np.ndarray:
    """Float64 reference of is_yielded, eq. 3.30."""
    ii = np.maximum(np.asarray(ii_d, np.float64), 0.0)
    return np.where(np.asarray(tau_y, np.float64) < 2.0 * np.asarray(mu, np.float64) * np.sqrt(ii), 1.0, 0.0)

"""Tait equation of state, eqs. 3.6-3.7: p = B ((rho / rho0)^gamma - 1), B = c0^2 rho0 / gamma."""

from __future__ import annotations

import numpy as np
import warp as wp


def tait_b(rho0, c0, gamma):
    return np.asarray(c0) ** 2 * np.asarray(rho0) / np.asarray(gamma)


@wp.func
def tait_pressure(rho: float, rho0: float, b: float, gamma: float) -> float:
    return b * (wp.pow(rho / rho0, gamma) - 1.0)


@wp.func
def tait_density(p: float, rho0: float, b: float, gamma: float) -> float:
    """Inverse of eq. 3.6 for p >= 0 (negative p gives rho0): rho = rho0 (1 + p / B)^(1 / gamma)."""
    return rho0 * wp.pow(1.0 + wp.max(p, 0.0) / b, 1.0 / gamma)


def tait_pressure_np(rho, rho0, b, gamma):
    return b * ((np.asarray(rho, np.float64) / rho0) ** gamma - 1.0)


def tait_density_np(p, rho0, b, gamma):
    """Inverse of eq. 3.6 (hydrostatic initial density)."""
    return rho0 * (1.0 + np.asarray(p, np.float64) / b) ** (1.0 / gamma)

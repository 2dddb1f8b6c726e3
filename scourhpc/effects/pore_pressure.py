"""Pore-water and skeleton pressure of the saturated sediment, eqs. 3.31-3.34 (compression positive).

Pore pressure from the sediment's own density ratio but with the water's stiffness (eq. 3.33):
p_pw = B_w ((rho_sat / rho0_sat)^gamma_w - 1), B_w = c0_w^2 rho0_w / gamma_w (eq. 3.34). gamma_w here is the
water's Tait exponent (eq. 3.6), not the unit weight of eq. 3.37. The total pressure p_t is the sediment's
own Tait pressure (eq. 3.6) and the skeleton pressure is p_eff = p_t - p_pw (Terzaghi, eq. 3.31); it feeds the
Drucker-Prager strength in yield_dp.

Tension floor (not in the paper). A granular skeleton carries no tension, so where the Drucker-Prager yield
criterion is on, the pressure that sediment particles carry into the momentum equation is floored at the pore
pressure, p >= p_pw (p >= 0 for dry sediment), in kernels/integrate.py. Without it a cohesionless block pulled
apart turns its negative WCSPH pressure into an attraction that flings particles (tensile instability; the
stability suite's tension case). The strength is still evaluated from the EOS pressure, so yield_strength sees
the tension and clamps it.
"""

from __future__ import annotations

import numpy as np
import warp as wp
from numpy.typing import ArrayLike

from scourhpc.effects.eos import tait_b


def pore_b(rho0_w: float, c0_w: float, gamma_w: float) -> float:
    """B of the water, eq. 3.34 (the same expression as eq. 3.7)."""
    return float(tait_b(rho0_w, c0_w, gamma_w))


@wp.func
def pore_pressure(rho_sat: float, rho0_sat: float, b_water: float, gamma_w: float) -> float:
    """p_pw, eq. 3.33: the sediment density ratio scaled by the water's B (eq. 3.34); zero at rho0_sat."""
    return b_water * (wp.pow(rho_sat / rho0_sat, gamma_w) - 1.0)


@wp.func
def effective_pressure(p_total: float, p_pw: float) -> float:
    """Skeleton pressure p_eff = p_t - p_pw, eq. 3.31 (may be negative; yield_strength clamps it)."""
    return p_total - p_pw


def pore_pressure_np(rho_sat: ArrayLike, rho0_sat: ArrayLike, b_water: ArrayLike, gamma_w: ArrayLike) -> np.ndarray:
    """Float64 reference of pore_pressure, eq. 3.33."""
    return b_water * ((np.asarray(rho_sat, np.float64) / rho0_sat) ** gamma_w - 1.0)


def effective_pressure_np(p_total: ArrayLike, p_pw: ArrayLike) -> np.ndarray:
    """Float64 reference of effective_pressure, eq. 3.31."""
    return np.asarray(p_total, np.float64) - np.asarray(p_pw, np.float64)

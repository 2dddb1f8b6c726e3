"""Herschel-Bulkley-Papanastasiou (HBP) rheology of the yielded sediment, eq. 3.35.

Reading of eq. 3.35: f1 = |tau_y| / s [1 - exp(-m s)] + 2 mu |4 II_D|^((n-1)/2), s = sqrt(II_D) (eq. 3.26),
multiplies the strain rate, tau = f1 eps. Dimensions: |tau_y| / s is Pa s and so is 2 mu (4 II_D)^((n-1)/2)
for mu in Pa s^n. The Newtonian limit (tau_y = 0, n = 1) gives f1 = 2 mu, i.e. tau = 2 mu eps (eq. 3.13), so
the apparent viscosity used in the stress pass is mu_eff = f1 / 2. Then sqrt(J2) = f1 s (eqs. 3.23, 3.25)
tends to |tau_y| + 2 mu (2 s)^(n-1) s at high rates, the yield stress of eq. 3.27 plus the power-law part.

Zero strain rate (un-yielded or at-rest sediment): [1 - exp(-m s)] / s -> m, so the yield part of f1 tends to
|tau_y| m (the Papanastasiou regularisation, finite for finite m); (1 - e^-x)/x is evaluated with a Taylor series
for x = m s < 0.25 to avoid float32 cancellation. The power-law part diverges for n < 1 as II_D -> 0: there, and
only there, II_D is floored at II_D_MIN = 1e-12 s^-2 (s = 1e-6 s^-1), which caps mu_eff at
mu (4e-12)^((n-1)/2) (e.g. 707 mu for n = 0.5). For n >= 1 the term is exact (0 or 2 mu at II_D = 0).
At rest mu_eff = |tau_y| m / 2 + ...: large m stiffens the viscous time-step limit h^2 / nu of eq. 3.9.

The maximum apparent viscosity mu_max (phases.<name>.max_viscosity; not in the paper). mu in eq. 3.35 is the
consistency of the *flowing* granular layer; the un-yielded soil is its rigid limit, which the paper reaches with
mu = 5000 Pa s (taken from Ulrich et al. 2013). That value makes every yielded particle rigid too (nu ~ 3 m^2/s
diffuses momentum over sqrt(nu t) ~ 0.9 m in 0.25 s, deeper than the bed) and sets a time step of 8e-7 s at
dx = 0.002 (issue 22). Here mu_eff = min(f1 / 2, mu_max): the Papanastasiou plateau m tau_y / 2 at rest is cut at
mu_max, and mu_max, not the consistency, sets the viscous limit of eq. 3.9. Un-yielded particles still do not
deform (du/dt = 0, plug_velocity), so mu_max only bounds the stress they pass to yielded neighbours; it must stay
well above the flowing layer's tau_y / sqrt(II_D) + mu for the yielded law to be unaffected (BENCHMARKS.md,
"Erosion", measures the sensitivity).
"""

from __future__ import annotations

import numpy as np
import warp as wp
from numpy.typing import ArrayLike

II_D_MIN = wp.constant(1.0e-12)  # s^-2, floor of II_D in the power-law term for n < 1 only
_SERIES_X = wp.constant(0.25)  # below this, (1 - e^-x)/x by series: truncation x^7/8! < 2e-9


@wp.func
def one_minus_exp_over_x(x: float) -> float:
    """The bracket of eq. 3.35 over m s: (1 - e^-x) / x for x >= 0, accurate in float32 near 0 (limit 1)."""
    if x < _SERIES_X:
        return 1.0 + x * (-0.5 + x * (1.0 / 6.0 + x * (-1.0 / 24.0 + x * (1.0 / 120.0 + x * (
            -1.0 / 720.0 + x * (1.0 / 5040.0))))))
    return (1.0 - wp.exp(-x)) / x


@wp.func
def hbp_f1(tau_y: float, mu: float, m: float, n: float, ii_d: float) -> float:
    """f1 of eq. 3.35 (Pa s), tau = f1 eps; finite at II_D = 0 (see module docstring)."""
    ii = wp.max(ii_d, 0.0)
    s = wp.sqrt(ii)
    yield_part = wp.abs(tau_y) * m * one_minus_exp_over_x(m * s)
    ii_pl = wp.where(n < 1.0, wp.max(ii, II_D_MIN), ii)
    return yield_part + 2.0 * mu * wp.pow(4.0 * ii_pl, 0.5 * (n - 1.0))


@wp.func
def hbp_viscosity(tau_y: float, mu: float, m: float, n: float, ii_d: float) -> float:
    """Apparent viscosity mu_eff = f1 / 2 of eq. 3.35, so that tau = 2 mu_eff eps as in eq. 3.13."""
    return 0.5 * hbp_f1(tau_y, mu, m, n, ii_d)


def one_minus_exp_over_x_np(x: ArrayLike) -> np.ndarray:
    """Float64 (1 - e^-x) / x by expm1, eq. 3.35."""
    x = np.asarray(x, np.float64)
    safe = np.where(x > 0.0, x, 1.0)
    return np.where(x > 0.0, -np.expm1(-safe) / safe, 1.0)


def hbp_f1_np(tau_y: ArrayLike, mu: ArrayLike, m: ArrayLike, n: ArrayLike, ii_d: ArrayLike) -> np.ndarray:
    """Float64 reference of hbp_f1, eq. 3.35 (same II_D floor for n < 1)."""
    ii = np.maximum(np.asarray(ii_d, np.float64), 0.0)
    s = np.sqrt(ii)
    m = np.asarray(m, np.float64)
    n = np.asarray(n, np.float64)
    ii_pl = np.where(n < 1.0, np.maximum(ii, 1.0e-12), ii)
    return np.abs(tau_y) * m * one_minus_exp_over_x_np(m * s) + 2.0 * np.asarray(mu, np.float64) * (
        4.0 * ii_pl) ** (0.5 * (n - 1.0))


@wp.func
def capped_viscosity(mu_hbp: float, mu_max: float) -> float:
    """mu_eff = min(f1 / 2, mu_max): the HBP apparent viscosity bounded by the law's maximum (module docstring)."""
    return wp.min(mu_hbp, mu_max)


def capped_viscosity_np(mu_hbp: ArrayLike, mu_max: ArrayLike) -> np.ndarray:
    """Float64 reference of capped_viscosity."""
    return np.minimum(np.asarray(mu_hbp, np.float64), np.asarray(mu_max, np.float64))


def hbp_viscosity_np(tau_y: ArrayLike, mu: ArrayLike, m: ArrayLike, n: ArrayLike, ii_d: ArrayLike) -> np.ndarray:
    """Float64 reference of hbp_viscosity, f1 / 2 of eq. 3.35."""
    return 0.5 * hbp_f1_np(tau_y, mu, m, n, ii_d)

"""Drucker-Prager yield surface for the saturated sediment, eqs. 3.27-3.30 (compression positive).

The DP surface f = sqrt(J2) + (alpha p - kappa) = 0 (eq. 3.28) is matched to Mohr-Coulomb on the deviatoric
plane (eq. 3.29). With the paper's sign convention alpha < 0, so the yield strength tau_y = -alpha p + kappa
grows with the skeleton (effective) pressure p of eq. 3.31. With sqrt(J2) = 2 mu sqrt(II_D) (eq. 3.25) a
particle yields when tau_y < 2 mu_d sqrt(II_D) (eqs. 3.27 and 3.30). mu_d is the particle's dynamic viscosity:
with HBP rheology its apparent viscosity f1 / 2 (eq. 3.35), so the criterion compares the stress the rheology
gives with the strength (with a constant mu the rate needed to yield at depth is far beyond a collapse's).

Onset from rest (not in the paper). Un-yielded sediment does not deform (section 3.4.3), so its strain rate is
zero and the rate criterion alone never releases it: a column with a free face would stand for ever. The stress
that holds a resting particle is not known without an elastic branch, so it is estimated from the particle's
unconstrained acceleration a (pressure, stress and body forces, computed for every particle by the rates pass):
the skeleton must supply the force rho |a| per unit volume over half a smoothing length, a traction
tau_hold = rho |a| h / 2, and an un-yielded particle yields when tau_hold > tau_y as well. At a vertical face of
a lithostatic column (h = 1.5 dx) this gives tau_hold = 1.4 tau_y for phi = 19.8 deg: the face fails, as a
cohesionless face must; for a particle in the surface layer of a slope (a = g sin(theta) along it,
p = rho g cos(theta) dx / 2) it is tan(theta) > -alpha dx / h. Deeper particles are released by the strain rate
of the moving layer above them (eq. 3.30). A particle at rest in equilibrium (a = 0) stays un-yielded. A
particle is yielded while either test says so: the holding test applies to yielded particles too, so a released
face stays released while it still accelerates. (Until session 7 it applied to un-yielded particles only; a
released particle then had to pass the rate criterion one step later with the speed a dt gained in that step,
so the onset depended on dt: at half the time step the column did not fail within 0.12 s. Now the onset of
sediment_collapse2d is the same at dt and dt / 2 to 0.1 mm, BENCHMARKS.md.)
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp
from numpy.typing import ArrayLike

from scourhpc.effects.layer import Declaration, Snapshot


def dp_alpha_kappa(phi_deg: float, c: float) -> tuple[float, float]:
    """(alpha, kappa) of eq. 3.29 for friction angle phi (degrees) and cohesion c (Pa); alpha <= 0, kappa in Pa."""
    if not 0.0 <= phi_deg < 90.0:
        raise ValueError(f"friction angle phi = {phi_deg} deg: use 0 <= phi < 90")
    if c < 0.0:
        raise ValueError(f"cohesion c = {c} Pa must be >= 0")
    s = math.sin(math.radians(phi_deg))
    co = math.cos(math.radians(phi_deg))
    return -2.0 * math.sqrt(3.0) * s / (3.0 - s), 2.0 * math.sqrt(3.0) * c * co / (3.0 - s)


def dp_alpha_kappa_plane_strain(phi_deg: float, c: float) -> tuple[float, float]:
    """(alpha, kappa) of the Drucker-Prager cone fitted to Mohr-Coulomb in plane strain (Bui et al. 2008's
    choice for 2-D soil), in the convention of eq. 3.28 (p = I1 / 3, compression positive):
    alpha = -3 tan(phi) / sqrt(9 + 12 tan^2 phi), kappa = 3 c / sqrt(9 + 12 tan^2 phi).

    Why an option (phases.<name>.yield_fit = "plane_strain"): eq. 3.29 fits the cone to Mohr-Coulomb's
    compressive meridian, which in a 2-D (plane-strain) shear layer makes sqrt(J2) <= -alpha p a friction of
    atan(-alpha) = 23.8 deg for phi = 19.8 deg; the plane-strain fit gives 18.4 deg, next to the 18.7 deg of
    Mohr-Coulomb itself there (max shear <= p sin phi when the in-plane normal stresses are equal)."""
    if not 0.0 <= phi_deg < 90.0:
        raise ValueError(f"friction angle phi = {phi_deg} deg: use 0 <= phi < 90")
    if c < 0.0:
        raise ValueError(f"cohesion c = {c} Pa must be >= 0")
    t = math.tan(math.radians(phi_deg))
    d = math.sqrt(9.0 + 12.0 * t * t)
    return -3.0 * t / d, 3.0 * c / d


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


@wp.func
def holding_stress(rho: float, a: wp.vec3, hold_len: float) -> float:
    """tau_hold = rho |a| h / 2 (hold_len = h / 2): the traction that holds a resting particle of unconstrained
    acceleration a."""
    return rho * wp.length(a) * hold_len


@wp.func
def is_unheld(tau_y: float, tau_hold: float) -> float:
    """1.0 if the skeleton cannot hold the particle at rest (tau_hold > tau_y), else 0.0."""
    return wp.where(tau_hold > tau_y, 1.0, 0.0)


def holding_stress_np(rho: ArrayLike, a: ArrayLike, h: float) -> np.ndarray:
    """Float64 reference of holding_stress (a has the vector components on its last axis)."""
    return np.asarray(rho, np.float64) * np.linalg.norm(np.asarray(a, np.float64), axis=-1) * 0.5 * h


def yield_strength_np(alpha: ArrayLike, kappa: ArrayLike, p_eff: ArrayLike) -> np.ndarray:
    """Float64 reference of yield_strength, eq. 3.30 left side."""
    p = np.maximum(np.asarray(p_eff, np.float64), 0.0)
    return np.maximum(0.0, -np.asarray(alpha, np.float64) * p + kappa)


def is_yielded_np(tau_y: ArrayLike, mu: ArrayLike, ii_d: ArrayLike) -> np.ndarray:
    """Float64 reference of is_yielded, eq. 3.30."""
    ii = np.maximum(np.asarray(ii_d, np.float64), 0.0)
    return np.where(np.asarray(tau_y, np.float64) < 2.0 * np.asarray(mu, np.float64) * np.sqrt(ii), 1.0, 0.0)


# The flags themselves are the particle's (effects/particles.py: the integrator reads them in every plan); with
# the criterion they are decided in the stress pass and recorded.
DECLARATION = Declaration(
    name="yield_dp",
    active=lambda plan: plan.yield_dp,
    reads_j=("yielded",),
    writes=("yield_next",),
    snapshots=(Snapshot("yielded", "yielded", lambda a, dim: a > 0.5),),
)

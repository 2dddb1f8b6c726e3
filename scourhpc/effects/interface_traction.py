"""The traction the water exerts on the bed, and the yield of the bed's surface under it (eqs. 3.21, 3.30).

Why (a departure from eq. 3.30 as the onset at the interface). The paper yields a sediment particle when
-alpha p + kappa < 2 mu_d sqrt(II_D), with II_D from the velocity gradient of eq. 3.12 over all neighbours. At the
interface that gradient is the water's slip over the bed spread over 2h, and mu_d is the HBP apparent viscosity,
>= m tau_y / 2 at rest (eq. 3.35): the product exceeds tau_y wherever m sqrt(II_D) > 1, i.e. for any flow over the
bed, whatever the flow's shear stress. Measured before this module (erodible_dambreak2d, session 14): exactly the
two rows within 2h of the water yielded at every dx and under still water's slow drift too (issue 22, finding 4).
Eq. 3.21 states the criterion as a balance of stresses: "the fluid stresses acting on the sediment are in
equilibrium with the yield strength". So the load on a surface particle is measured as a stress:

  tau_if,i = rho_i |a_if,i| V_i / A_i,

a_if,i the acceleration the other mobile phase gives particle i through the interface pairs (the viscous pairs of
effects/interface_viscosity.py, with the liquid's eddy viscosity of eq. 3.14), V_i = m_i / rho_i its volume and
A_i = dx^(d-1) the face it shows the flow: the force on the particle over its face. For a water layer in simple
shear over the bed this is the wall shear stress mu du/dy of the layer (tests/test_interface_traction.py). The
surface particle yields when tau_if > tau_y (eq. 3.21 with the Drucker-Prager strength of eq. 3.30); inside the
sediment the rate criterion of eq. 3.30 keeps its form with the sediment's own strain rate and its bounded
viscosity. Under still water a_if = 0 and the bed rests.
"""

from __future__ import annotations

import numpy as np
import warp as wp
from numpy.typing import ArrayLike

from scourhpc.effects.layer import Declaration, Field


@wp.func
def interface_traction(rho_i: float, a_if: wp.vec3, vol_i: float, face: float) -> float:
    """tau_if = rho_i |a_if| V_i / A_i (Pa): the other phase's force on particle i over its face."""
    return rho_i * wp.length(a_if) * vol_i / face


@wp.func
def is_dragged(tau_y: float, tau_if: float) -> float:
    """1.0 if the flow's traction exceeds the strength, tau_if > tau_y (eq. 3.21), else 0.0."""
    return wp.where(tau_if > tau_y, 1.0, 0.0)


def interface_traction_np(rho: ArrayLike, a_if: ArrayLike, vol: ArrayLike, face: float) -> np.ndarray:
    """Float64 reference of interface_traction (a_if with the vector components on its last axis)."""
    return np.asarray(rho, np.float64) * np.linalg.norm(np.asarray(a_if, np.float64), axis=-1) * np.asarray(
        vol, np.float64) / face


def is_dragged_np(tau_y: ArrayLike, tau_if: ArrayLike) -> np.ndarray:
    """Float64 reference of is_dragged."""
    return np.where(np.asarray(tau_if, np.float64) > np.asarray(tau_y, np.float64), 1.0, 0.0)


# tau_if: written by the rates pass, read by the next yield decision; in the order of acc, so it does not travel
DECLARATION = Declaration(
    name="interface_traction",
    active=lambda plan: plan.interface_traction,
    reads_j=("mu_eff", "uvisc"),
    writes=("tau_if",),
    fields=(Field("tau_if", float),),
)

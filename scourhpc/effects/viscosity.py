"""Newtonian viscous stress in the stress form, eqs. 3.11-3.13.

Pass 1 (velocity gradient): G^ab_i = sum_j (m_j / rho_j) (u_j^a - u_i^a) dW_ij/dx_i^b, strain rate
eps = (G + G^T)/2 - tr(G)/3 I (eq. 3.12, the 3-D deviator; in 2-D the plane-strain reading), tau = 2 mu eps
(eq. 3.13). Pass 2 (momentum, eq. 3.5): du_i/dt += sum_j m_j (tau_i + tau_j) / (rho_i rho_j) . grad_i W_ij.
Symmetric stress tensors are stored as two vec3: a = (xx, yy, zz), b = (xy, xz, yz).
"""

from typing import Any

import numpy as np
import warp as wp

from scourhpc.effects.interface_viscosity import interface_viscosity
from scourhpc.effects.layer import Declaration, Field


@wp.func
def strain_rate(g: wp.mat33) -> wp.mat33:
    tr = (g[0, 0] + g[1, 1] + g[2, 2]) / 3.0
    e = 0.5 * (g + wp.transpose(g))
    return e - wp.diag(wp.vec3(tr, tr, tr))


@wp.func
def second_invariant(e: wp.mat33) -> float:
    """II_D = 1/2 eps:eps, eq. 3.26."""
    return 0.5 * wp.ddot(e, e)


@wp.func
def pack_a(t: wp.mat33) -> wp.vec3:
    return wp.vec3(t[0, 0], t[1, 1], t[2, 2])


@wp.func
def pack_b(t: wp.mat33) -> wp.vec3:
    return wp.vec3(t[0, 1], t[0, 2], t[1, 2])


@wp.func
def unpack(a: wp.vec3, b: wp.vec3) -> wp.mat33:
    return wp.mat33(a[0], b[0], b[1], b[0], a[1], b[2], b[1], b[2], a[2])


@wp.func
def stress_pair(m_j: float, tau_i: wp.mat33, tau_j: wp.mat33, rho_i: float, rho_j: float,
                grad_w: wp.vec3) -> wp.vec3:
    return (m_j / (rho_i * rho_j)) * ((tau_i + tau_j) * grad_w)


def strain_rate_np(g):
    e = 0.5 * (g + np.swapaxes(g, -1, -2))
    tr = np.trace(g, axis1=-2, axis2=-1) / 3.0
    return e - tr[..., None, None] * np.eye(3)


def second_invariant_np(e):
    return 0.5 * np.sum(e * e, axis=(-2, -1))


def rate_pair(plan: Any, t: Any) -> Any:
    """j's viscous part of du/dt (eq. 3.5): the stress form, or for a fluid-wall pair the Morris et al. (1997) term
    against the wall's mirror-ghost velocity. The stress form with the walls' own tau extends tau evenly across the
    wall, which cancels the stress divergence at the first fluid layer (measured: 80 % slip in
    poiseuille_bingham2d); with the pair term the channel profile is within 3.2 % (Newtonian) of the analytic one.
    With the interface-viscosity effect a pair of two mobile phases takes the harmonic-mean viscosity in the same
    form, and its pull is kept apart for the interface traction (a.aif, effects/interface_traction.py)."""
    IFV = plan.interface_viscosity
    ITR = plan.interface_traction

    @wp.func
    def viscous_term(j: int, c: t.ctx, p: t.pair, a: t.acc) -> t.acc:
        mu_m = float(-1.0)  # the pair's Morris viscosity; < 0: the stress form of eq. 3.5
        cross = int(0)
        if p.jt[3] > 0.5 and c.mu_i > 0.0:
            mu_m = c.mu_i
        if wp.static(IFV):
            if p.ph_j != c.ph_i and p.jt[3] < 0.5:
                mu_m = interface_viscosity(c.mu_i, c.mu_eff[j])
                cross = 1
        if mu_m >= 0.0:
            da = (p.m_j * 2.0 * mu_m / (c.rho_i * p.rho_j) * wp.dot(p.xij, p.gw) / (p.r2 + c.sim.eta2_av)) * (
                c.ui - c.uvisc[j])
            a.acc += da
            if wp.static(ITR):
                if cross == 1:
                    a.aif += da
        else:
            a.acc += stress_pair(p.m_j, c.tau_i, unpack(c.tau_a[j], c.tau_b[j]), c.rho_i, p.rho_j, p.gw)
        return a

    return viscous_term


# The stress form's arrays: tau (two vec3, read of the neighbours by the rates pass: a stress output that halos
# copy), the viscous time-step limit, the velocity the gradient reads (the walls' mirror ghosts) and the
# particle's viscosity (read of neighbours by the interface pairs); all written in the step before they are read
# (step lifetime: the State's step arena, effects/layer.py).
DECLARATION = Declaration(
    name="viscosity",
    active=lambda plan: plan.laminar,
    reads_i=("pos", "vel", "uvisc", "phase", "yielded", "acc"),
    reads_j=("pos", "uvisc", "phase", "yielded", "tau_a", "tau_b", "mu_eff"),
    writes=("tau_a", "tau_b", "nu_dt", "mu_eff", "yield_next"),
    rate_pair=rate_pair,
    fields=(
        Field("tau_a", wp.vec3, halo=("post_stress",), lifetime="step"),
        Field("tau_b", wp.vec3, halo=("post_stress",), lifetime="step"),
        Field("nu_dt", float, lifetime="step"),
        Field("uvisc", wp.vec3, lifetime="step"),
        Field("mu_eff", float, halo=("post_stress",), lifetime="step"),
    ),
)

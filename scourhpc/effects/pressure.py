"""Pressure part of the stress-form momentum equation, eq. 3.5 with sigma = -p I (eq. 3.3):
du_i/dt += -sum_j m_j (p_i + p_j) / (rho_i rho_j) grad_i W_ij. Antisymmetric in (i, j): conserves momentum.

Background pressure (physics.background_pressure = p_b > 0, plan flag `background_pressure`): the momentum
equation takes sigma = -(p + p_b) I + tau, the EOS pressure (3.6) plus a constant, which changes no continuum
solution of a confined flow (only grad p enters) but keeps the total stress of eq. 3.5 compressive. The kernel-
gradient stress form is unstable under tension (Swegle et al. 1995; Monaghan 2000), and a shear stress tau_xy is
a tension |tau_xy| along one principal axis: with p ~ 0 (a channel driven by a body force, no hydrostatics) the
sheared layers of poiseuille_bingham2d grow a 2 dx-wavelength mode across x, fed by the viscous stress term
(BENCHMARKS.md). p_b above the largest principal tension (G H = 2 Pa at that channel's walls) removes it, as
in Morris et al. (1997). Only the momentum sees p_b: the stored pressure, the gauges, the yield strength (3.28)
and the density equations use the EOS pressure. Not for free surfaces, where p_b would push the surface apart."""

from typing import Any

import numpy as np
import warp as wp

from scourhpc.effects.layer import Declaration


@wp.func
def pressure_pair(m_j: float, p_i: float, p_j: float, rho_i: float, rho_j: float, grad_w: wp.vec3) -> wp.vec3:
    return -(m_j * (p_i + p_j) / (rho_i * rho_j)) * grad_w


def pressure_np(m_j, p_i, p_j, rho_i, rho_j, grad_w):
    return np.sum(-(m_j * (p_i + p_j) / (rho_i * rho_j))[:, None] * grad_w, axis=0)


def rate_pair(plan: Any, t: Any) -> Any:
    BACKP = plan.background_pressure

    @wp.func
    def pressure_term(j: int, c: t.ctx, p: t.pair, a: t.acc) -> t.acc:
        p_j = p.p_j
        if wp.static(BACKP):  # sigma = -(p + p_b) I + tau in eq. 3.5
            p_j += c.sim.p_back
        a.acc += pressure_pair(p.m_j, c.p_i, p_j, c.rho_i, p.rho_j, p.gw)  # eq. 3.5, -p part
        return a

    return pressure_term


DECLARATION = Declaration(name="pressure", reads_i=("pos", "vel"), reads_j=("pos", "vel", "phase"),
                          writes=("acc",), rate_pair=rate_pair)

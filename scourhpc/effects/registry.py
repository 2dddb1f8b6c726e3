"""The registered effect declarations (effects/layer.py), in the order their fields, snapshots and terms are
composed. Adding an effect: its module with its Declaration, and one line here."""

from __future__ import annotations

from scourhpc.effects import (
    artificial_viscosity,
    continuity,
    delta_sph,
    interface_traction,
    particles,
    plug_anchor,
    pressure,
    seepage,
    suspension,
    viscosity,
    wetting,
    yield_dp,
)
from scourhpc.effects.layer import Declaration, FieldSet
from scourhpc.kernels import leapfrog

DECLARATIONS: tuple[Declaration, ...] = (
    particles.DECLARATION,
    continuity.DECLARATION,  # d rho/dt: continuity, then delta-SPH
    delta_sph.DECLARATION,
    pressure.DECLARATION,  # du/dt: pressure, viscous, artificial viscosity, seepage
    viscosity.DECLARATION,
    artificial_viscosity.DECLARATION,
    seepage.DECLARATION,
    yield_dp.DECLARATION,
    interface_traction.DECLARATION,
    suspension.DECLARATION,
    plug_anchor.DECLARATION,
    wetting.DECLARATION,
    leapfrog.DECLARATION,  # the integrator's half step (not an effect: its fields travel the same way)
)


def field_set(plan) -> FieldSet:
    return FieldSet(plan, DECLARATIONS)

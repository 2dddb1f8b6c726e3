"""Drained sediment and its wetting (not in the paper; issue 26's dry sand downstream of the gate).

The paper's sediment is saturated: its pore-water pressure (eq. 3.33) comes from the sediment's own density with
the water's stiffness, and the skeleton carries p_eff = p_t - p_pw (eq. 3.31). Sand above the water table holds
no pore water, so a phase declared `saturated = false` has p_pw = 0 (b_pore = 0 in its row: eq. 3.31 leaves
p_eff = p_t, the whole weight on the grains, twice the saturated skeleton's share), no Darcy seepage and the
tension floor p >= 0.

Wetting. Once water reaches drained sand its pores fill and it is the saturated sand of the paper. A drained
phase with `wets_to = "<saturated phase>"` becomes that phase where a liquid particle lies within its kernel
support (r < 2h): the stress pass records whether one does (`wet`), and after the corrector `wet_phases` switches
the phase of those particles, on the device, once (the switch is one-way). Both phases have the same rho0, c0
and gamma (checked on the host), so the particle keeps its mass and pressure and the density field does not
jump. Its mass stays that of the saturated density: the drained sand is as heavy as the wet one (a drained bulk
density 1 525 kg/m^3 against 1 945 saturated for quartz at n = 0.42), which overstates the skeleton load above
the water line by ~27 % (0.3 kPa at the bottom of an 85 mm layer). Infiltration below the wetted surface is not
modelled: only particles within 2h of the liquid wet (at dx = 0.02, 2h = 0.06 m of the 0.085 m layer).
"""


from typing import Any

import numpy as np
import warp as wp

from scourhpc.effects.layer import Declaration, Field, StressTerms
from scourhpc.kernels import FORWARD_ONLY
from scourhpc.kernels.rows import PhaseRow

wp.set_module_options(FORWARD_ONLY)


def liquid_pair(t: Any) -> Any:
    @wp.func
    def liquid_term(j: int, c: t.ctx, p: t.pair, a: t.acc) -> t.acc:
        """Stress-pass pair term: a.liquid = 1 once a liquid neighbour (neither sediment nor wall) is in the
        support."""
        a.liquid = wp.max(a.liquid, (1.0 - p.jt[2]) * (1.0 - p.jt[3]))
        return a

    return liquid_term


def store_wet(t: Any) -> Any:
    @wp.func
    def store_term(i: int, out: t.out, a: t.acc):
        out.wet[i] = a.liquid

    return store_term


@wp.kernel
def wet_phases(phase: wp.array(dtype=wp.int32), rows: wp.array(dtype=PhaseRow), wet: wp.array(dtype=float)):
    """A drained particle with liquid in its support becomes its row's saturated phase (module docstring)."""
    i = wp.tid()
    w = rows[phase[i]].wet_phase
    if w >= 0 and wet[i] > 0.5:
        phase[i] = w


def wet_phases_np(phase: np.ndarray, wet_phase: np.ndarray, wet: np.ndarray) -> np.ndarray:
    """Float64/numpy reference of wet_phases: `wet_phase` per row (-1 none), `wet` per particle."""
    w = np.asarray(wet_phase)[phase]
    return np.where((w >= 0) & (np.asarray(wet) > 0.5), w, phase).astype(phase.dtype)


DECLARATION = Declaration(
    name="wetting",
    active=lambda plan: plan.wetting,
    reads_i=("phase",),
    reads_j=("pos", "phase"),
    writes=("wet",),
    fields=(Field("wet", float),),
    stress=StressTerms(acc={"liquid": float}, pair=liquid_pair, store=store_wet),
)

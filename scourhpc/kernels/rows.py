"""The constant structs the kernels read: `Sim` (scene-wide constants, filled by Model) and `PhaseRow` (one
row of the phase table per phase id), generated from the registry's column declarations
(scourhpc/params/columns.py) in their order, so the table, the struct and the model's row filling cannot drift."""

from __future__ import annotations

import warp as wp

from scourhpc.params import ROW_FIELDS


@wp.struct
class Sim:
    h: float
    inv_h: float
    inv_h2: float
    ad: float  # Wendland normalisation a_d
    support2: float  # (2h)^2
    eta2_delta: float  # 0.1 h^2 (eq. 3.17)
    eta2_av: float  # 0.01 h^2
    delta_h: float  # delta_d h (eq. 3.16)
    alpha: float  # artificial viscosity
    gravity: wp.vec3
    cs_delta2: float  # (C_s dx)^2 of the Smagorinsky model, eq. 3.14
    hold_len: float  # h / 2: the lever of the holding stress of resting sediment (effects/yield_dp.py)
    p_back: float  # background pressure p_b of the momentum equation (effects/pressure.py), with the plan's flag
    anchor_reach: float  # path length to a wall past which a plug floats (effects/plug_anchor.py)
    face: float  # dx^(dim-1): the face a particle shows the flow (effects/interface_traction.py)


def _phase_row() -> type:
    # a class with one annotated field per declared column, in order; wp.struct reads its annotations
    cls = type("PhaseRow", (), {"__annotations__": {c.row: c.dtype for c in ROW_FIELDS}, "__module__": __name__,
                                "__qualname__": "PhaseRow", "__doc__": "One phase-table row (params/columns.py)."})
    return wp.struct(cls)


PhaseRow = _phase_row()

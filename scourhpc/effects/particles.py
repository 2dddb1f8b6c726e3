"""The particle's own state, in every plan: positions (float64 master copy and the float32 working copy packed
with the density), velocity packed with the pressure, phase, id, wall mirror offsets, the integrator's step-start
copies and the rates of eqs. 3.4-3.5, and the yield flags the integrator and the rates pass read (all 1 =
moving where the plan has no yield criterion; effects/yield_dp.py records them)."""

from __future__ import annotations

import numpy as np
import warp as wp

from scourhpc.effects.layer import Declaration, Field, Snapshot


def _f64(a: np.ndarray, dim: int) -> np.ndarray:
    return a.astype(np.float64)


DECLARATION = Declaration(
    name="particles",
    fields=(
        Field("posd", wp.vec3d, travels=True),
        # float64 master copy of the density (pos.w is its float32 working copy): with the small time steps of
        # viscous or sediment flows, dt * drho falls below half a float32 ulp of rho ~ 1000 (6e-5 kg/m^3) and a
        # float32 sum would drop it, switching the continuity equation off for slow compressions
        Field("rhod", wp.float64, travels=True),
        Field("pos", wp.vec4, travels=True, halo=("refresh",)),  # (x, y, z relative to the grid origin, rho)
        Field("vel", wp.vec4, travels=True, halo=("refresh",)),  # (u, v, w, p)
        Field("phase", wp.int32, travels=True),
        Field("id", wp.int32, travels=True),
        # yielded flag (1 = moves); double-buffered: the stress pass reads neighbours' old flags (eq. 3.40)
        Field("yielded", float, fill=1.0, travels=True, halo=("post_stress", "refresh")),
        Field("mirror", wp.vec3, travels=True),
        Field("yield_next", float, fill=1.0),
        Field("posd0", wp.vec3d),  # the step-start copies the corrector reads
        Field("vel0", wp.vec3),
        Field("rhod0", wp.float64),
        # the predictor's accelerations are read by the yield decision of the corrector's stress pass
        Field("acc", wp.vec3, halo=("refresh",)),
        Field("drho", float),
    ),
    snapshots=(
        Snapshot("position", "posd", lambda a, dim: a[:, :dim]),
        Snapshot("velocity", "vel", lambda a, dim: a[:, :dim].astype(np.float64)),
        Snapshot("density", "rhod", lambda a, dim: a),
        Snapshot("pressure", "vel", lambda a, dim: a[:, 3].astype(np.float64)),
        Snapshot("phase", "phase", lambda a, dim: a),
        Snapshot("id", "id", lambda a, dim: a),
        Snapshot("wall_mirror", "mirror", lambda a, dim: a[:, :dim].astype(np.float64)),
    ),
)

"""The particle's own state, in every plan: positions (float64 master copy and the float32 working copy packed
with the density), velocity packed with the pressure, phase, id, wall mirror offsets, the integrator's step-start
copies and the rates of eqs. 3.4-3.5, and the yield flags the integrator and the rates pass read (all 1 =
moving where the plan has no yield criterion, then a 1-element placeholder; effects/yield_dp.py records them).
BENCHMARKS.md (issue 25) lists the bytes per particle of every array and why it is there."""

from __future__ import annotations

import numpy as np
import warp as wp

from scourhpc.effects.layer import Declaration, Field, Snapshot


def _f64(a: np.ndarray, dim: int) -> np.ndarray:
    return a.astype(np.float64)


def _flags(plan) -> bool:
    """Whether the yield flags can be other than 1 (a yield criterion) or are read of the neighbours: otherwise
    they are 1-element placeholders (filled 1.0) that kernels read through `flag` (the same value)."""
    return plan.yield_dp or plan.seepage or plan.suspension


def _mirror_density(plan) -> bool:
    """The mirror-pressure walls overwrite rhod within the step (kernels/walls.py): the corrector then reads the
    step-start density from its own copy, rhod0."""
    return plan.mirror_boundary


@wp.func
def flag(a: wp.array(dtype=float), i: int) -> float:
    """a[i] of a per-particle float field that may be a 1-element placeholder (then its fill value)."""
    return a[wp.min(i, a.shape[0] - 1)]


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
        Field("yielded", float, fill=1.0, travels=True, halo=("post_stress", "refresh"), when=_flags),
        Field("mirror", wp.vec3, travels=True),
        Field("yield_next", float, fill=1.0, when=_flags),
        # the step-start copies the corrector reads: the predictor leaves posd and rhod at the step start (only
        # pos and vel, what the evaluation reads, take the half step), so only the velocity needs its own copy
        Field("vel0", wp.vec3, lifetime="step"),
        Field("rhod0", wp.float64, when=_mirror_density, lifetime="step"),
        # the predictor's accelerations are read by the yield decision of the corrector's stress pass
        Field("acc", wp.vec3, halo=("refresh",), lifetime="step"),
        Field("drho", float, lifetime="step"),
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

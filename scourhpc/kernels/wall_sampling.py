"""Wall-pressure sensors on the device (recorders.py WallSensors): the point sums of every sensor point into one
slot of a device buffer per sample, so kHz-class sampling costs a launch per sample and one host read per buffer
(not per sample). A module of its own, imported only by scenes with [[wall_probes]]: Warp builds a module at its
first launch, so scenes without wall sensors never compile this kernel."""

from __future__ import annotations

import warp as wp

from scourhpc.kernels import FORWARD_ONLY
from scourhpc.kernels.neighbours import Grid
from scourhpc.kernels.rows import PhaseRow, Sim
from scourhpc.kernels.sampling import point_sums

wp.set_module_options(FORWARD_ONLY)


@wp.kernel
def sample_wall_points(points: wp.array(dtype=wp.vec3), pos: wp.array(dtype=wp.vec4), vel: wp.array(dtype=wp.vec4),
                       phase: wp.array(dtype=wp.int32), starts: wp.array(dtype=wp.int32), grid: Grid, sim: Sim,
                       rows: wp.array(dtype=PhaseRow), slot: int, out: wp.array2d(dtype=wp.vec4)):
    """out[slot, k] = point_sums at sensor point k."""
    k = wp.tid()
    out[slot, k] = point_sums(points[k], pos, vel, phase, starts, grid, sim, rows)

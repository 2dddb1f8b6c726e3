"""Recorder sampling on the device: SPH sums at arbitrary points (gauges, probes, profiles) and the surge
front. Points are relative to the grid origin, like the working positions."""

from __future__ import annotations

import warp as wp

from scourhpc.effects.kernel import wendland_w
from scourhpc.kernels import FORWARD_ONLY
from scourhpc.kernels.interactions import PhaseRow, Sim
from scourhpc.kernels.neighbours import Grid, cell_range, scan_hi, scan_lo

wp.set_module_options(FORWARD_ONLY)


@wp.func
def point_sums(x: wp.vec3, pos: wp.array(dtype=wp.vec4), vel: wp.array(dtype=wp.vec4),
               phase: wp.array(dtype=wp.int32), starts: wp.array(dtype=wp.int32), grid: Grid, sim: Sim,
               rows: wp.array(dtype=PhaseRow)) -> wp.vec4:
    """(sum_liquid V_j W, sum_sediment V_j W, sum_wall V_j W, sum_fluid p_j V_j W) at point x."""
    lo = scan_lo(x, grid)
    hi = scan_hi(x, grid)
    s = wp.vec4()
    for cz in range(lo[2], hi[2] + 1):
        for cy in range(lo[1], hi[1] + 1):
            for cx in range(lo[0], hi[0] + 1):
                rr = cell_range(starts, cx, cy, cz, grid)
                for j in range(rr[0], rr[1]):
                    pj = pos[j]
                    d = x - wp.vec3(pj[0], pj[1], pj[2])
                    if grid.period_x > 0.0:
                        d = wp.vec3(d[0] - grid.period_x * wp.round(d[0] / grid.period_x), d[1], d[2])
                    r2 = wp.dot(d, d)
                    if r2 < sim.support2:
                        row = rows[phase[j]]
                        vw = row.mass / pj[3] * wendland_w(wp.sqrt(r2) * sim.inv_h, sim.ad)
                        if row.kind == 0:
                            s[0] += vw
                        if row.kind == 1:
                            s[1] += vw
                        if row.kind == 2:
                            s[2] += vw
                        else:
                            s[3] += vel[j][3] * vw
    return s


@wp.kernel
def sample_points(points: wp.array(dtype=wp.vec3), pos: wp.array(dtype=wp.vec4), vel: wp.array(dtype=wp.vec4),
                  phase: wp.array(dtype=wp.int32), starts: wp.array(dtype=wp.int32), grid: Grid, sim: Sim,
                  rows: wp.array(dtype=PhaseRow), three_d: int, out: wp.array(dtype=wp.vec4)):
    """out[k] = point_sums at point k."""
    k = wp.tid()
    out[k] = point_sums(points[k], pos, vel, phase, starts, grid, sim, rows)


@wp.kernel
def front_position(pos: wp.array(dtype=wp.vec4), phase: wp.array(dtype=wp.int32),
                   starts: wp.array(dtype=wp.int32), grid: Grid, sim: Sim, rows: wp.array(dtype=PhaseRow),
                   three_d: int, min_neighbours: int, kind: int, out: wp.array(dtype=float)):
    """Largest x of particles of phase kind `kind` (0 liquid, 1 sediment) with at least `min_neighbours`
    neighbours of that kind within 2h."""
    i = wp.tid()
    if rows[phase[i]].kind != kind:
        return
    p = pos[i]
    x = wp.vec3(p[0], p[1], p[2])
    lo = scan_lo(x, grid)
    hi = scan_hi(x, grid)
    count = int(0)
    for cz in range(lo[2], hi[2] + 1):
        for cy in range(lo[1], hi[1] + 1):
            for cx in range(lo[0], hi[0] + 1):
                rr = cell_range(starts, cx, cy, cz, grid)
                for j in range(rr[0], rr[1]):
                    if j != i and rows[phase[j]].kind == kind:
                        pj = pos[j]
                        d = x - wp.vec3(pj[0], pj[1], pj[2])
                        if wp.dot(d, d) < sim.support2:
                            count += 1
    if count >= min_neighbours:
        wp.atomic_max(out, 0, p[0])

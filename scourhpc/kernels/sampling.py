"""Recorder sampling on the device: SPH sums at arbitrary points (gauges, probes, profiles) and the surge
front. Points are relative to the grid origin, like the working positions. Not specialised per plan: the loop
visits cells one by one (x wrapped, which is the identity off a periodic x) and every row of the box."""

import warp as wp

from scourhpc.effects.kernel import wendland_w
from scourhpc.kernels import FORWARD_ONLY
from scourhpc.kernels.loop import cells_for, context_struct, neighbour_loop
from scourhpc.kernels.neighbours import Grid
from scourhpc.kernels.rows import PhaseRow, Sim

wp.set_module_options(FORWARD_ONLY)


PointCtx = context_struct("PointCtx", i=int,  # the particle at xi (-1 for a point)
                          kind=int, vel=wp.array(dtype=wp.vec4), rows=wp.array(dtype=PhaseRow))
cells = cells_for(PointCtx)


@wp.func
def point_pair(j: int, c: PointCtx, s: wp.vec4) -> wp.vec4:
    pj = c.pos[j]
    d = c.xi - wp.vec3(pj[0], pj[1], pj[2])
    if c.grid.period_x > 0.0:
        d = wp.vec3(d[0] - c.grid.period_x * wp.round(d[0] / c.grid.period_x), d[1], d[2])
    r2 = wp.dot(d, d)
    if r2 < c.sim.support2:
        row = c.rows[c.phase[j]]
        vw = row.mass / pj[3] * wendland_w(wp.sqrt(r2) * c.sim.inv_h, c.sim.ad)
        if row.kind == 0:
            s[0] += vw
        if row.kind == 1:
            s[1] += vw
        if row.kind == 2:
            s[2] += vw
        else:
            s[3] += c.vel[j][3] * vw
    return s


@wp.func
def count_pair(j: int, c: PointCtx, count: int) -> int:
    """Neighbours of kind c.kind within 2h (distances without the periodic image, as the front has always
    counted them)."""
    if j != c.i and c.rows[c.phase[j]].kind == c.kind:
        pj = c.pos[j]
        d = c.xi - wp.vec3(pj[0], pj[1], pj[2])
        if wp.dot(d, d) < c.sim.support2:
            count += 1
    return count


point_loop = neighbour_loop(point_pair, PointCtx, wp.vec4, periodic=True, row_gap=False)
count_loop = neighbour_loop(count_pair, PointCtx, int, periodic=True, row_gap=False)


@wp.func
def point_context(x: wp.vec3, pos: wp.array(dtype=wp.vec4), vel: wp.array(dtype=wp.vec4),
                  phase: wp.array(dtype=wp.int32), starts: wp.array(dtype=wp.int32), grid: Grid, sim: Sim,
                  rows: wp.array(dtype=PhaseRow)) -> PointCtx:
    c = cells(PointCtx(), x, starts, grid, sim, pos, phase)
    c.i = -1
    c.vel = vel
    c.rows = rows
    return c


@wp.func
def point_sums(x: wp.vec3, pos: wp.array(dtype=wp.vec4), vel: wp.array(dtype=wp.vec4),
               phase: wp.array(dtype=wp.int32), starts: wp.array(dtype=wp.int32), grid: Grid, sim: Sim,
               rows: wp.array(dtype=PhaseRow)) -> wp.vec4:
    """(sum_liquid V_j W, sum_sediment V_j W, sum_wall V_j W, sum_fluid p_j V_j W) at point x."""
    return point_loop(point_context(x, pos, vel, phase, starts, grid, sim, rows), wp.vec4())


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
    c = point_context(wp.vec3(p[0], p[1], p[2]), pos, pos, phase, starts, grid, sim, rows)
    c.i = i
    c.kind = kind
    count = count_loop(c, int(0))
    if count >= min_neighbours:
        wp.atomic_max(out, 0, p[0])

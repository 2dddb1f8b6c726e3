"""The plug passes (stress form with the yield criterion, section 3.4.3): each plug's path length to the walls
(plug_anchor, effects/plug_anchor.py) and the velocity un-yielded sediment is carried at (plug_velocity)."""

from typing import Any

import warp as wp

from scourhpc.effects.kernel import wendland_w
from scourhpc.effects.plug_anchor import FLOATING, anchor_link, anchored
from scourhpc.kernels.loop import cells_for, context_struct, make_image, neighbour_loop
from scourhpc.kernels.neighbours import Grid
from scourhpc.kernels.rows import PhaseRow, Sim
from scourhpc.plan import Plan

PlugCtx = context_struct("PlugCtx", i=int, fixed=float,  # fixed: 1 for an anchored plug
                         vel=wp.array(dtype=wp.vec4), rows=wp.array(dtype=PhaseRow), yielded=wp.array(dtype=float),
                         anchor=wp.array(dtype=float))
cells = cells_for(PlugCtx)


def make_plug_passes(plan: Plan, opts: dict) -> tuple[Any, Any]:
    """(plug_anchor, plug_velocity) kernels of the plan."""
    image = make_image(plan.periodic_x)

    @wp.func
    def anchor_pair(j: int, c: PlugCtx, d: float) -> float:
        """d lowered by the path through neighbour j (a wall, or another plug and its path)."""
        if j == c.i:
            return d
        pj = c.pos[j]
        r = wp.length(image(c.xi - wp.vec3(pj[0], pj[1], pj[2]), c.grid))
        rj = c.rows[c.phase[j]]
        return anchor_link(d, r, c.sim.h, c.anchor[j], 1.0 - rj.mobile, rj.sed * (1.0 - c.yielded[j]))

    @wp.func
    def shepard_pair(j: int, c: PlugCtx, acc: wp.vec4) -> wp.vec4:
        """j's velocity with its SPH weight (m_j / rho_j) W_ij, and that weight, added to acc (a wall j brings its
        prescribed velocity)."""
        pj = c.pos[j]
        xij = image(c.xi - wp.vec3(pj[0], pj[1], pj[2]), c.grid)
        r2 = wp.dot(xij, xij)
        if r2 < c.sim.support2:
            w = c.rows[c.phase[j]].mass / pj[3] * wendland_w(wp.sqrt(r2) * c.sim.inv_h, c.sim.ad)
            vj = c.vel[j]
            acc += wp.vec4(w * vj[0], w * vj[1], w * vj[2], w)
        return acc

    @wp.func
    def plug_pair(j: int, c: PlugCtx, acc: wp.vec4) -> wp.vec4:
        """One neighbour of a plug: sediment and walls into its Shepard mean (other phases do not carry it); an
        anchored plug (fixed = 1) takes the walls and the other anchored plugs only (effects/plug_anchor.py)."""
        row = c.rows[c.phase[j]]
        if row.mobile < 0.5 or (row.sed > 0.5 and (c.fixed < 0.5 or anchored(c.anchor[j], c.sim.anchor_reach) > 0.5)):
            acc = shepard_pair(j, c, acc)
        return acc

    anchor_loop = neighbour_loop(anchor_pair, PlugCtx, float, plan.periodic_x, row_gap=False)
    plug_loop = neighbour_loop(plug_pair, PlugCtx, wp.vec4, plan.periodic_x)

    @wp.func
    def context(i: int, xi: wp.vec3, starts: wp.array(dtype=wp.int32), grid: Grid, sim: Sim,
                pos: wp.array(dtype=wp.vec4), phase: wp.array(dtype=wp.int32), rows: wp.array(dtype=PhaseRow),
                yielded: wp.array(dtype=float), anchor: wp.array(dtype=float)) -> PlugCtx:
        c = cells(PlugCtx(), xi, starts, grid, sim, pos, phase)
        c.i = i
        c.rows = rows
        c.yielded = yielded
        c.anchor = anchor
        return c

    @wp.kernel(module="unique", module_options=opts)
    def plug_anchor(pos: wp.array(dtype=wp.vec4), phase: wp.array(dtype=wp.int32), starts: wp.array(dtype=wp.int32),
                    grid: Grid, sim: Sim, rows: wp.array(dtype=PhaseRow), yielded: wp.array(dtype=float),
                    anchor: wp.array(dtype=float), anchor_next: wp.array(dtype=float)):
        """One sweep of each plug's path length to the walls through other plugs (effects/plug_anchor.py)."""
        i = wp.tid()
        row = rows[phase[i]]
        d = float(FLOATING)
        if row.sed > 0.5 and yielded[i] < 0.5:
            p4 = pos[i]
            c = context(i, wp.vec3(p4[0], p4[1], p4[2]), starts, grid, sim, pos, phase, rows, yielded, anchor)
            d = anchor_loop(c, d)
        anchor_next[i] = d

    @wp.kernel(module="unique", module_options=opts)
    def plug_velocity(pos: wp.array(dtype=wp.vec4), vel: wp.array(dtype=wp.vec4), phase: wp.array(dtype=wp.int32),
                      starts: wp.array(dtype=wp.int32), grid: Grid, sim: Sim, rows: wp.array(dtype=PhaseRow),
                      yielded: wp.array(dtype=float), anchor: wp.array(dtype=float), uvisc: wp.array(dtype=wp.vec3)):
        """Velocity of un-yielded sediment (section 3.4.3): it does not deform (du/dt = 0 for a plug that moves
        with its surroundings) but is carried as a rigid plug, at the Shepard average velocity of the sediment
        around it (itself included). A plug inside a resting bed is at rest; a plug that moves with its
        neighbours keeps its velocity; one coasting through a resting bed is stopped by it (no ploughing).
        A plug also counts the walls it touches (at their velocity): without them the dragged top of a bed spread
        its motion through the whole bed, through the end walls' reach (BENCHMARKS.md, "The un-yielded bed"), and
        the plugs on the floor under a deposit's toe slid with the yielded sediment beside them (sediment_collapse2d
        at dx = 0.01 crept at 1 cm/s; with the walls it rests, BENCHMARKS.md "Does the deposit come to rest?").
        Until session 9 only plugs with no yielded neighbour counted them; with DBC walls, which held a deposit
        1.6 dx off the floor, counting them always changed little. A plug anchored to a wall through other plugs
        (plug_anchor, effects/plug_anchor.py) averages the walls and the anchored plugs only: a yielded layer
        sliding over a bed no longer drags the bed beneath it. Written over uvisc of un-yielded sediment after
        the rates pass, where the integrator reads it."""
        i = wp.tid()
        row = rows[phase[i]]
        if row.sed < 0.5 or yielded[i] > 0.5:
            return
        p4 = pos[i]
        fixed = anchored(anchor[i], sim.anchor_reach)
        if fixed > 0.5:  # held through plugs by walls, which never move: part of a solid at rest (see above)
            uvisc[i] = wp.vec3()
            return
        c = context(i, wp.vec3(p4[0], p4[1], p4[2]), starts, grid, sim, pos, phase, rows, yielded, anchor)
        c.vel = vel
        c.fixed = fixed
        acc = plug_loop(c, wp.vec4())
        uvisc[i] = wp.vec3(acc[0], acc[1], acc[2]) / acc[3]  # acc[3] > 0: i is in its own sum

    return plug_anchor, plug_velocity

"""The wall-ghost pass: what the walls show the fluid, from the fluid around each wall particle's mirror point
across the wall (one neighbour loop for both parts): the no-slip ghost velocity of the stress form and, with the
mirror-pressure walls (effects/mirror_boundary.py), the wall's pressure and density."""

from typing import Any

import warp as wp

from scourhpc.effects.eos import tait_density, tait_pressure
from scourhpc.effects.kernel import wendland_w
from scourhpc.effects.mirror_boundary import wall_pressure_value
from scourhpc.kernels.loop import cells_for, context_struct, make_image, neighbour_loop
from scourhpc.kernels.neighbours import Grid
from scourhpc.kernels.rows import PhaseRow, Sim
from scourhpc.plan import Plan

# xi: the mirror point
MirrorCtx = context_struct("MirrorCtx", vel=wp.array(dtype=wp.vec4), rows=wp.array(dtype=PhaseRow))
cells = cells_for(MirrorCtx)


@wp.struct
class MirrorAcc:
    """Moments of the mobile particles around the mirror point xm, d = (x_j - xm) / h: s0 = sum w (u, 1),
    sd = sum w d, sdd = sum w d d^T; for the velocity (stress form) sud = sum w u d^T and the range [ulo, uhi]
    of u; for the pressure sp = (sum w p, sum w rho, p_lo, p_hi) and spd = sum w p d."""

    s0: wp.vec4
    sd: wp.vec3
    sdd: wp.mat33
    sud: wp.mat33
    ulo: wp.vec3
    uhi: wp.vec3
    sp: wp.vec4
    spd: wp.vec3


def make_wall_ghosts(plan: Plan, opts: dict) -> Any:
    LAM = plan.laminar
    MDBC = plan.mirror_boundary
    image = make_image(plan.periodic_x)

    @wp.func
    def mirror_pair(j: int, c: MirrorCtx, a: MirrorAcc) -> MirrorAcc:
        pj = c.pos[j]
        dj = image(wp.vec3(pj[0], pj[1], pj[2]) - c.xi, c.grid)
        r2 = wp.dot(dj, dj)
        if r2 < c.sim.support2:
            row = c.rows[c.phase[j]]
            if row.mobile > 0.5:
                w = row.mass / pj[3] * wendland_w(wp.sqrt(r2) * c.sim.inv_h, c.sim.ad)
                vj = c.vel[j]
                u = wp.vec3(vj[0], vj[1], vj[2])
                d = dj * c.sim.inv_h
                a.s0 += wp.vec4(w * u[0], w * u[1], w * u[2], w)
                a.sd += w * d
                a.sdd += w * wp.outer(d, d)
                if wp.static(LAM):
                    a.sud += w * wp.outer(u, d)
                    a.ulo = wp.min(a.ulo, u)
                    a.uhi = wp.max(a.uhi, u)
                if wp.static(MDBC):
                    p = vj[3]
                    a.sp = wp.vec4(a.sp[0] + w * p, a.sp[1] + w * pj[3], wp.min(a.sp[2], p), wp.max(a.sp[3], p))
                    a.spd += (w * p) * d
        return a

    loop = neighbour_loop(mirror_pair, MirrorCtx, MirrorAcc, plan.periodic_x)

    @wp.kernel(module="unique", module_options=opts)
    def wall_ghosts(pos: wp.array(dtype=wp.vec4), vel: wp.array(dtype=wp.vec4), phase: wp.array(dtype=wp.int32),
                    mirror: wp.array(dtype=wp.vec3), starts: wp.array(dtype=wp.int32), grid: Grid, sim: Sim,
                    rows: wp.array(dtype=PhaseRow), uvisc: wp.array(dtype=wp.vec3), rhod: wp.array(dtype=wp.float64)):
        """Velocity (stress form): the velocity the stress pass sees, u itself for fluid; for a wall particle the
        mirror ghost 2 u_w - u~, with u~ the fluid velocity at the mirror point (no-slip by extrapolation, Morris et
        al. 1997 / Marrone et al. 2011), so the stress-form viscosity (3.11-3.13) feels the wall where DBC alone
        leaves the near-wall shear far too weak (measured: 80 % slip in a Poiseuille channel).
        u~ is the weighted least-squares linear fit (MLS, Wendland weights) u~ = u_bar - g . d_bar through the fluid
        around the mirror point, exact for linear fields. The plain Shepard average it replaces is biased towards
        the interior wherever the mirror point is near the wall (the support is one-sided): in a shear layer it
        over-estimates u~ by u' times the weights' centroid offset (0.36 dx at the first layer's mirror point for
        h = 1.5 dx), so the ghosts drag too hard (poiseuille_bingham2d at H/6, steady: Shepard 5.2 % L2 from
        Bingham, plug 0.97 u_p where the HBP model's own exact plug is 1.04 u_p; the fit 2.6 %, plug 1.03 u_p).
        A ridge of 1e-4 h^2 on the covariance keeps the fit regular in 2-D (no z spread) and for degenerate
        neighbourhoods, and u~ is clamped into the range of the fluid velocities it is fitted to, so a poorly
        supported mirror point (thin film, corner) cannot extrapolate a new extremum.

        Pressure (mirror-pressure walls, effects/mirror_boundary.py): the wall particle's pressure and density from
        the linear fit of the fluid pressure, extrapolated to the particle. The fits read only mobile particles,
        so writing the walls' own density and pressure here races with nothing."""
        i = wp.tid()
        v4 = vel[i]
        u = wp.vec3(v4[0], v4[1], v4[2])
        row = rows[phase[i]]
        if row.mobile > 0.5:
            if wp.static(LAM):
                uvisc[i] = u
            return
        p4 = pos[i]
        c = cells(MirrorCtx(), wp.vec3(p4[0], p4[1], p4[2]) + mirror[i], starts, grid, sim, pos, phase)
        c.vel = vel
        c.rows = rows
        a = MirrorAcc()
        a.ulo = wp.vec3(1.0e30, 1.0e30, 1.0e30)
        a.uhi = wp.vec3(-1.0e30, -1.0e30, -1.0e30)
        a.sp = wp.vec4(0.0, 0.0, 1.0e30, -1.0e30)
        a = loop(c, a)
        s0 = a.s0
        if wp.static(LAM):
            ut = wp.vec3()
            if s0[3] > 0.0:
                inv_w = 1.0 / s0[3]
                ub = wp.vec3(s0[0], s0[1], s0[2]) * inv_w  # Shepard average
                db = a.sd * inv_w  # weighted centroid offset from the mirror point, in h
                cov = a.sdd * inv_w - wp.outer(db, db) + wp.diag(wp.vec3(1.0e-4, 1.0e-4, 1.0e-4))
                grad = (a.sud * inv_w - wp.outer(ub, db)) * wp.inverse(cov)  # du/d(x/h) of the weighted fit
                ut = wp.min(wp.max(ub - grad * db, a.ulo), a.uhi)
            uvisc[i] = 2.0 * u - ut
        if wp.static(MDBC):
            sp = a.sp
            head = float(0.0)  # rho g . (x_w - x_m): the hydrostatic rise from the mirror point to the wall particle
            if s0[3] > 0.0:
                head = sp[1] / s0[3] * wp.dot(sim.gravity, -mirror[i])
            p = wall_pressure_value(wp.vec2(sp[0], s0[3]), a.sd, a.sdd, a.spd, -mirror[i] * sim.inv_h, sp[2], sp[3],
                                    head)
            rho = tait_density(p, row.rho0, row.b, row.gamma)
            rhod[i] = wp.float64(rho)
            pos[i] = wp.vec4(p4[0], p4[1], p4[2], rho)
            vel[i] = wp.vec4(v4[0], v4[1], v4[2], tait_pressure(rho, row.rho0, row.b, row.gamma))

    return wall_ghosts

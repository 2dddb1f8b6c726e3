"""The rates pass: continuity (3.4) + delta-SPH (3.16) -> d rho/dt; pressure + viscous stress (3.5) or artificial
viscosity, seepage (3.39), + gravity -> du/dt; with the interface traction, the other phase's pull on sediment.

One kernel per plan (wp.static switches: an absent effect's code is not generated). The pair's part is the sum
of the declared effects' pair terms (effects/layer.py rate_pair; continuity, delta_sph, pressure, viscosity,
artificial_viscosity, seepage), composed in registry order; they read i's values and the arrays from a context
struct (`RateCtx`), the pair's shared values from `RatePair`, and accumulate into `RateAcc`, through the one
neighbour loop (kernels/loop.py). i's own values and the per-particle closing (gravity, the interface traction,
the mirror walls' density) stay here.
"""

from typing import Any

import warp as wp

from scourhpc.effects.delta_sph import hydrostatic_scale
from scourhpc.effects.interface_traction import interface_traction
from scourhpc.effects.kernel import wendland_f
from scourhpc.effects.layer import PassTypes
from scourhpc.effects.registry import field_set
from scourhpc.effects.viscosity import unpack
from scourhpc.kernels.loop import cells_for, chain, context_struct, make_image, neighbour_loop
from scourhpc.kernels.neighbours import Grid
from scourhpc.kernels.rows import PhaseRow, Sim
from scourhpc.plan import Plan

# particle i's values and what the rate pair reads of its neighbours
RateCtx = context_struct(
    "RateCtx", ui=wp.vec3, rho_i=float, p_i=float, ph_i=int, c_i=float,
    rho_h=float,  # hydrostatic density slope of the Fourtakas correction (effects/delta_sph.py)
    dcoef=float,  # delta_d h c0 of i's phase (eq. 3.16)
    tau_i=wp.mat33,
    mu_i=float,  # i's viscosity for the Morris wall pairs (0: not a mobile phase)
    k_i=float,  # K of yielded sediment i (eq. 3.39), 0 otherwise
    plug_i=float,  # 1 for un-yielded sediment
    vel=wp.array(dtype=wp.vec4), jtab=wp.array(dtype=wp.vec4), tau_a=wp.array(dtype=wp.vec3),
    tau_b=wp.array(dtype=wp.vec3), uvisc=wp.array(dtype=wp.vec3), mu_eff=wp.array(dtype=float),
    yielded=wp.array(dtype=float))
cells = cells_for(RateCtx)


@wp.struct
class RatePair:
    """What a pair's terms share (effects/layer.py, rate_pair)."""

    xij: wp.vec3
    r2: float
    f: float  # F_ij of the Wendland gradient, grad W = F x_ij
    gw: wp.vec3
    m_j: float
    vol_j: float
    rho_j: float
    uij: wp.vec3
    p_j: float
    jt: wp.vec4
    ph_j: int
    rigid: float  # 1 for a pair of plugs (no strain in eq. 3.4)


@wp.struct
class RateAcc:
    acc: wp.vec3
    drho: float
    aif: wp.vec3  # the other phase's viscous pull (effects/interface_traction.py)


def make_rates(plan: Plan, opts: dict) -> Any:
    LAM = plan.laminar
    GRAV = plan.gravity
    DHYD = plan.delta_hydrostatic
    YIELD = plan.yield_dp
    BACKP = plan.background_pressure
    MDBC = plan.mirror_boundary
    ITR = plan.interface_traction
    image = make_image(plan.periodic_x)

    t = PassTypes(ctx=RateCtx, pair=RatePair, acc=RateAcc)
    # the declared effects' terms, in registry order
    terms = chain([make(plan, t) for make in field_set(plan).rate_terms], RateCtx, RatePair, RateAcc)

    @wp.func
    def rate_pair(j: int, c: RateCtx, a: RateAcc) -> RateAcc:
        pj = c.pos[j]
        xij = image(c.xi - wp.vec3(pj[0], pj[1], pj[2]), c.grid)
        r2 = wp.dot(xij, xij)
        if r2 < c.sim.support2 and r2 > 0.0:
            p = RatePair()
            p.xij = xij
            p.r2 = r2
            vj = c.vel[j]
            p.rho_j = pj[3]
            p.uij = c.ui - wp.vec3(vj[0], vj[1], vj[2])
            p.p_j = vj[3]
            p.ph_j = c.phase[j]
            p.jt = c.jtab[p.ph_j]
            p.m_j = p.jt[0]
            p.f = wendland_f(wp.sqrt(r2) * c.sim.inv_h, c.sim.ad, c.sim.inv_h2)
            p.gw = p.f * xij
            p.vol_j = p.m_j / p.rho_j
            if wp.static(YIELD):  # two plugs: their relative motion is no strain (section 3.4.3; see rates)
                if c.plug_i > 0.0:  # only a plug reads its neighbour's flag
                    p.rigid = c.plug_i * p.jt[2] * (1.0 - c.yielded[j])
            a = terms(j, c, p, a)
        return a

    loop = neighbour_loop(rate_pair, RateCtx, RateAcc, plan.periodic_x)

    @wp.kernel(module="unique", module_options=opts)
    def rates(pos: wp.array(dtype=wp.vec4), vel: wp.array(dtype=wp.vec4), phase: wp.array(dtype=wp.int32),
              starts: wp.array(dtype=wp.int32), grid: Grid, sim: Sim, rows: wp.array(dtype=PhaseRow),
              jtab: wp.array(dtype=wp.vec4), tau_a: wp.array(dtype=wp.vec3), tau_b: wp.array(dtype=wp.vec3),
              yielded: wp.array(dtype=float), uvisc: wp.array(dtype=wp.vec3), mu_eff: wp.array(dtype=float),
              acc: wp.array(dtype=wp.vec3), drho: wp.array(dtype=float), tau_if: wp.array(dtype=float),
              ghost: wp.array(dtype=wp.int32), halos: int):
        i = wp.tid()
        # an MPI halo copy (halos != 0, ghost[i] != 0): its rates are never read (the refresh overwrites what the
        # step integrates from them, kernels/evaluate.py), so it costs one read, not a neighbour sum
        if halos != 0:
            if ghost[i] != 0:
                acc[i] = wp.vec3()
                drho[i] = 0.0
                if wp.static(ITR):
                    tau_if[i] = 0.0
                return
        p4 = pos[i]
        c = cells(RateCtx(), wp.vec3(p4[0], p4[1], p4[2]), starts, grid, sim, pos, phase)
        rho_i = p4[3]
        c.rho_i = rho_i
        v4 = vel[i]
        c.ui = wp.vec3(v4[0], v4[1], v4[2])
        p_i = v4[3]
        if wp.static(BACKP):
            p_i += sim.p_back
        c.p_i = p_i
        ph_i = phase[i]
        c.ph_i = ph_i
        row = rows[ph_i]
        c.c_i = row.c0
        c.dcoef = sim.delta_h * row.c0 * row.delta
        c.mu_i = float(0.0)
        if wp.static(LAM):
            c.mu_i = mu_eff[i] * row.mobile
        c.k_i = float(0.0)
        if wp.static(plan.seepage):
            c.k_i = row.darcy * row.sed * yielded[i]
        # Un-yielded sediment does not deform (section 3.4.3): in the paper plugs never move, so a pair of plugs adds
        # nothing to the continuity equation. Here plugs are carried at their neighbours' mean velocity
        # (plug_velocity), a field that is not rigid; its divergence compressed the resting part of a collapsing
        # column by 0.1 % (up to 3.9 x lithostatic at dx = 0.0025), which only the delta-SPH diffusion relaxed,
        # more slowly the finer the resolution (BENCHMARKS.md). So plug-plug pairs are left out of eq. 3.4.
        c.plug_i = float(0.0)
        if wp.static(YIELD):
            c.plug_i = row.sed * (1.0 - yielded[i])
        # hydrostatic density slope of the Fourtakas correction at this particle's density (effects/delta_sph.py)
        c.rho_h = row.rho0
        if wp.static(DHYD):
            c.rho_h = hydrostatic_scale(rho_i, row.rho0, row.gamma)
        c.tau_i = wp.mat33()
        if wp.static(LAM):
            c.tau_i = unpack(tau_a[i], tau_b[i])
        c.vel = vel
        c.jtab = jtab
        c.tau_a = tau_a
        c.tau_b = tau_b
        c.uvisc = uvisc
        c.mu_eff = mu_eff
        c.yielded = yielded
        a = loop(c, RateAcc())
        if wp.static(GRAV):
            a.acc += sim.gravity
        acc[i] = a.acc
        if wp.static(ITR):
            tau_if[i] = row.sed * interface_traction(rho_i, a.aif, row.mass / rho_i, sim.face)
        d = a.drho
        if wp.static(MDBC):  # mirror-pressure walls take their density from the fluid, not from continuity
            d *= row.mobile
        drho[i] = d

    return rates

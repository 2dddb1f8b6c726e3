"""The stress pass (only with the stress-form viscosity): velocity gradient (3.12) -> strain rate -> the particle's
viscosity (3.13-3.14; for sediment 3.26-3.35 with the yield decision) -> tau = 2 mu eps, the viscous time-step
limit and the yield flags; plus the terms of the declared effects that sum over neighbours here (effects/layer.py
StressTerms, e.g. the suspension's volume fraction, eqs. 3.40-3.42), composed in registry order.
"""

from typing import Any

import warp as wp

from scourhpc.effects.eos import tait_pressure
from scourhpc.effects.gradient_correction import corrected_gradient, moment_pair
from scourhpc.effects.interface_traction import is_dragged
from scourhpc.effects.kernel import wendland_f
from scourhpc.effects.layer import FieldSet, PassTypes
from scourhpc.effects.les import smagorinsky_nu
from scourhpc.effects.particles import flag
from scourhpc.effects.pore_pressure import effective_pressure, pore_pressure
from scourhpc.effects.rheology import capped_viscosity, hbp_viscosity
from scourhpc.effects.viscosity import pack_a, pack_b, second_invariant, strain_rate
from scourhpc.effects.yield_dp import holding_stress, is_unheld, is_yielded, yield_strength
from scourhpc.kernels.loop import cells_for, chain, context_struct, make_image, make_struct, neighbour_loop
from scourhpc.kernels.neighbours import Grid
from scourhpc.kernels.rows import PhaseRow, Sim
from scourhpc.plan import Plan

# what the stress pass writes besides the declared effects' outputs
STRESS_OUT = {"tau_a": wp.vec3, "tau_b": wp.vec3, "nu_dt": float, "yield_next": float, "mu_eff": float}


StressCtx = context_struct(
    "StressCtx", ui=wp.vec3, ph_i=int,
    vel=wp.array(dtype=wp.vec3),  # the velocity the gradient reads: the walls' ghosts (uvisc)
    jtab=wp.array(dtype=wp.vec4),
    yielded=wp.array(dtype=float))  # the neighbours' flags of the last decision
cells = cells_for(StressCtx)


def chain_viscosity(terms: list, acc: Any) -> Any:
    """One wp.func (mu_s, y, nu_t, rho_i, row, a) -> mu_s applying the viscosity terms in order (loop.chain)."""

    @wp.func
    def none(mu_s: float, y: float, nu_t: float, rho_i: float, row: PhaseRow, a: acc) -> float:
        return mu_s

    f = none
    for g in terms:
        f = _then_viscosity(f, g, acc)
    return f


def _then_viscosity(f: Any, g: Any, acc: Any) -> Any:
    @wp.func
    def then(mu_s: float, y: float, nu_t: float, rho_i: float, row: PhaseRow, a: acc) -> float:
        return g(f(mu_s, y, nu_t, rho_i, row, a), y, nu_t, rho_i, row, a)

    return then


def chain_store(terms: list, out: Any, acc: Any) -> Any:
    """One wp.func (i, out, a) running the store terms in order (loop.chain)."""

    @wp.func
    def none(i: int, o: out, a: acc):
        pass

    f = none
    for g in terms:
        f = _then_store(f, g, out, acc)
    return f


def _then_store(f: Any, g: Any, out: Any, acc: Any) -> Any:
    @wp.func
    def then(i: int, o: out, a: acc):
        f(i, o, a)
        g(i, o, a)

    return then


@wp.struct
class StressPair:
    """What a pair shares with the declared effects' pair terms."""

    vol_j: float
    jt: wp.vec4
    ph_j: int


def make_stress(plan: Plan, opts: dict, fields: FieldSet, registered: tuple) -> Any:
    """The stress kernel of `plan`; `registered`: every declaration (their stress outputs make the `out` struct)."""
    LES = plan.les
    SED = plan.sediment
    YIELD = plan.yield_dp
    PORE = plan.pore_pressure
    RHEO = plan.rheology
    GC = plan.gradient_correction
    IFV = plan.interface_viscosity
    ITR = plan.interface_traction
    DIM = plan.dim
    FLAGS = "yield_next" in fields.full  # otherwise every flag is 1 (1-element placeholders)
    image = make_image(plan.periodic_x)
    terms = [t for _, t in fields.stress_terms]
    slots = {k: v for t in terms for k, v in t.acc.items()}
    Acc = make_struct("StressAcc", {"g": wp.mat33, "gx": wp.mat33, "lm": wp.mat33, "feel": float, **slots})
    dtypes = {f.name: f.dtype for f in fields.all}
    out_fields = dict(STRESS_OUT)
    for d in registered:
        if d.stress is not None:
            out_fields.update({w: dtypes[w] for w in d.writes})
    Out = make_struct("StressOut", {k: wp.array(dtype=v) for k, v in out_fields.items()})
    types = PassTypes(ctx=StressCtx, pair=StressPair, acc=Acc, row=PhaseRow, out=Out)
    pairs = chain([t.pair(types) for t in terms if t.pair is not None], StressCtx, StressPair, Acc)
    viscosity = chain_viscosity([t.viscosity(types) for t in terms if t.viscosity is not None], Acc)
    store = chain_store([t.store(types) for t in terms if t.store is not None], Out, Acc)

    @wp.func
    def grad_pair(j: int, c: StressCtx, a: Acc):
        """One neighbour's part of the velocity gradient (eq. 3.12), g over i's own phase and the walls, gx over
        the other mobile phases (kept apart only with the interface-viscosity effect), the moment matrix and the
        declared effects' sums; with the yield criterion, feel = 1 once a neighbour that moves takes i's stress
        (eq. 3.5)."""
        pj = c.pos[j]
        xij = image(c.xi - wp.vec3(pj[0], pj[1], pj[2]), c.grid)
        r2 = wp.dot(xij, xij)
        if r2 < c.sim.support2:
            p = StressPair()
            p.ph_j = c.phase[j]
            p.jt = c.jtab[p.ph_j]
            p.vol_j = p.jt[0] / pj[3]
            a = pairs(j, c, p, a)
            if wp.static(YIELD):  # j moves (not a wall, not un-yielded sediment) and takes i's stress
                mv = (1.0 - p.jt[3]) * (1.0 - p.jt[2] * (1.0 - c.yielded[j]))
                if wp.static(IFV):  # across phases the interface pair carries the harmonic-mean viscosity
                    if p.ph_j != c.ph_i:
                        mv = 0.0
                a.feel = wp.max(a.feel, mv)
            if r2 > 0.0:
                q = wp.sqrt(r2) * c.sim.inv_h
                gw = wendland_f(q, c.sim.ad, c.sim.inv_h2) * xij
                dg = p.vol_j * wp.outer(c.vel[j] - c.ui, gw)
                own = int(1)
                if wp.static(IFV):  # j of another mobile phase (the interface-viscosity effect)
                    if p.ph_j != c.ph_i and p.jt[3] < 0.5:
                        a.gx += dg
                        own = 0
                if own == 1:
                    a.g += dg
                    if wp.static(GC):
                        a.lm += moment_pair(p.vol_j, xij, gw)
        return a

    @wp.func
    def constitutive(eps: wp.mat33, eps_all: wp.mat33, row: PhaseRow, rho_i: float, p_i: float, a: Acc,
                     sim: Sim, a_i: wp.vec3, tau_if_i: float, y_old: float, decide: int):
        """Viscosity of particle i and its yielded flag: Newtonian (3.13) + LES (3.14) for the liquid; for
        sediment the skeleton pressure (3.31-3.34) sets the Drucker-Prager strength (3.28-3.30), HBP gives the
        apparent viscosity (3.35), bounded by the law's mu_max (rheology.py), then the declared effects' viscosity
        terms (the suspension's Vand viscosity, 3.41-3.42, of the liquid's laminar + eddy viscosity). The flag
        is decided once per step (decide = 1, the corrector's evaluation) from the rate criterion (3.30) on the
        particle's own strain rate, the holding stress of its unconstrained acceleration a_i (yield_dp.py) or the
        other phase's traction tau_if_i (3.21, interface_traction.py); the predictor's evaluation keeps y_old.
        The eddy viscosity takes the strain rate over all neighbours, eps_all: the flow's shear against the bed
        is what a mixing length next to a wall measures. Table-driven: every row evaluates the same code,
        row.sed selects."""
        mu = row.mu
        nu_t = float(0.0)
        if wp.static(LES):
            nu_t = smagorinsky_nu(eps_all, sim.cs_delta2)
            mu += row.les * rho_i * nu_t
        yld = float(1.0)
        if wp.static(SED):
            ii = second_invariant(eps)  # eq. 3.26
            p_eff = tait_pressure(rho_i, row.rho0, row.b, row.gamma)  # the EOS's, before the tension floor
            if wp.static(PORE):
                p_eff = effective_pressure(p_i, pore_pressure(rho_i, row.rho0, row.b_pore, row.gamma_pore))
            tau_y = yield_strength(row.alpha_dp, row.kappa_dp, p_eff)
            mu_s = row.mu
            if wp.static(RHEO):
                mu_s = hbp_viscosity(tau_y, row.mu, row.hbp_m, row.hbp_n, ii)
            mu_s = capped_viscosity(mu_s, row.mu_max)
            y = float(1.0)
            if wp.static(YIELD):
                y = y_old
                if decide == 1:
                    # yielded while the rate criterion holds or the skeleton cannot hold the particle; the
                    # holding test applies to yielded particles too, so a released face stays released while it
                    # accelerates (with it on un-yielded particles only, the onset depended on dt)
                    y = wp.max(is_yielded(tau_y, mu_s, ii),
                               is_unheld(tau_y, holding_stress(rho_i, a_i, sim.hold_len)))
                    if wp.static(ITR):
                        y = wp.max(y, is_dragged(tau_y, tau_if_i))
            mu_s = viscosity(mu_s, y, nu_t, rho_i, row, a)
            mu = row.sed * mu_s + (1.0 - row.sed) * mu
            yld = row.sed * y + (1.0 - row.sed)
        return mu, yld

    loop = neighbour_loop(grad_pair, StressCtx, Acc, plan.periodic_x)

    @wp.kernel(module="unique", module_options=opts)
    def stress(pos: wp.array(dtype=wp.vec4), vel: wp.array(dtype=wp.vec4), uvisc: wp.array(dtype=wp.vec3),
               phase: wp.array(dtype=wp.int32), starts: wp.array(dtype=wp.int32), grid: Grid, sim: Sim,
               rows: wp.array(dtype=PhaseRow), jtab: wp.array(dtype=wp.vec4), yielded: wp.array(dtype=float),
               acc: wp.array(dtype=wp.vec3), tau_if: wp.array(dtype=float), out: Out, decide: int):
        i = wp.tid()
        p4 = pos[i]
        v4 = vel[i]
        c = cells(StressCtx(), wp.vec3(p4[0], p4[1], p4[2]), starts, grid, sim, pos, phase)
        c.ui = uvisc[i]
        c.ph_i = phase[i]
        c.vel = uvisc
        c.jtab = jtab
        c.yielded = yielded
        a = loop(c, Acc())
        row = rows[c.ph_i]
        g = a.g
        if wp.static(GC):  # effects/gradient_correction.py
            g = corrected_gradient(g, a.lm, DIM)
        eps = strain_rate(g)  # eq. 3.12
        # the whole neighbourhood's strain rate, the other phase's slip included: what the eddy viscosity sees
        eps_all = eps
        if wp.static(IFV):
            eps_all = strain_rate(g + a.gx)
        tif = float(0.0)
        if wp.static(ITR):
            tif = tau_if[i]
        mu, yld = constitutive(eps, eps_all, row, p4[3], v4[3], a, sim, acc[i], tif, flag(yielded, i), decide)
        tau = (2.0 * mu) * eps  # eq. 3.13 with the particle's own viscosity
        out.tau_a[i] = pack_a(tau)
        out.tau_b[i] = pack_b(tau)
        # viscous time-step limit (eq. 3.9) over the particles whose viscosity diffuses a velocity that is
        # integrated: those that move, and un-yielded sediment next to one that takes its stress (eq. 3.5: the
        # plug's apparent viscosity acts on that neighbour). Walls and plugs inside plugs do not count.
        moving = row.mobile * (1.0 - row.sed * (1.0 - wp.max(yld, a.feel)))
        out.nu_dt[i] = moving * mu / p4[3]
        out.mu_eff[i] = mu
        if wp.static(FLAGS):
            out.yield_next[i] = yld
        store(i, out, a)

    stress.scour_structs = {"out": Out}
    return stress

"""Interaction passes generated for an effect plan.

`make_passes(plan)` returns Warp kernels specialised with `wp.static` switches: the code of an effect the plan
does not name is dropped at code generation, so it is never compiled or run. Per-phase constants come from the
phase table (indexed by phase id), not from branches.

Passes (cell-sorted arrays, positions relative to the grid origin, 2-D runs with z = 0):
  stress (only with the stress-form viscosity): velocity gradient -> tau = 2 mu eps  (eqs. 3.12-3.13)
  rates: continuity (3.4) + delta-SPH (3.16) -> d rho/dt; pressure + viscous stress (3.5) or artificial
         viscosity, + gravity -> du/dt.
"""

from __future__ import annotations

import functools
import os

import warp as wp

from scourhpc.effects.artificial_viscosity import artificial_pair
from scourhpc.effects.continuity import continuity_pair
from scourhpc.effects.delta_sph import delta_pair, hydrostatic_drho, hydrostatic_scale
from scourhpc.effects.eos import tait_density, tait_pressure
from scourhpc.effects.gradient_correction import corrected_gradient, moment_pair
from scourhpc.effects.interface_traction import interface_traction, is_dragged
from scourhpc.effects.interface_viscosity import interface_viscosity
from scourhpc.effects.kernel import wendland_f, wendland_w
from scourhpc.effects.les import smagorinsky_nu
from scourhpc.effects.mirror_boundary import wall_pressure_value
from scourhpc.effects.plug_anchor import FLOATING, anchor_link, anchored
from scourhpc.effects.pore_pressure import effective_pressure, pore_pressure
from scourhpc.effects.pressure import pressure_pair
from scourhpc.effects.rheology import capped_viscosity, hbp_viscosity
from scourhpc.effects.seepage import seepage_pair
from scourhpc.effects.suspension import concentration, solids_fraction, vand_viscosity
from scourhpc.effects.viscosity import pack_a, pack_b, second_invariant, strain_rate, stress_pair, unpack
from scourhpc.effects.yield_dp import holding_stress, is_unheld, is_yielded, yield_strength
from scourhpc.kernels import FORWARD_ONLY
from scourhpc.kernels.neighbours import Grid, cell_range, row_gap2, run_range, scan_hi, scan_lo
from scourhpc.kernels.rows import PhaseRow, Sim
from scourhpc.plan import Plan


class Passes:
    def __init__(self, stress, rates, wall_ghosts=None, plug_velocity=None, plug_anchor=None):
        self.stress = stress
        self.rates = rates
        self.wall_ghosts = wall_ghosts  # the walls' ghost velocity (stress form) and/or mirror pressure
        self.plug_velocity = plug_velocity
        self.plug_anchor = plug_anchor  # with plug_velocity: each plug's path length to the walls

    @property
    def mirror_passes(self) -> bool:
        """Whether a pass reads around the walls' mirror points (the MPI halo must reach past them)."""
        return self.wall_ghosts is not None


def fast_math_for(device: str, plan: Plan | None = None) -> bool:
    """fast_math (approximate division and sqrt) on CUDA: 1.45x faster passes on an H200 (BENCHMARKS.md), float32
    results within rounding of the exact build for water scenes. Off on the CPU, where the tests compare against
    float64 references, and off for sediment plans: erodible_dambreak2d turned NaN within 20 steps on an H200 with
    it (exact math ran clean; cause not yet found). SCOURHPC_FAST_MATH=0/1 overrides."""
    env = os.environ.get("SCOURHPC_FAST_MATH")
    if env in ("0", "1"):
        return env == "1"
    if plan is not None and plan.sediment:
        return False
    return str(device).startswith("cuda")


@functools.cache
def make_passes(plan: Plan, fast_math: bool = False) -> Passes:
    _OPTS = {"fast_math": fast_math, **FORWARD_ONLY}
    LAM = plan.laminar
    AV = plan.artificial
    DEL = plan.delta_sph
    GRAV = plan.gravity
    PER = plan.periodic_x
    DHYD = plan.delta_hydrostatic
    LES = plan.les
    SED = plan.sediment
    YIELD = plan.yield_dp
    PORE = plan.pore_pressure
    RHEO = plan.rheology
    SEEP = plan.seepage
    SUSP = plan.suspension
    BACKP = plan.background_pressure
    GC = plan.gradient_correction
    IFV = plan.interface_viscosity
    MDBC = plan.mirror_boundary
    ITR = plan.interface_traction
    DIM = plan.dim

    @wp.func
    def image(xij: wp.vec3, grid: Grid) -> wp.vec3:
        if wp.static(PER):
            return wp.vec3(xij[0] - grid.period_x * wp.round(xij[0] / grid.period_x), xij[1], xij[2])
        return xij

    @wp.func
    def shepard_pair(j: int, xi: wp.vec3, pos: wp.array(dtype=wp.vec4), vel: wp.array(dtype=wp.vec4),
                     phase: wp.array(dtype=wp.int32), rows: wp.array(dtype=PhaseRow), sim: Sim, grid: Grid,
                     acc: wp.vec4) -> wp.vec4:
        """j's velocity with its SPH weight (m_j / rho_j) W_ij, and that weight, added to acc (a wall j brings its
        prescribed velocity)."""
        pj = pos[j]
        xij = image(xi - wp.vec3(pj[0], pj[1], pj[2]), grid)
        r2 = wp.dot(xij, xij)
        if r2 < sim.support2:
            w = rows[phase[j]].mass / pj[3] * wendland_w(wp.sqrt(r2) * sim.inv_h, sim.ad)
            vj = vel[j]
            acc += wp.vec4(w * vj[0], w * vj[1], w * vj[2], w)
        return acc

    @wp.func
    def plug_pair(j: int, xi: wp.vec3, pos: wp.array(dtype=wp.vec4), vel: wp.array(dtype=wp.vec4),
                  phase: wp.array(dtype=wp.int32), rows: wp.array(dtype=PhaseRow), sim: Sim, grid: Grid,
                  fixed: float, anchor: wp.array(dtype=float), acc: wp.vec4) -> wp.vec4:
        """One neighbour of a plug: sediment and walls into its Shepard mean (other phases do not carry it); an
        anchored plug (fixed = 1) takes the walls and the other anchored plugs only (effects/plug_anchor.py)."""
        row = rows[phase[j]]
        if row.mobile < 0.5 or (row.sed > 0.5 and (fixed < 0.5 or anchored(anchor[j], sim.anchor_reach) > 0.5)):
            acc = shepard_pair(j, xi, pos, vel, phase, rows, sim, grid, acc)
        return acc

    @wp.func
    def mirror_pair(j: int, xm: wp.vec3, pos: wp.array(dtype=wp.vec4), vel: wp.array(dtype=wp.vec4),
                    phase: wp.array(dtype=wp.int32), rows: wp.array(dtype=PhaseRow), sim: Sim, grid: Grid,
                    s0: wp.vec4, sd: wp.vec3, sdd: wp.mat33, sud: wp.mat33, ulo: wp.vec3, uhi: wp.vec3,
                    sp: wp.vec4, spd: wp.vec3):
        """Moments of the mobile particles around the mirror point xm for the weighted linear (MLS) fits of
        wall_ghosts, d = (x_j - xm) / h: sum w (u, 1), sum w d, sum w d d^T; for the velocity (stress form)
        sum w u d^T and the range of u; for the pressure (mirror-pressure walls) sum w (p, rho), the range of p
        (sp = (sum w p, sum w rho, p_lo, p_hi)) and sum w p d."""
        pj = pos[j]
        dj = image(wp.vec3(pj[0], pj[1], pj[2]) - xm, grid)
        r2 = wp.dot(dj, dj)
        if r2 < sim.support2:
            row = rows[phase[j]]
            if row.mobile > 0.5:
                w = row.mass / pj[3] * wendland_w(wp.sqrt(r2) * sim.inv_h, sim.ad)
                vj = vel[j]
                u = wp.vec3(vj[0], vj[1], vj[2])
                d = dj * sim.inv_h
                s0 += wp.vec4(w * u[0], w * u[1], w * u[2], w)
                sd += w * d
                sdd += w * wp.outer(d, d)
                if wp.static(LAM):
                    sud += w * wp.outer(u, d)
                    ulo = wp.min(ulo, u)
                    uhi = wp.max(uhi, u)
                if wp.static(MDBC):
                    p = vj[3]
                    sp = wp.vec4(sp[0] + w * p, sp[1] + w * pj[3], wp.min(sp[2], p), wp.max(sp[3], p))
                    spd += (w * p) * d
        return s0, sd, sdd, sud, ulo, uhi, sp, spd

    @wp.kernel(module="unique", module_options=_OPTS)
    def wall_ghosts(pos: wp.array(dtype=wp.vec4), vel: wp.array(dtype=wp.vec4), phase: wp.array(dtype=wp.int32),
                    mirror: wp.array(dtype=wp.vec3), starts: wp.array(dtype=wp.int32), grid: Grid, sim: Sim,
                    rows: wp.array(dtype=PhaseRow), uvisc: wp.array(dtype=wp.vec3), rhod: wp.array(dtype=wp.float64)):
        """What the walls show the fluid, from the fluid around each wall particle's mirror point across the wall
        (one neighbour loop for both parts).

        Velocity (stress form): the velocity the stress pass sees, u itself for fluid; for a wall particle the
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
        xi = wp.vec3(p4[0], p4[1], p4[2]) + mirror[i]
        lo = scan_lo(xi, grid)
        hi = scan_hi(xi, grid)
        s0 = wp.vec4()
        sd = wp.vec3()
        sdd = wp.mat33()
        sud = wp.mat33()
        ulo = wp.vec3(1.0e30, 1.0e30, 1.0e30)
        uhi = wp.vec3(-1.0e30, -1.0e30, -1.0e30)
        sp = wp.vec4(0.0, 0.0, 1.0e30, -1.0e30)
        spd = wp.vec3()
        for cz in range(lo[2], hi[2] + 1):
            for cy in range(lo[1], hi[1] + 1):
                if row_gap2(xi, cy, cz, grid) < sim.support2:
                    if wp.static(PER):
                        for cx in range(lo[0], hi[0] + 1):
                            rr = cell_range(starts, cx, cy, cz, grid)
                            for j in range(rr[0], rr[1]):
                                s0, sd, sdd, sud, ulo, uhi, sp, spd = mirror_pair(
                                    j, xi, pos, vel, phase, rows, sim, grid, s0, sd, sdd, sud, ulo, uhi, sp, spd)
                    else:
                        rr = run_range(starts, lo[0], hi[0], cy, cz, grid)
                        for j in range(rr[0], rr[1]):
                            s0, sd, sdd, sud, ulo, uhi, sp, spd = mirror_pair(
                                j, xi, pos, vel, phase, rows, sim, grid, s0, sd, sdd, sud, ulo, uhi, sp, spd)
        if wp.static(LAM):
            ut = wp.vec3()
            if s0[3] > 0.0:
                inv_w = 1.0 / s0[3]
                ub = wp.vec3(s0[0], s0[1], s0[2]) * inv_w  # Shepard average
                db = sd * inv_w  # weighted centroid offset from the mirror point, in h
                cov = sdd * inv_w - wp.outer(db, db) + wp.diag(wp.vec3(1.0e-4, 1.0e-4, 1.0e-4))
                grad = (sud * inv_w - wp.outer(ub, db)) * wp.inverse(cov)  # du/d(x/h) of the weighted fit
                ut = wp.min(wp.max(ub - grad * db, ulo), uhi)
            uvisc[i] = 2.0 * u - ut
        if wp.static(MDBC):
            head = float(0.0)  # rho g . (x_w - x_m): the hydrostatic rise from the mirror point to the wall particle
            if s0[3] > 0.0:
                head = sp[1] / s0[3] * wp.dot(sim.gravity, -mirror[i])
            p = wall_pressure_value(wp.vec2(sp[0], s0[3]), sd, sdd, spd, -mirror[i] * sim.inv_h, sp[2], sp[3],
                                    head)
            rho = tait_density(p, row.rho0, row.b, row.gamma)
            rhod[i] = wp.float64(rho)
            pos[i] = wp.vec4(p4[0], p4[1], p4[2], rho)
            vel[i] = wp.vec4(v4[0], v4[1], v4[2], tait_pressure(rho, row.rho0, row.b, row.gamma))

    @wp.func
    def grad_pair(j: int, xi: wp.vec3, ui: wp.vec3, ph_i: int, pos: wp.array(dtype=wp.vec4),
                  vel: wp.array(dtype=wp.vec3), phase: wp.array(dtype=wp.int32), jtab: wp.array(dtype=wp.vec4),
                  yield_in: wp.array(dtype=float), sim: Sim, grid: Grid, g: wp.mat33, gx: wp.mat33, lm: wp.mat33,
                  vols: wp.vec2, feel: float):
        """One neighbour's part of the velocity gradient (eq. 3.12), g over i's own phase and the walls, gx over
        the other mobile phases (kept apart only with the interface-viscosity effect), the moment matrix and the
        volumes; with the yield criterion, feel = 1 once a neighbour that moves takes i's stress (eq. 3.5)."""
        pj = pos[j]
        xij = image(xi - wp.vec3(pj[0], pj[1], pj[2]), grid)
        r2 = wp.dot(xij, xij)
        if r2 < sim.support2:
            ph_j = phase[j]
            jt = jtab[ph_j]
            vol_j = jt[0] / pj[3]
            if wp.static(SUSP):  # eq. 3.40: volumes of yielded saturated sediment over all volumes in 2h
                vols += wp.vec2(vol_j, vol_j * jt[2] * yield_in[j])
            if wp.static(YIELD):  # j moves (not a wall, not un-yielded sediment) and takes i's stress
                mv = (1.0 - jt[3]) * (1.0 - jt[2] * (1.0 - yield_in[j]))
                if wp.static(IFV):  # across phases the interface pair carries the harmonic-mean viscosity
                    if ph_j != ph_i:
                        mv = 0.0
                feel = wp.max(feel, mv)
            if r2 > 0.0:
                q = wp.sqrt(r2) * sim.inv_h
                gw = wendland_f(q, sim.ad, sim.inv_h2) * xij
                dg = vol_j * wp.outer(vel[j] - ui, gw)
                own = int(1)
                if wp.static(IFV):  # j of another mobile phase (the interface-viscosity effect)
                    if ph_j != ph_i and jt[3] < 0.5:
                        gx += dg
                        own = 0
                if own == 1:
                    g += dg
                    if wp.static(GC):
                        lm += moment_pair(vol_j, xij, gw)
        return g, gx, lm, vols, feel

    @wp.func
    def constitutive(eps: wp.mat33, eps_all: wp.mat33, row: PhaseRow, rho_i: float, p_i: float, vols: wp.vec2,
                     sim: Sim, a_i: wp.vec3, tau_if_i: float, y_old: float, decide: int):
        """Viscosity of particle i and its yielded flag: Newtonian (3.13) + LES (3.14) for the liquid; for
        sediment the skeleton pressure (3.31-3.34) sets the Drucker-Prager strength (3.28-3.30), HBP gives the
        apparent viscosity (3.35), bounded by the law's mu_max (rheology.py), and yielded particles whose solids
        fraction is below the suspension threshold take Vand's (3.42) of the liquid's laminar + eddy viscosity
        (3.41: "mu the viscosity of eq. 3.14"). The flag is decided once per step (decide = 1, the corrector's
        evaluation) from the rate criterion (3.30) on the particle's own strain rate, the holding stress of its
        unconstrained acceleration a_i (yield_dp.py) or the other phase's traction tau_if_i (3.21,
        interface_traction.py); the predictor's evaluation keeps y_old. The eddy viscosity takes the strain rate
        over all neighbours, eps_all: the flow's shear against the bed is what a mixing length next to a wall
        measures. Table-driven: every row evaluates the same code, row.sed selects."""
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
            if wp.static(SUSP):
                c_s = solids_fraction(concentration(vols[1], vols[0]), row.porosity)
                if y > 0.5 and c_s < row.c_threshold:
                    mu_s = vand_viscosity(row.mu_liquid + rho_i * nu_t, c_s, row.c_threshold)
            mu = row.sed * mu_s + (1.0 - row.sed) * mu
            yld = row.sed * y + (1.0 - row.sed)
        return mu, yld

    @wp.kernel(module="unique", module_options=_OPTS)
    def stress(pos: wp.array(dtype=wp.vec4), vel: wp.array(dtype=wp.vec4), uvisc: wp.array(dtype=wp.vec3),
               phase: wp.array(dtype=wp.int32),
               starts: wp.array(dtype=wp.int32), grid: Grid, sim: Sim, rows: wp.array(dtype=PhaseRow),
               jtab: wp.array(dtype=wp.vec4), yield_in: wp.array(dtype=float), tau_a: wp.array(dtype=wp.vec3),
               tau_b: wp.array(dtype=wp.vec3), nu_dt: wp.array(dtype=float), yield_out: wp.array(dtype=float),
               conc: wp.array(dtype=float), mu_eff: wp.array(dtype=float), acc: wp.array(dtype=wp.vec3),
               tau_if: wp.array(dtype=float), decide: int):
        i = wp.tid()
        p4 = pos[i]
        xi = wp.vec3(p4[0], p4[1], p4[2])
        v4 = vel[i]
        ui = uvisc[i]
        lo = scan_lo(xi, grid)
        hi = scan_hi(xi, grid)
        ph_i = phase[i]
        g = wp.mat33()
        gx = wp.mat33()
        lm = wp.mat33()
        vols = wp.vec2()
        feel = float(0.0)
        for cz in range(lo[2], hi[2] + 1):
            for cy in range(lo[1], hi[1] + 1):
                if row_gap2(xi, cy, cz, grid) < sim.support2:
                    if wp.static(PER):
                        for cx in range(lo[0], hi[0] + 1):
                            rr = cell_range(starts, cx, cy, cz, grid)
                            for j in range(rr[0], rr[1]):
                                g, gx, lm, vols, feel = grad_pair(j, xi, ui, ph_i, pos, uvisc, phase, jtab,
                                                                  yield_in, sim, grid, g, gx, lm, vols, feel)
                    else:
                        rr = run_range(starts, lo[0], hi[0], cy, cz, grid)
                        for j in range(rr[0], rr[1]):
                            g, gx, lm, vols, feel = grad_pair(j, xi, ui, ph_i, pos, uvisc, phase, jtab, yield_in,
                                                              sim, grid, g, gx, lm, vols, feel)
        row = rows[ph_i]
        if wp.static(GC):  # effects/gradient_correction.py
            g = corrected_gradient(g, lm, DIM)
        eps = strain_rate(g)  # eq. 3.12
        # the whole neighbourhood's strain rate, the other phase's slip included: what the eddy viscosity sees
        eps_all = eps
        if wp.static(IFV):
            eps_all = strain_rate(g + gx)
        tif = float(0.0)
        if wp.static(ITR):
            tif = tau_if[i]
        mu, yld = constitutive(eps, eps_all, row, p4[3], v4[3], vols, sim, acc[i], tif, yield_in[i], decide)
        tau = (2.0 * mu) * eps  # eq. 3.13 with the particle's own viscosity
        tau_a[i] = pack_a(tau)
        tau_b[i] = pack_b(tau)
        # viscous time-step limit (eq. 3.9) over the particles whose viscosity diffuses a velocity that is
        # integrated: those that move, and un-yielded sediment next to one that takes its stress (eq. 3.5: the
        # plug's apparent viscosity acts on that neighbour). Walls and plugs inside plugs do not count.
        moving = row.mobile * (1.0 - row.sed * (1.0 - wp.max(yld, feel)))
        nu_dt[i] = moving * mu / p4[3]
        mu_eff[i] = mu
        yield_out[i] = yld
        if wp.static(SUSP):
            conc[i] = concentration(vols[1], vols[0])

    @wp.func
    def rate_pair(j: int, xi: wp.vec3, ui: wp.vec3, rho_i: float, p_i: float, ph_i: int, c_i: float,
                  rho_h: float, dcoef: float, tau_i: wp.mat33, pos: wp.array(dtype=wp.vec4),
                  vel: wp.array(dtype=wp.vec4),
                  phase: wp.array(dtype=wp.int32), jtab: wp.array(dtype=wp.vec4), tau_a: wp.array(dtype=wp.vec3),
                  tau_b: wp.array(dtype=wp.vec3), uvisc: wp.array(dtype=wp.vec3), mu_eff: wp.array(dtype=float),
                  mu_i: float, sim: Sim, grid: Grid, k_i: float, plug_i: float, yielded: wp.array(dtype=float),
                  acc: wp.vec3, drho: float, aif: wp.vec3):
        pj = pos[j]
        xij = image(xi - wp.vec3(pj[0], pj[1], pj[2]), grid)
        r2 = wp.dot(xij, xij)
        if r2 < sim.support2 and r2 > 0.0:
            vj = vel[j]
            rho_j = pj[3]
            uij = ui - wp.vec3(vj[0], vj[1], vj[2])
            ph_j = phase[j]
            jt = jtab[ph_j]
            m_j = jt[0]
            f = wendland_f(wp.sqrt(r2) * sim.inv_h, sim.ad, sim.inv_h2)
            gw = f * xij
            vol_j = m_j / rho_j
            rigid = float(0.0)
            if wp.static(YIELD):  # two plugs: their relative motion is no strain (section 3.4.3; see rates)
                if plug_i > 0.0:  # only a plug reads its neighbour's flag
                    rigid = plug_i * jt[2] * (1.0 - yielded[j])
            drho += (1.0 - rigid) * continuity_pair(rho_i, vol_j, uij, gw)  # eq. 3.4
            if wp.static(DEL):
                if ph_j == ph_i:  # per phase, section 3.3.2
                    dh = float(0.0)
                    if wp.static(DHYD):
                        dh = hydrostatic_drho(rho_h, c_i, sim.gravity, xij)
                    drho += delta_pair(dcoef, vol_j, rho_i, rho_j, dh, f, r2, sim.eta2_delta)
            p_j = vj[3]
            if wp.static(BACKP):  # sigma = -(p + p_b) I + tau in eq. 3.5 (effects/pressure.py)
                p_j += sim.p_back
            acc += pressure_pair(m_j, p_i, p_j, rho_i, rho_j, gw)  # eq. 3.5, -p part
            if wp.static(LAM):
                # fluid-wall pair: Morris et al. (1997) viscous term against the wall's mirror-ghost velocity.
                # The stress form with the walls' own tau extends tau evenly across the wall, which cancels the
                # stress divergence at the first fluid layer (measured: 80 % slip in poiseuille_bingham2d);
                # with this pair term the channel profile is within 3.2 % (Newtonian) of the analytic one.
                mu_m = float(-1.0)  # the pair's Morris viscosity; < 0: the stress form of eq. 3.5
                cross = int(0)
                if jt[3] > 0.5 and mu_i > 0.0:
                    mu_m = mu_i
                if wp.static(IFV):  # a pair of two mobile phases: the interface-viscosity effect's harmonic mean
                    if ph_j != ph_i and jt[3] < 0.5:
                        mu_m = interface_viscosity(mu_i, mu_eff[j])
                        cross = 1
                if mu_m >= 0.0:
                    da = (m_j * 2.0 * mu_m / (rho_i * rho_j) * wp.dot(xij, gw) / (r2 + sim.eta2_av)) * (ui - uvisc[j])
                    acc += da
                    if wp.static(ITR):  # the other phase's pull, for the traction (effects/interface_traction.py)
                        if cross == 1:
                            aif += da
                else:
                    acc += stress_pair(m_j, tau_i, unpack(tau_a[j], tau_b[j]), rho_i, rho_j, gw)  # eq. 3.5, tau part
            if wp.static(AV):
                acc += artificial_pair(sim.alpha, sim.h, m_j, c_i, jt[1], rho_i, rho_j, uij, xij, r2, sim.eta2_av,
                                       gw)
            if wp.static(SEEP):  # eq. 3.39, k_i = K of yielded sediment i (0 otherwise)
                w = wendland_w(wp.sqrt(r2) * sim.inv_h, sim.ad)
                acc += seepage_pair(m_j, rho_i, rho_j, k_i, uij, xij, r2, sim.h * sim.h, w)
        return acc, drho, aif

    @wp.kernel(module="unique", module_options=_OPTS)
    def rates(pos: wp.array(dtype=wp.vec4), vel: wp.array(dtype=wp.vec4), phase: wp.array(dtype=wp.int32),
              starts: wp.array(dtype=wp.int32), grid: Grid, sim: Sim, rows: wp.array(dtype=PhaseRow),
              jtab: wp.array(dtype=wp.vec4), tau_a: wp.array(dtype=wp.vec3), tau_b: wp.array(dtype=wp.vec3),
              yielded: wp.array(dtype=float), uvisc: wp.array(dtype=wp.vec3), mu_eff: wp.array(dtype=float),
              acc_out: wp.array(dtype=wp.vec3), drho_out: wp.array(dtype=float), tau_if: wp.array(dtype=float)):
        i = wp.tid()
        p4 = pos[i]
        xi = wp.vec3(p4[0], p4[1], p4[2])
        rho_i = p4[3]
        v4 = vel[i]
        ui = wp.vec3(v4[0], v4[1], v4[2])
        p_i = v4[3]
        if wp.static(BACKP):
            p_i += sim.p_back
        ph_i = phase[i]
        row = rows[ph_i]
        dcoef = sim.delta_h * row.c0 * row.delta
        mu_i = float(0.0)
        if wp.static(LAM):
            mu_i = mu_eff[i] * row.mobile
        k_i = float(0.0)
        if wp.static(SEEP):
            k_i = row.darcy * row.sed * yielded[i]
        # Un-yielded sediment does not deform (section 3.4.3): in the paper plugs never move, so a pair of plugs adds
        # nothing to the continuity equation. Here plugs are carried at their neighbours' mean velocity
        # (plug_velocity), a field that is not rigid; its divergence compressed the resting part of a collapsing
        # column by 0.1 % (up to 3.9 x lithostatic at dx = 0.0025), which only the delta-SPH diffusion relaxed,
        # more slowly the finer the resolution (BENCHMARKS.md). So plug-plug pairs are left out of eq. 3.4.
        plug_i = float(0.0)
        if wp.static(YIELD):
            plug_i = row.sed * (1.0 - yielded[i])
        # hydrostatic density slope of the Fourtakas correction at this particle's density (effects/delta_sph.py)
        rho_h = row.rho0
        if wp.static(DHYD):
            rho_h = hydrostatic_scale(rho_i, row.rho0, row.gamma)
        tau_i = wp.mat33()
        if wp.static(LAM):
            tau_i = unpack(tau_a[i], tau_b[i])
        lo = scan_lo(xi, grid)
        hi = scan_hi(xi, grid)
        acc = wp.vec3()
        drho = float(0.0)
        aif = wp.vec3()
        for cz in range(lo[2], hi[2] + 1):
            for cy in range(lo[1], hi[1] + 1):
                if row_gap2(xi, cy, cz, grid) < sim.support2:
                    if wp.static(PER):
                        for cx in range(lo[0], hi[0] + 1):
                            rr = cell_range(starts, cx, cy, cz, grid)
                            for j in range(rr[0], rr[1]):
                                acc, drho, aif = rate_pair(j, xi, ui, rho_i, p_i, ph_i, row.c0, rho_h, dcoef, tau_i,
                                                           pos, vel, phase, jtab, tau_a, tau_b, uvisc, mu_eff, mu_i,
                                                           sim, grid, k_i, plug_i, yielded, acc, drho, aif)
                    else:
                        rr = run_range(starts, lo[0], hi[0], cy, cz, grid)
                        for j in range(rr[0], rr[1]):
                            acc, drho, aif = rate_pair(j, xi, ui, rho_i, p_i, ph_i, row.c0, rho_h, dcoef, tau_i,
                                                       pos, vel, phase, jtab, tau_a, tau_b, uvisc, mu_eff, mu_i, sim,
                                                       grid, k_i, plug_i, yielded, acc, drho, aif)
        if wp.static(GRAV):
            acc += sim.gravity
        acc_out[i] = acc
        if wp.static(ITR):
            tau_if[i] = row.sed * interface_traction(rho_i, aif, row.mass / rho_i, sim.face)
        if wp.static(MDBC):  # mirror-pressure walls take their density from the fluid, not from continuity
            drho *= row.mobile
        drho_out[i] = drho

    @wp.func
    def anchor_pair(i: int, j: int, xi: wp.vec3, pos: wp.array(dtype=wp.vec4), phase: wp.array(dtype=wp.int32),
                    rows: wp.array(dtype=PhaseRow), yielded: wp.array(dtype=float), anchor: wp.array(dtype=float),
                    sim: Sim, grid: Grid, d: float) -> float:
        """d lowered by the path through neighbour j (a wall, or another plug and its path)."""
        if j == i:
            return d
        pj = pos[j]
        r = wp.length(image(xi - wp.vec3(pj[0], pj[1], pj[2]), grid))
        rj = rows[phase[j]]
        return anchor_link(d, r, sim.h, anchor[j], 1.0 - rj.mobile, rj.sed * (1.0 - yielded[j]))

    @wp.kernel(module="unique", module_options=_OPTS)
    def plug_anchor(pos: wp.array(dtype=wp.vec4), phase: wp.array(dtype=wp.int32), starts: wp.array(dtype=wp.int32),
                    grid: Grid, sim: Sim, rows: wp.array(dtype=PhaseRow), yielded: wp.array(dtype=float),
                    anchor: wp.array(dtype=float), anchor_next: wp.array(dtype=float)):
        """One sweep of each plug's path length to the walls through other plugs (effects/plug_anchor.py)."""
        i = wp.tid()
        row = rows[phase[i]]
        d = float(FLOATING)
        if row.sed > 0.5 and yielded[i] < 0.5:
            p4 = pos[i]
            xi = wp.vec3(p4[0], p4[1], p4[2])
            lo = scan_lo(xi, grid)
            hi = scan_hi(xi, grid)
            for cz in range(lo[2], hi[2] + 1):
                for cy in range(lo[1], hi[1] + 1):
                    if wp.static(PER):
                        for cx in range(lo[0], hi[0] + 1):
                            rr = cell_range(starts, cx, cy, cz, grid)
                            for j in range(rr[0], rr[1]):
                                d = anchor_pair(i, j, xi, pos, phase, rows, yielded, anchor, sim, grid, d)
                    else:
                        rr = run_range(starts, lo[0], hi[0], cy, cz, grid)
                        for j in range(rr[0], rr[1]):
                            d = anchor_pair(i, j, xi, pos, phase, rows, yielded, anchor, sim, grid, d)
        anchor_next[i] = d

    @wp.kernel(module="unique", module_options=_OPTS)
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
        xi = wp.vec3(p4[0], p4[1], p4[2])
        lo = scan_lo(xi, grid)
        hi = scan_hi(xi, grid)
        fixed = anchored(anchor[i], sim.anchor_reach)
        if fixed > 0.5:  # held through plugs by walls, which never move: part of a solid at rest (see above)
            uvisc[i] = wp.vec3()
            return
        acc = wp.vec4()
        for cz in range(lo[2], hi[2] + 1):
            for cy in range(lo[1], hi[1] + 1):
                if row_gap2(xi, cy, cz, grid) < sim.support2:
                    if wp.static(PER):
                        for cx in range(lo[0], hi[0] + 1):
                            rr = cell_range(starts, cx, cy, cz, grid)
                            for j in range(rr[0], rr[1]):
                                acc = plug_pair(j, xi, pos, vel, phase, rows, sim, grid, fixed, anchor, acc)
                    else:
                        rr = run_range(starts, lo[0], hi[0], cy, cz, grid)
                        for j in range(rr[0], rr[1]):
                            acc = plug_pair(j, xi, pos, vel, phase, rows, sim, grid, fixed, anchor, acc)
        uvisc[i] = wp.vec3(acc[0], acc[1], acc[2]) / acc[3]  # acc[3] > 0: i is in its own sum

    return Passes(stress=stress if LAM else None, rates=rates, wall_ghosts=wall_ghosts if (LAM or MDBC) else None,
                  plug_velocity=plug_velocity if (LAM and YIELD) else None,
                  plug_anchor=plug_anchor if (LAM and YIELD) else None)

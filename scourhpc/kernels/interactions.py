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
from scourhpc.effects.delta_sph import delta_pair, hydrostatic_drho
from scourhpc.effects.kernel import wendland_f
from scourhpc.effects.pressure import pressure_pair
from scourhpc.effects.viscosity import pack_a, pack_b, strain_rate, stress_pair, unpack
from scourhpc.kernels.neighbours import Grid, cell_range, row_gap2, run_range, scan_hi, scan_lo
from scourhpc.plan import Plan


@wp.struct
class Sim:
    h: float
    inv_h: float
    inv_h2: float
    ad: float  # Wendland normalisation a_d
    support2: float  # (2h)^2
    eta2_delta: float  # 0.1 h^2 (eq. 3.17)
    eta2_av: float  # 0.01 h^2
    delta_h: float  # delta_d h (eq. 3.16)
    alpha: float  # artificial viscosity
    gravity: wp.vec3


@wp.struct
class PhaseRow:
    rho0: float
    b: float
    gamma: float
    c0: float
    mass: float
    mu: float
    mobile: float
    rho_min: float
    delta: float
    kind: int


class Passes:
    def __init__(self, stress, rates):
        self.stress = stress
        self.rates = rates


def fast_math_for(device: str) -> bool:
    """fast_math (approximate division and sqrt) on CUDA: 1.45x faster passes on an H200 (BENCHMARKS.md), float32
    results within rounding of the exact build. Off on the CPU, where the tests compare against float64 references.
    SCOURHPC_FAST_MATH=0/1 overrides."""
    env = os.environ.get("SCOURHPC_FAST_MATH")
    if env in ("0", "1"):
        return env == "1"
    return str(device).startswith("cuda")


@functools.cache
def make_passes(plan: Plan, fast_math: bool = False) -> Passes:
    _OPTS = {"fast_math": fast_math}
    DIM3 = plan.dim == 3
    LAM = plan.laminar
    AV = plan.artificial
    DEL = plan.delta_sph
    GRAV = plan.gravity
    PER = plan.periodic_x
    DHYD = plan.delta_hydrostatic

    @wp.func
    def image(xij: wp.vec3, grid: Grid) -> wp.vec3:
        if wp.static(PER):
            return wp.vec3(xij[0] - grid.period_x * wp.round(xij[0] / grid.period_x), xij[1], xij[2])
        return xij

    @wp.func
    def grad_pair(j: int, xi: wp.vec3, ui: wp.vec3, pos: wp.array(dtype=wp.vec4), vel: wp.array(dtype=wp.vec4),
                  phase: wp.array(dtype=wp.int32), jtab: wp.array(dtype=wp.vec2), sim: Sim, grid: Grid,
                  g: wp.mat33) -> wp.mat33:
        pj = pos[j]
        xij = image(xi - wp.vec3(pj[0], pj[1], pj[2]), grid)
        r2 = wp.dot(xij, xij)
        if r2 < sim.support2 and r2 > 0.0:
            vj = vel[j]
            q = wp.sqrt(r2) * sim.inv_h
            gw = wendland_f(q, sim.ad, sim.inv_h2) * xij
            vol_j = jtab[phase[j]][0] / pj[3]
            g += vol_j * wp.outer(wp.vec3(vj[0], vj[1], vj[2]) - ui, gw)
        return g

    @wp.kernel(module="unique", module_options=_OPTS)
    def stress(pos: wp.array(dtype=wp.vec4), vel: wp.array(dtype=wp.vec4), phase: wp.array(dtype=wp.int32),
               starts: wp.array(dtype=wp.int32), grid: Grid, sim: Sim, rows: wp.array(dtype=PhaseRow),
               jtab: wp.array(dtype=wp.vec2), tau_a: wp.array(dtype=wp.vec3), tau_b: wp.array(dtype=wp.vec3)):
        i = wp.tid()
        p4 = pos[i]
        xi = wp.vec3(p4[0], p4[1], p4[2])
        v4 = vel[i]
        ui = wp.vec3(v4[0], v4[1], v4[2])
        lo = scan_lo(xi, grid)
        hi = scan_hi(xi, grid)
        g = wp.mat33()
        for cz in range(lo[2], hi[2] + 1):
            for cy in range(lo[1], hi[1] + 1):
                if row_gap2(xi, cy, cz, grid) < sim.support2:
                    if wp.static(PER):
                        for cx in range(lo[0], hi[0] + 1):
                            rr = cell_range(starts, cx, cy, cz, grid)
                            for j in range(rr[0], rr[1]):
                                g = grad_pair(j, xi, ui, pos, vel, phase, jtab, sim, grid, g)
                    else:
                        rr = run_range(starts, lo[0], hi[0], cy, cz, grid)
                        for j in range(rr[0], rr[1]):
                            g = grad_pair(j, xi, ui, pos, vel, phase, jtab, sim, grid, g)
        tau = (2.0 * rows[phase[i]].mu) * strain_rate(g)  # eqs. 3.12-3.13
        tau_a[i] = pack_a(tau)
        tau_b[i] = pack_b(tau)

    @wp.func
    def rate_pair(j: int, xi: wp.vec3, ui: wp.vec3, rho_i: float, p_i: float, ph_i: int, c_i: float,
                  rho0_i: float, dcoef: float, tau_i: wp.mat33, pos: wp.array(dtype=wp.vec4), vel: wp.array(dtype=wp.vec4),
                  phase: wp.array(dtype=wp.int32), jtab: wp.array(dtype=wp.vec2), tau_a: wp.array(dtype=wp.vec3),
                  tau_b: wp.array(dtype=wp.vec3), sim: Sim, grid: Grid, acc: wp.vec3, drho: float):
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
            drho += continuity_pair(rho_i, vol_j, uij, gw)  # eq. 3.4
            if wp.static(DEL):
                if ph_j == ph_i:  # per phase, section 3.3.2
                    dh = float(0.0)
                    if wp.static(DHYD):
                        dh = hydrostatic_drho(rho0_i, c_i, sim.gravity, xij)
                    drho += delta_pair(dcoef, vol_j, rho_i, rho_j, dh, f, r2, sim.eta2_delta)
            acc += pressure_pair(m_j, p_i, vj[3], rho_i, rho_j, gw)  # eq. 3.5, -p part
            if wp.static(LAM):
                acc += stress_pair(m_j, tau_i, unpack(tau_a[j], tau_b[j]), rho_i, rho_j, gw)  # eq. 3.5, tau part
            if wp.static(AV):
                acc += artificial_pair(sim.alpha, sim.h, m_j, c_i, jt[1], rho_i, rho_j, uij, xij, r2, sim.eta2_av,
                                       gw)
        return acc, drho

    @wp.kernel(module="unique", module_options=_OPTS)
    def rates(pos: wp.array(dtype=wp.vec4), vel: wp.array(dtype=wp.vec4), phase: wp.array(dtype=wp.int32),
              starts: wp.array(dtype=wp.int32), grid: Grid, sim: Sim, rows: wp.array(dtype=PhaseRow),
              jtab: wp.array(dtype=wp.vec2), tau_a: wp.array(dtype=wp.vec3), tau_b: wp.array(dtype=wp.vec3),
              acc_out: wp.array(dtype=wp.vec3), drho_out: wp.array(dtype=float)):
        i = wp.tid()
        p4 = pos[i]
        xi = wp.vec3(p4[0], p4[1], p4[2])
        rho_i = p4[3]
        v4 = vel[i]
        ui = wp.vec3(v4[0], v4[1], v4[2])
        p_i = v4[3]
        ph_i = phase[i]
        row = rows[ph_i]
        dcoef = sim.delta_h * row.c0 * row.delta
        tau_i = wp.mat33()
        if wp.static(LAM):
            tau_i = unpack(tau_a[i], tau_b[i])
        lo = scan_lo(xi, grid)
        hi = scan_hi(xi, grid)
        acc = wp.vec3()
        drho = float(0.0)
        for cz in range(lo[2], hi[2] + 1):
            for cy in range(lo[1], hi[1] + 1):
                if row_gap2(xi, cy, cz, grid) < sim.support2:
                    if wp.static(PER):
                        for cx in range(lo[0], hi[0] + 1):
                            rr = cell_range(starts, cx, cy, cz, grid)
                            for j in range(rr[0], rr[1]):
                                acc, drho = rate_pair(j, xi, ui, rho_i, p_i, ph_i, row.c0, row.rho0, dcoef, tau_i,
                                                      pos, vel, phase, jtab, tau_a, tau_b, sim, grid, acc, drho)
                    else:
                        rr = run_range(starts, lo[0], hi[0], cy, cz, grid)
                        for j in range(rr[0], rr[1]):
                            acc, drho = rate_pair(j, xi, ui, rho_i, p_i, ph_i, row.c0, row.rho0, dcoef, tau_i, pos,
                                                  vel, phase, jtab, tau_a, tau_b, sim, grid, acc, drho)
        if wp.static(GRAV):
            acc += sim.gravity
        acc_out[i] = acc
        drho_out[i] = drho

    return Passes(stress=stress if LAM else None, rates=rates)

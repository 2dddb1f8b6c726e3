"""Predictor-corrector time integration (section 3.2.3; Monaghan 1989, as in SPHysics/DualSPHysics):

  predictor:  u^{n+1/2} = u^n + dt/2 F^n,  rho^{n+1/2} = rho^n + dt/2 D^n,  r^{n+1/2} = r^n + dt/2 u^n
  corrector:  u^{n+1} = u^n + dt F^{n+1/2}, rho^{n+1} = rho^n + dt D^{n+1/2},
              r^{n+1} = r^n + dt (u^n + dt/2 F^{n+1/2})

Positions are integrated in float64 (`posd`, absolute) and copied to the float32 working positions relative to
the grid origin, so a flume 30 m from the origin keeps its sub-micron steps. The predictor writes the half step
into the working copies only: posd and rhod stay at the step start, which the corrector reads (no copies of their
own; the velocity's step start is vel0). Densities too (`rhod`): a float32
rho ~ 1000 kg/m^3 drops increments below 3e-5 kg/m^3, which the viscous time steps of sediment flows produce.
Walls (mobile = 0) keep their prescribed velocity (zero, or a moving box's: a lifted gate) and move with it; their
density is floored at rho0 (DBC).
Unyielded sediment (yielded = 0 in a sediment row) does not deform (section 3.4.3: du/dt = 0): it moves as a
rigid plug at the velocity the plug pass gives it (kernels/plugs.py plug_velocity) — the same mobility
factor, from the table and the flag.
The step dt is read from a one-element device array (set by the host, or by reduce.select_dt in the steps that
run without a host read), so a captured CUDA graph of steps replays with each step's own dt.
"""

from __future__ import annotations

import warp as wp

from scourhpc.effects.boundary import dbc_density
from scourhpc.effects.eos import tait_pressure
from scourhpc.effects.particles import flag
from scourhpc.kernels import FORWARD_ONLY
from scourhpc.kernels.neighbours import wrap_x
from scourhpc.kernels.rows import PhaseRow

wp.set_module_options(FORWARD_ONLY)


@wp.func
def relative(x: wp.vec3d, origin: wp.vec3d, period_x: wp.float64) -> wp.vec3d:
    """The position relative to the grid origin, wrapped along a periodic x."""
    rel = x - origin
    if period_x > wp.float64(0.0):
        rel = wrap_x(rel, period_x)
    return rel


@wp.func
def working(i: int, rel: wp.vec3d, u: wp.vec3, rho_d: wp.float64, row: PhaseRow, pos: wp.array(dtype=wp.vec4),
            vel: wp.array(dtype=wp.vec4)):
    """The float32 working copies the evaluation reads: position and density, velocity and pressure."""
    rho = float(rho_d)
    pos[i] = wp.vec4(float(rel[0]), float(rel[1]), float(rel[2]), rho)
    p = tait_pressure(rho, row.rho0, row.b, row.gamma)
    # no skeleton tension (effects/pore_pressure.py): the momentum sees p >= p_pw in DP sediment
    p_floor = row.b_floor * (wp.pow(rho / row.rho0, row.gamma_pore) - 1.0)
    vel[i] = wp.vec4(u[0], u[1], u[2], p + row.skel_floor * wp.max(0.0, p_floor - p))


@wp.func
def store(i: int, x: wp.vec3d, u: wp.vec3, rho_d: wp.float64, row: PhaseRow, origin: wp.vec3d, period_x: wp.float64,
          posd: wp.array(dtype=wp.vec3d), rhod: wp.array(dtype=wp.float64), pos: wp.array(dtype=wp.vec4),
          vel: wp.array(dtype=wp.vec4)):
    rhod[i] = rho_d
    rel = relative(x, origin, period_x)
    if period_x > wp.float64(0.0):
        x = rel + origin
    posd[i] = x
    working(i, rel, u, rho_d, row, pos, vel)


@wp.func
def mobility(row: PhaseRow, yielded: float) -> float:
    return row.mobile * (1.0 - row.sed * (1.0 - yielded))


@wp.func
def velocity(u0: wp.vec3, du: wp.vec3, row: PhaseRow, mob: float, u_plug: wp.vec3) -> wp.vec3:
    """Walls keep their prescribed velocity; unyielded sediment moves as a rigid plug with the sediment around
    it (section 3.4.3, kernels/plugs.py plug_velocity); everything else integrates."""
    return mob * (u0 + du) + (1.0 - row.mobile) * u0 + (row.mobile - mob) * u_plug


@wp.func
def plug(uvisc: wp.array(dtype=wp.vec3), i: int, plug_on: int, row: PhaseRow, mob: float) -> wp.vec3:
    """The plug velocity of un-yielded sediment i (zero where there is no yield criterion or i is yielded)."""
    if plug_on == 0 or row.mobile - mob < 0.5:
        return wp.vec3()
    return uvisc[i]


@wp.kernel
def predictor(posd: wp.array(dtype=wp.vec3d), pos: wp.array(dtype=wp.vec4), vel: wp.array(dtype=wp.vec4),
              phase: wp.array(dtype=wp.int32), rows: wp.array(dtype=PhaseRow), acc: wp.array(dtype=wp.vec3),
              drho: wp.array(dtype=float), yielded: wp.array(dtype=float), uvisc: wp.array(dtype=wp.vec3),
              plug_on: int, dts: wp.array(dtype=float), origin: wp.vec3d,
              period_x: wp.float64, vel0: wp.array(dtype=wp.vec3), rhod: wp.array(dtype=wp.float64),
              rhod0: wp.array(dtype=wp.float64), rho0_on: int):
    """The half step into the working copies pos and vel (what the corrector's evaluation reads); posd and rhod
    keep the step start for the corrector, the velocity's step start goes to vel0 (and the density's to rhod0 where
    the walls overwrite rhod within the step, rho0_on = 1)."""
    i = wp.tid()
    dt = dts[0]
    row = rows[phase[i]]
    mob = mobility(row, flag(yielded, i))
    x0 = posd[i]
    v4 = vel[i]
    u0 = wp.vec3(v4[0], v4[1], v4[2])
    r0 = rhod[i]
    if rho0_on != 0:
        rhod0[i] = r0
    vel0[i] = u0
    half = 0.5 * dt
    up = plug(uvisc, i, plug_on, row, mob)
    u = velocity(u0, half * acc[i], row, mob, up)
    rho = dbc_density(r0 + wp.float64(half * drho[i]), row.rho_min)
    # walls (mobile = 0) move at their prescribed velocity: zero but for a moving box (a lifted gate)
    x = x0 + wp.vec3d(half * (mob * u0 + (row.mobile - mob) * up + (1.0 - row.mobile) * u0))
    working(i, relative(x, origin, period_x), u, rho, row, pos, vel)


@wp.kernel
def corrector(posd: wp.array(dtype=wp.vec3d), pos: wp.array(dtype=wp.vec4), vel: wp.array(dtype=wp.vec4),
              phase: wp.array(dtype=wp.int32), rows: wp.array(dtype=PhaseRow), acc: wp.array(dtype=wp.vec3),
              drho: wp.array(dtype=float), yielded: wp.array(dtype=float), uvisc: wp.array(dtype=wp.vec3),
              plug_on: int, dts: wp.array(dtype=float), origin: wp.vec3d,
              period_x: wp.float64, vel0: wp.array(dtype=wp.vec3), rhod: wp.array(dtype=wp.float64),
              rhod0: wp.array(dtype=wp.float64), rho0_on: int):
    i = wp.tid()
    dt = dts[0]
    row = rows[phase[i]]
    u0 = vel0[i]
    mob = mobility(row, flag(yielded, i))
    a = acc[i]
    u_half = u0 + (0.5 * dt) * a
    up = plug(uvisc, i, plug_on, row, mob)
    u = velocity(u0, dt * a, row, mob, up)
    r0 = rhod[i]
    if rho0_on != 0:
        r0 = rhod0[i]
    rho = dbc_density(r0 + wp.float64(dt * drho[i]), row.rho_min)
    x = posd[i] + wp.vec3d(dt * (mob * u_half + (row.mobile - mob) * up + (1.0 - row.mobile) * u0))
    store(i, x, u, rho, row, origin, period_x, posd, rhod, pos, vel)

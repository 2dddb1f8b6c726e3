"""Leapfrog time integration (scene.integrator = "leapfrog", issue 25): one evaluation per step where the paper's
predictor-corrector (section 3.2.3, kernels/integrate.py) takes two. Kick-drift-kick (velocity Verlet) with the
half-step velocity and density carried between steps, and the forces of step n evaluated at the positions r^n with
the predicted u~^n, rho~^n (the velocity- and density-dependent terms: viscosity, delta-SPH, the EOS):

  u^{n+1/2} = u^{n-1/2} + dt F^n,   rho^{n+1/2} = rho^{n-1/2} + dt D^n,   r^{n+1} = r^n + dt u^{n+1/2},
  u~^{n+1} = u^{n+1/2} + dt/2 F^n,  rho~^{n+1} = rho^{n+1/2} + dt/2 D^n

(the first step starts from u^{-1/2} = u^0 - dt/2 F^0). The two half kicks of a step take the same dt (the
step's, eq. 3.9), which the time step's slow change makes a first-order departure in d(dt)/dt only. For a
conservative force this is the symplectic Stormer-Verlet scheme; a dissipative term (viscosity, delta-SPH's
diffusion) of rate a = lambda dt decays as 1 - a + O(a^2) per step: stable for a < 1 (the viscous limit of eq.
3.9 keeps a below that; the sound limit keeps delta-SPH's near 0.3). Not DualSPHysics's Verlet form u^{n+1} =
u^{n-1} + 2 dt F^n (an Euler step every 40): with delta-SPH its odd-even mode grew tenfold between Euler steps on
dambreak2d and the run stopped at step 160 (BENCHMARKS.md, issue 25).

The half-step values (vel_half, rhod_half) travel with the particles and snapshots record them, so a resumed run
continues bit for bit; snapshots' velocity and density are the predicted u~, rho~. Walls keep their prescribed
velocity and move with it; their density is floored at rho0 (DBC). Not for plans with the sediment's yield
criterion or rheology (the yield decision reads the predictor's accelerations).
"""

from __future__ import annotations

import numpy as np
import warp as wp

from scourhpc.effects.boundary import dbc_density
from scourhpc.effects.layer import Declaration, Field, Snapshot
from scourhpc.kernels import FORWARD_ONLY
from scourhpc.kernels.integrate import store
from scourhpc.kernels.rows import PhaseRow

wp.set_module_options(FORWARD_ONLY)


@wp.kernel
def leapfrog(posd: wp.array(dtype=wp.vec3d), pos: wp.array(dtype=wp.vec4), vel: wp.array(dtype=wp.vec4),
             phase: wp.array(dtype=wp.int32), rows: wp.array(dtype=PhaseRow), acc: wp.array(dtype=wp.vec3),
             drho: wp.array(dtype=float), dts: wp.array(dtype=float), origin: wp.vec3d, period_x: wp.float64,
             rhod: wp.array(dtype=wp.float64), vel_half: wp.array(dtype=wp.vec3),
             rhod_half: wp.array(dtype=wp.float64), start: int):
    i = wp.tid()
    dt = dts[0]
    row = rows[phase[i]]
    v4 = vel[i]
    u = wp.vec3(v4[0], v4[1], v4[2])
    a = acc[i] * row.mobile
    d = wp.float64(drho[i])
    hu = vel_half[i]
    hr = rhod_half[i]
    if start != 0:  # u^{-1/2} = u^0 - dt/2 F^0
        hu = u - (0.5 * dt) * a
        hr = rhod[i] - wp.float64(0.5 * dt) * d
    u_half = row.mobile * (hu + dt * a) + (1.0 - row.mobile) * u  # walls keep their prescribed velocity
    r_half = hr + wp.float64(dt) * d
    x = posd[i] + wp.vec3d(dt * u_half)
    vel_half[i] = u_half
    rhod_half[i] = r_half
    store(i, x, u_half + (0.5 * dt) * a, dbc_density(r_half + wp.float64(0.5 * dt) * d, row.rho_min), row, origin,
          period_x, posd, rhod, pos, vel)


def leapfrog_np(x, u, u_half, rho, rho_half, a, d, dt, start, mobile, rho_min):
    """Float64 reference of one leapfrog step (x, u, u_half: (n, 3); rho, rho_half, d: (n,); mobile, rho_min per
    particle): (x, u~, rho~, u_half, rho_half) after it."""
    m = np.asarray(mobile, np.float64)[:, None]
    a = np.asarray(a, np.float64) * m
    if start:
        u_half, rho_half = u - 0.5 * dt * a, rho - 0.5 * dt * d
    uh = m * (u_half + dt * a) + (1 - m) * u
    rh = rho_half + dt * d
    return x + dt * uh, uh + 0.5 * dt * a, np.maximum(rh + 0.5 * dt * d, rho_min), uh, rh


def _f64(a: np.ndarray, dim: int) -> np.ndarray:
    return a[:, :dim].astype(np.float64)


DECLARATION = Declaration(
    name="leapfrog",
    active=lambda plan: plan.leapfrog,
    fields=(Field("vel_half", wp.vec3, travels=True), Field("rhod_half", wp.float64, travels=True)),
    snapshots=(Snapshot("velocity_half", "vel_half", _f64), Snapshot("density_half", "rhod_half",
                                                                       lambda a, dim: a)),
)

"""Device reductions for the time step (eq. 3.9) and the diagnostics (mass, kinetic energy, extrema).

Strided loops: each of at most `REDUCE_THREADS` threads folds its share, then one atomic per thread, so a
5 M-particle reduction issues 64 k atomics rather than 5 M."""

from __future__ import annotations

import warp as wp

from scourhpc.kernels import FORWARD_ONLY
from scourhpc.kernels.rows import PhaseRow

wp.set_module_options(FORWARD_ONLY)

REDUCE_THREADS = 65536


@wp.kernel
def max_force(acc: wp.array(dtype=wp.vec3), phase: wp.array(dtype=wp.int32), rows: wp.array(dtype=PhaseRow),
              nu_dt: wp.array(dtype=float), pos: wp.array(dtype=wp.vec4), vel: wp.array(dtype=wp.vec4), n: int,
              n_nu: int, nthreads: int, out: wp.array(dtype=float)):
    """out[0] = max |du/dt|^2 over mobile particles, out[1] = max kinematic viscosity of moving particles,
    out[2] = number of particles whose state (position, density, velocity, pressure) is not finite: checked with
    the time step, every step, so a NaN is caught in the particle where it appeared, before it spreads."""
    t = wp.tid()
    m = float(0.0)
    nu = float(0.0)
    bad = float(0.0)
    i = t
    while i < n:
        a = acc[i] * rows[phase[i]].mobile
        m = wp.max(m, wp.dot(a, a))
        if i < n_nu:
            nu = wp.max(nu, nu_dt[i])
        p = pos[i]
        v = vel[i]
        if not wp.isfinite(p[0] + p[1] + p[2] + p[3] + v[0] + v[1] + v[2] + v[3]):
            bad += 1.0
        i += nthreads
    wp.atomic_max(out, 0, m)
    wp.atomic_max(out, 1, nu)
    wp.atomic_add(out, 2, bad)


@wp.kernel
def diagnostics(vel: wp.array(dtype=wp.vec4), pos: wp.array(dtype=wp.vec4), posd: wp.array(dtype=wp.vec3d),
                phase: wp.array(dtype=wp.int32), rows: wp.array(dtype=PhaseRow), gravity: wp.vec3,
                lo: wp.vec3d, hi: wp.vec3d, n: int, nthreads: int, out: wp.array(dtype=wp.float64)):
    """out = [kinetic energy, max |u|^2, non-finite count, max |rho/rho0 - 1| (mobile), potential energy -m g.x,
    count outside the domain box, internal (compression) energy of the Tait EOS] over the rank's particles.

    The internal energy per unit mass e(rho) = int_rho0^rho p / rho'^2 drho' (eq. 3.6) =
    B / rho0 [((rho / rho0)^(gamma - 1) - 1) / (gamma - 1) + rho0 / rho - 1], in float64: a released column turns
    it into kinetic energy, which is not growth without a source."""
    t = wp.tid()
    ke = wp.float64(0.0)
    pe = wp.float64(0.0)
    ei = wp.float64(0.0)
    umax = float(0.0)
    bad = float(0.0)
    dev = float(0.0)
    outside = float(0.0)
    i = t
    while i < n:
        row = rows[phase[i]]
        v = vel[i]
        u2 = v[0] * v[0] + v[1] * v[1] + v[2] * v[2]
        p = pos[i]
        s = u2 + v[3] + p[0] + p[1] + p[2] + p[3]
        if not wp.isfinite(s):
            bad += 1.0
        else:
            ke += wp.float64(0.5 * row.mass * u2 * row.mobile)
            x = posd[i]
            pe -= wp.float64(row.mass * row.mobile) * (wp.float64(gravity[0]) * x[0] + wp.float64(gravity[1]) * x[1]
                                                       + wp.float64(gravity[2]) * x[2])
            r = wp.float64(p[3]) / wp.float64(row.rho0)
            g1 = wp.float64(row.gamma) - wp.float64(1.0)
            e = (wp.pow(r, g1) - wp.float64(1.0)) / g1 + wp.float64(1.0) / r - wp.float64(1.0)
            ei += wp.float64(row.mass * row.mobile) * wp.float64(row.b) / wp.float64(row.rho0) * e
            umax = wp.max(umax, u2 * row.mobile)
            dev = wp.max(dev, wp.abs(p[3] / row.rho0 - 1.0) * row.mobile)
            out_box = x[0] < lo[0] or x[0] > hi[0] or x[1] < lo[1] or x[1] > hi[1] or x[2] < lo[2] or x[2] > hi[2]
            # walls at rest: a lattice node just past the box is not an exit; a moving wall (a gate) leaves
            if out_box and (row.mobile > 0.5 or u2 > 0.0):
                outside += 1.0
        i += nthreads
    wp.atomic_add(out, 0, ke)
    wp.atomic_max(out, 1, wp.float64(umax))
    wp.atomic_add(out, 2, wp.float64(bad))
    wp.atomic_max(out, 3, wp.float64(dev))
    wp.atomic_add(out, 4, pe)
    wp.atomic_add(out, 5, wp.float64(outside))
    wp.atomic_add(out, 6, ei)


# limit codes of `select_dt` (the keys of Model.dt_limits, eq. 3.9), and the output-time cap
DT_CODES = ("force", "sound", "viscous", "output time")


@wp.kernel
def select_dt(fmax: wp.array(dtype=float), h: wp.float64, courant: wp.float64, viscous_number: wp.float64,
              c_max: wp.float64, nu_static: wp.float64, measured_nu: int, dts: wp.array(dtype=float),
              clock: wp.array(dtype=wp.float64)):
    """The time step of eq. 3.9 on the device (Model.dt_limits, in the same float64 arithmetic), for steps that
    run without a host read: dts[0] = dt; clock = [time, next output time, smallest dt, non-finite count,
    dt, limit code (DT_CODES), limit code of the smallest dt]. The step is capped to land on the next output
    time (a safety net: the solver's chunks end before it), and the time advances."""
    f = wp.sqrt(wp.float64(fmax[0]))
    dt = courant * h / c_max
    code = 1.0
    if f > wp.float64(0.0):
        d = courant * wp.sqrt(h / f)
        if d < dt:
            dt = d
            code = 0.0
    nu = nu_static
    if measured_nu != 0:
        nu = wp.float64(fmax[1])
    if nu > wp.float64(0.0):
        d = viscous_number * h * h / nu
        if d < dt:
            dt = d
            code = 2.0
    rest = clock[1] - clock[0]
    if rest < dt:
        dt = wp.max(rest, wp.float64(0.0))
        code = 3.0
    d32 = float(dt)
    dts[0] = d32
    clock[0] = clock[0] + wp.float64(d32)
    if code < 2.5 and wp.float64(d32) < clock[2]:
        clock[2] = wp.float64(d32)
        clock[6] = wp.float64(code)
    clock[3] = clock[3] + wp.float64(fmax[2])
    clock[4] = wp.float64(d32)
    clock[5] = wp.float64(code)

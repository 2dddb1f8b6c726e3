"""Model: everything static about a run (scene, phase table, effect plan, compiled passes, constants) and
the per-rank device state (structure of arrays)."""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from scourhpc.build import Particles
from scourhpc.effects.kernel import alpha_d
from scourhpc.effects.plug_anchor import FLOATING
from scourhpc.kernels.interactions import fast_math_for, make_passes
from scourhpc.kernels.neighbours import Grid, gather
from scourhpc.kernels.rows import PhaseRow, Sim
from scourhpc.params import ROW_FIELDS
from scourhpc.phases import PhaseTable, build_table
from scourhpc.plan import resolve
from scourhpc.scene import Scene


class Model:
    def __init__(self, scene: Scene, device: str = "cpu"):
        self.scene = scene
        self.device = device
        self.table: PhaseTable = build_table(scene)
        self.plan, self.effects = resolve(scene)
        self.fast_math = fast_math_for(device, self.plan)
        self.passes = make_passes(self.plan, self.fast_math)
        h = scene.h
        ph = scene.physics
        sim = Sim()
        sim.h, sim.inv_h, sim.inv_h2 = h, 1.0 / h, 1.0 / (h * h)
        sim.ad = alpha_d(scene.dim, h)
        sim.support2 = 4.0 * h * h
        sim.eta2_delta = 0.1 * h * h
        sim.eta2_av = 0.01 * h * h
        sim.delta_h = ph.delta_sph * h
        sim.alpha = ph.artificial_alpha
        g = list(scene.gravity) + [0.0] * (3 - scene.dim)
        sim.gravity = wp.vec3(*g)
        sim.cs_delta2 = (ph.les_cs * scene.dx) ** 2
        sim.hold_len = 0.5 * h
        sim.face = scene.dx ** (scene.dim - 1)  # a particle's face to the flow (effects/interface_traction.py)
        sim.p_back = ph.background_pressure
        diag = math.dist(scene.domain_min, scene.domain_max)
        sim.anchor_reach = 2.0 * diag  # longer than any path through a connected bed (effects/plug_anchor.py)
        self.sim = sim
        self.grid, self.grid_shape, self.origin = make_grid(scene)
        # the exact float64 period the integrator wraps positions into (Grid.period_x is float32)
        self.period_x = scene.domain_max[0] - scene.domain_min[0] if "x" in scene.periodic else 0.0
        t = self.table
        rows = []
        for k in range(t.n):
            r = PhaseRow()
            for c in ROW_FIELDS:  # the table's columns, by the registry (params/columns.py)
                if c.table:
                    setattr(r, c.row, c.dtype(getattr(t, c.table)[k]))
            # the two row-only fields follow from the effect plan
            r.skel_floor = float(t.sed[k] > 0.5 and self.plan.yield_dp)
            r.b_floor = t.b_pore[k] if self.plan.pore_pressure else 0.0
            rows.append(r)
        self.rows = wp.array(rows, dtype=PhaseRow, device=device)
        jt = np.stack([t.mass, t.c0, t.sed, (t.kind == 2).astype(float)], axis=1).astype(np.float32)
        self.jtab = wp.array(jt, dtype=wp.vec4, device=device)
        # time-step limits of eq. 3.9 that do not depend on the flow
        self.c_max = float(np.max(t.c0))
        nu = t.viscous_bound() if self.plan.laminar else np.zeros(t.n)
        self.nu_max = float(np.max(nu[t.kind < 2])) if np.any(t.kind < 2) else 0.0

    def dt_limits(self, f_max: float, nu_max: float | None = None) -> dict[str, float]:
        """The three limits of eq. 3.9: force, sound speed (Co = scene.courant), viscous (scene.viscous_number).
        `nu_max` is the largest apparent kinematic viscosity the stress pass measures over the particles that move
        and the un-yielded sediment next to one that takes its stress (eq. 3.5); walls and plugs inside plugs
        have du/dt = 0 and act on nothing that moves, so they cannot go unstable by viscous diffusion."""
        s = self.scene
        h = s.h
        nu = self.nu_max if nu_max is None else nu_max
        lim = {"force": s.courant * math.sqrt(h / f_max) if f_max > 0 else math.inf,
               "sound": s.courant * h / self.c_max}
        if nu > 0:
            lim["viscous"] = s.viscous_number * h * h / nu
        return lim


def make_grid(scene: Scene) -> tuple[Grid, tuple[int, int, int], np.ndarray]:
    """Cells of at least h (half the support) over the domain; along a periodic x they tile the period exactly."""
    dim = scene.dim
    lo = np.array(list(scene.domain_min) + [0.0] * (3 - dim))
    hi = np.array(list(scene.domain_max) + [0.0] * (3 - dim))
    reach = 2.0 * scene.h
    cell = scene.h
    period = 0.0
    if "x" in scene.periodic:
        period = hi[0] - lo[0]
        nxp = int(math.floor(period / cell))
        if nxp < 5:  # the support box (4h + one cell) must not wrap onto itself
            from scourhpc.scene import SceneError

            raise SceneError(f"domain: a periodic x needs a length of at least 5h = {5 * cell:g} m; lengthen the "
                             "domain or reduce scene.dx")
        cell = period / nxp
    shape = [max(1, int(math.ceil((hi[a] - lo[a]) / cell))) for a in range(3)]
    if dim == 2:
        shape[2] = 1
    if period:
        shape[0] = int(round(period / cell))
    g = Grid()
    g.inv_cell = 1.0 / cell
    g.cell = cell
    g.reach = reach
    g.nx, g.ny, g.nz = shape
    g.period_x = period
    return g, tuple(shape), lo


class State:
    """Rank-local particle arrays on the device (SoA). Working arrays pack what the interaction loops read
    together: pos = (x, y, z relative to the grid origin, rho), vel = (u, v, w, p)."""

    FIELDS = ("posd", "rhod", "pos", "vel", "phase", "id", "yielded", "mirror")

    @property
    def fields(self) -> tuple[str, ...]:
        """Arrays that travel with the particles (sort, migration, halos). The suspension concentration is an
        output of the stress pass that snapshots record, so it travels too where the plan computes it."""
        return self.FIELDS + (("conc",) if self.model.plan.suspension else ()) + (("anchor",) if self.plugs else ())

    @property
    def plugs(self) -> bool:
        """Whether the plan moves un-yielded sediment as plugs (their path lengths to the walls then travel)."""
        return self.model.passes.plug_anchor is not None

    def __init__(self, model: Model, particles: Particles, capacity: int | None = None):
        self.model = model
        self.device = model.device
        n = particles.n
        self.n = n
        self.capacity = max(capacity or n, 1)
        self._alloc(self.capacity)
        self.load(particles)

    def _alloc(self, cap: int) -> None:
        d = self.device
        mk = lambda dt: wp.zeros(cap, dtype=dt, device=d)  # noqa: E731
        self.posd, self.pos, self.vel = mk(wp.vec3d), mk(wp.vec4), mk(wp.vec4)
        self.phase, self.id = mk(wp.int32), mk(wp.int32)
        self.mirror = mk(wp.vec3)
        self.posd0, self.vel0 = mk(wp.vec3d), mk(wp.vec3)  # the step-start copies the corrector reads
        # float64 master copy of the density (pos.w is its float32 working copy): with the small time steps of
        # viscous or sediment flows, dt * drho falls below half a float32 ulp of rho ~ 1000 (6e-5 kg/m^3) and a
        # float32 sum would drop it, switching the continuity equation off for slow compressions
        self.rhod, self.rhod0 = mk(wp.float64), mk(wp.float64)
        self.acc, self.drho = mk(wp.vec3), mk(float)
        lam = self.model.plan.laminar
        one = lambda dt: wp.zeros(1, dtype=dt, device=d)  # noqa: E731 - placeholder for an absent effect's field
        self.tau_a = mk(wp.vec3) if lam else one(wp.vec3)
        self.tau_b = mk(wp.vec3) if lam else one(wp.vec3)
        self.nu_dt = mk(float) if lam else one(float)
        self.uvisc = mk(wp.vec3) if lam else one(wp.vec3)
        self.mu_eff = mk(float) if lam else one(float)
        # the other phase's traction on each sediment particle, from the rates pass, read by the next yield
        # decision (effects/interface_traction.py); in the order of acc, so it does not travel with the particles
        self.tau_if = mk(float) if self.model.plan.interface_traction else one(float)
        # yielded flag (1 = moves); double-buffered: the stress pass reads neighbours' old flags (eq. 3.40)
        self.yielded = wp.full(cap, 1.0, dtype=float, device=d)
        self.yield_next = wp.full(cap, 1.0, dtype=float, device=d)
        self.conc = mk(float) if self.model.plan.suspension else one(float)
        # each plug's path length to the walls (effects/plug_anchor.py), relaxed once per evaluation
        self.anchor = wp.full(cap, FLOATING, dtype=float, device=d) if self.plugs else one(float)
        self.anchor_next = wp.full(cap, FLOATING, dtype=float, device=d) if self.plugs else one(float)

        self.spare = {f: mk(getattr(self, f).dtype) for f in self.fields}

    def load(self, p: Particles) -> None:
        m = self.model
        dim = m.scene.dim
        n = p.n
        x = np.zeros((n, 3))
        x[:, :dim] = p.position
        u = np.zeros((n, 3))
        u[:, :dim] = p.velocity
        rel = x - m.origin
        pres = m.table.pressure(p.density, p.phase) if p.pressure is None else np.asarray(p.pressure)
        self.posd.assign(np.pad(x, ((0, self.capacity - n), (0, 0))))
        self.rhod.assign(np.pad(np.asarray(p.density, np.float64), (0, self.capacity - n)))
        self.pos.assign(np.pad(np.c_[rel, p.density].astype(np.float32), ((0, self.capacity - n), (0, 0))))
        self.vel.assign(np.pad(np.c_[u, pres].astype(np.float32), ((0, self.capacity - n), (0, 0))))
        self.phase.assign(np.pad(p.phase.astype(np.int32), (0, self.capacity - n)))
        self.id.assign(np.pad(p.id.astype(np.int32), (0, self.capacity - n)))
        mir = np.zeros((self.capacity, 3), np.float32)
        if p.mirror is not None:
            mir[:n, :dim] = p.mirror
        self.mirror.assign(mir)
        if p.yielded is not None:  # a resumed run continues with its flags (otherwise all start yielded)
            flags = np.pad(np.asarray(p.yielded, np.float32), (0, self.capacity - n), constant_values=1.0)
            self.yielded.assign(flags)
            self.yield_next.assign(flags)
        if self.plugs:
            d = np.full(self.capacity, FLOATING, np.float32)
            if p.anchor is not None:
                d[:n] = np.minimum(np.asarray(p.anchor, np.float64), FLOATING)
            self.anchor.assign(d)
            self.anchor_next.assign(d)
        self.n = n

    def permute(self, order: wp.array) -> None:
        """Reorder the particle arrays by `order` (new slot -> old slot), double-buffered."""
        for f in self.fields:
            src, dst = getattr(self, f), self.spare[f]
            wp.launch(gather, self.n, inputs=[src, order], outputs=[dst], device=self.device)
            setattr(self, f, dst)
            self.spare[f] = src

    def host(self) -> dict[str, np.ndarray]:
        """Particle fields on the host (float64 positions, absolute coordinates)."""
        n, dim = self.n, self.model.scene.dim
        vel = self.vel.numpy()[:n]
        out = {
            "position": self.posd.numpy()[:n, :dim],
            "velocity": vel[:, :dim].astype(np.float64),
            "density": self.rhod.numpy()[:n],
            "pressure": vel[:, 3].astype(np.float64),
            "phase": self.phase.numpy()[:n],
            "id": self.id.numpy()[:n],
            "wall_mirror": self.mirror.numpy()[:n, :dim].astype(np.float64),
        }
        if self.model.plan.yield_dp:
            out["yielded"] = self.yielded.numpy()[:n] > 0.5
        if self.model.plan.suspension:
            out["concentration"] = self.conc.numpy()[:n].astype(np.float64)
        if self.plugs:  # path length of each plug to the walls; FLOATING for the rest (effects/plug_anchor.py)
            out["plug_anchor"] = self.anchor.numpy()[:n].astype(np.float64)
        return out

"""Model: everything static about a run (scene, phase table, effect plan, compiled passes, constants) and
the per-rank device state (structure of arrays)."""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from scourhpc.build import Particles
from scourhpc.effects.kernel import alpha_d
from scourhpc.effects.particles import DECLARATION as PARTICLE
from scourhpc.effects.plug_anchor import FLOATING
from scourhpc.effects.registry import field_set
from scourhpc.kernels.neighbours import Grid, gather
from scourhpc.kernels.passes import fast_math_for, make_passes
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
        self.fields = field_set(self.plan)  # the State's arrays, travelling, halo and snapshot fields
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


ALIGN = 256  # bytes: each region of the step arena starts on this boundary


def _aligned(nbytes: int) -> int:
    return -(-nbytes // ALIGN) * ALIGN


class State:
    """Rank-local particle arrays on the device (SoA), as the plan's effects declare them (effects/layer.py):
    full size where the effect is on, 1-element placeholders for an absent effect's fields (kernels still take
    them as arguments). Working arrays pack what the interaction loops read together: pos = (x, y, z relative to
    the grid origin, rho), vel = (u, v, w, p).

    The step arena: one allocation holding the fields of step lifetime (written within a step before they are read,
    dead from the end of the step to the next cell sort: the rates, the stress outputs, the step-start velocity)
    and, at the sort, the cell list's keys and permutation and the one scratch buffer every travelling field is
    permuted through in turn (gather into it, copy back). Its size is the larger of the two uses."""

    # the particle's own fields that travel in every plan (sort, migration, halos)
    FIELDS = tuple(f.name for f in PARTICLE.fields if f.travels)
    SORT_KEY = wp.int32  # the dtype of the cell sort's keys (CellList; 64-bit in a slab decomposition)

    @property
    def fields(self) -> tuple[str, ...]:
        """Arrays that travel with the particles: FIELDS (those the plan holds full size), then those the plan's
        effects declare travelling."""
        fs = self.model.fields
        declared = {f.name for f in fs.all}
        own = tuple(f for f in self.FIELDS if f in fs.full or f not in declared)
        return own + tuple(f for f in fs.travel if f not in self.FIELDS)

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
        fs = self.model.fields
        step = {f.name for f in fs.step}
        for f in fs.all:
            if f.name in step:
                continue
            size = cap if f.name in fs.full else 1
            setattr(self, f.name, wp.full(size, f.fill, dtype=f.dtype, device=d) if f.fill else
                    wp.zeros(size, dtype=f.dtype, device=d))
        # the step arena: the step fields one after the other; at the sort, the permutation scratch (the largest
        # travelling field), then the keys and the permutation (2 cap each: the radix sort's double buffers)
        offsets, at = {}, 0
        for f in fs.step:
            offsets[f.name] = at
            at = _aligned(at + cap * wp.types.type_size_in_bytes(f.dtype))
        width = max(wp.types.type_size_in_bytes(getattr(self, f).dtype) for f in self.fields)
        sort = {"scratch": 0, "keys": _aligned(cap * width)}
        sort["order"] = _aligned(sort["keys"] + 2 * cap * wp.types.type_size_in_bytes(self.SORT_KEY))
        need = max(at, _aligned(sort["order"] + 2 * cap * 4))
        self.arena = wp.zeros(need, dtype=wp.uint8, device=d)
        self._sort_at = sort
        self._views: dict = {}
        for f in fs.step:
            setattr(self, f.name, self._view(offsets[f.name], f.dtype, cap))
            if f.fill:
                getattr(self, f.name).fill_(f.fill)

    def _view(self, offset: int, dtype, n: int) -> wp.array:
        """A typed array over the step arena's bytes [offset, offset + n * size) (no memory of its own)."""
        a = wp.array(ptr=self.arena.ptr + offset, dtype=dtype, shape=(n,), device=self.device)
        a._arena = self.arena  # the view keeps the arena alive
        return a

    def sort_buffers(self, key_dtype) -> tuple[wp.array, wp.array]:
        """The cell sort's keys and permutation (2 capacity each) in the step arena (kernels/neighbours.py)."""
        k = (self.arena.ptr, "sort", key_dtype)
        if k not in self._views:
            cap = self.capacity
            if wp.types.type_size_in_bytes(key_dtype) > wp.types.type_size_in_bytes(self.SORT_KEY):
                raise ValueError(f"the step arena holds {self.SORT_KEY.__name__} sort keys")
            self._views[k] = (self._view(self._sort_at["keys"], key_dtype, 2 * cap),
                              self._view(self._sort_at["order"], wp.int32, 2 * cap))
        return self._views[k]

    def scratch(self, dtype) -> wp.array:
        """The permutation scratch of the step arena as a `dtype` array of capacity elements."""
        k = (self.arena.ptr, "scratch", dtype)
        if k not in self._views:
            self._views[k] = self._view(self._sort_at["scratch"], dtype, self.capacity)
        return self._views[k]

    def reorder(self, index: wp.array, n: int) -> None:
        """Every travelling field f becomes f[index[:n]] (n slots, in place): gathered into the one scratch, then
        copied back. The step fields are dead here (the sort's keys and permutation are not in the scratch)."""
        for f in self.fields:
            a = getattr(self, f)
            tmp = self.scratch(a.dtype)
            if n:
                wp.launch(gather, n, inputs=[a, index], outputs=[tmp], device=self.device)
                wp.copy(a, tmp, count=n)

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
        if p.yielded is not None and "yielded" in m.fields.full:  # a resumed run continues with its flags
            flags = np.pad(np.asarray(p.yielded, np.float32), (0, self.capacity - n), constant_values=1.0)
            self.yielded.assign(flags)
            self.yield_next.assign(flags)
        if self.plugs:
            d = np.full(self.capacity, FLOATING, np.float32)
            if p.anchor is not None:
                d[:n] = np.minimum(np.asarray(p.anchor, np.float64), FLOATING)
            self.anchor.assign(d)
            self.anchor_next.assign(d)
        # kernels/leapfrog.py: the half-step velocity and density of a resumed run; without them the next step
        # starts the scheme (u^{-1/2} from u^0)
        self.leapfrog_start = p.velocity_half is None
        if "vel_half" in self.model.fields.full and p.velocity_half is not None:
            uh = np.zeros((self.capacity, 3), np.float32)
            uh[:n, :dim] = p.velocity_half
            self.vel_half.assign(uh)
            self.rhod_half.assign(np.pad(np.asarray(p.density_half, np.float64), (0, self.capacity - n)))
        self.n = n

    def permute(self, order: wp.array) -> None:
        """Reorder the particle arrays by `order` (new slot -> old slot), through the step arena's scratch."""
        self.reorder(order, self.n)

    def host(self) -> dict[str, np.ndarray]:
        """Particle fields on the host (float64 positions, absolute coordinates): the declared snapshot fields."""
        n, dim = self.n, self.model.scene.dim
        read: dict[str, np.ndarray] = {}
        out = {}
        cpu = not str(self.model.device).startswith("cuda")
        for s in self.model.fields.snapshots:
            if s.field not in read:
                a = getattr(self, s.field).numpy()[:n]
                # a CPU array's numpy() is a view of the live buffer, which the next sort overwrites in place (one
                # scratch for the permutation): the host copy must not change under its reader
                read[s.field] = a.copy() if cpu else a
            out[s.key] = s.convert(read[s.field], dim)
        return out


def device_memory(state: State, cells) -> dict:
    """The device memory of a rank's State and cell list, from the arrays actually allocated: `rows` (name, dtype,
    bytes per particle, where: "own" an allocation of its own, "arena" a view into the step arena (not counted
    again), "placeholder" or "cell table" (then the row holds bytes, not bytes per particle)),
    `per_particle` (the bytes per particle of capacity that are allocated: own arrays, the arena, the cell sort's
    keys and permutation where they have their own buffers), `fixed` (placeholders and the cell table) and
    `total`."""
    cap = max(state.capacity, 1)
    rows, per, fixed = [], 0, 0
    arrays = [(k, v) for k, v in vars(state).items() if isinstance(v, wp.array)]
    arrays += [("cells." + k, v) for k, v in vars(cells).items() if isinstance(v, wp.array)]
    arena = state.arena
    lo, hi = arena.ptr, arena.ptr + arena.capacity
    for name, a in arrays:
        size = wp.types.type_size_in_bytes(a.dtype)
        dtype = getattr(a.dtype, "__name__", str(a.dtype))
        if lo <= a.ptr < hi and a is not arena:  # a view: its bytes are the arena's
            rows.append((name, dtype, a.shape[0] * size / cap, "arena"))
        elif name == "cells.starts" or a.shape[0] < cap:
            rows.append((name, dtype, a.capacity, "cell table" if name == "cells.starts" else "placeholder"))
            fixed += a.capacity
        else:
            rows.append((name, dtype, a.capacity / cap, "own"))
            per += a.capacity
    return {"rows": rows, "per_particle": per / cap, "fixed": fixed, "total": per + fixed}

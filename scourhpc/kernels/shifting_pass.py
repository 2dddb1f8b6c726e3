"""Particle shifting in the running solver, eqs. 3.18-3.19 (Lind et al. 2012; Skillen et al. 2013; Mokos 2014).

Applied once per step after the corrector, on the cell-sorted arrays of the step (particles have moved a few
hundredths of h since the sort; a pair that crossed a cell edge near the 2h edge may be missed, W ~ 0 there).

  pass 1 (concentration): grad C_i = sum_j V_j grad_i W_ij (eq. 3.18) and div r_i over every neighbour, walls
         included (DBC walls complete the support, so fluid is not shifted into them) -> free-surface flag
         (free_surface.py: div r < 1.5 in 2-D, 2.4 in 3-D) for non-wall particles.
  pass 2 (shift): band flag (a free-surface particle within 2h) and the kernel-averaged normal over non-wall
         neighbours (pass 1 gives walls no grad C: theirs is cut at the wall's back face and means nothing), then
         delta r = cap(-D' grad C, projected on the surface plane in the band), D' = A h |u| dt (eq. 3.19), and
         delta r = 0 for the free-surface particles themselves (effects/shifting.py says why).
         Only liquid and yielded sediment move; the free-surface treatment (band and surface row) is for the liquid
         only (section 3.3.3: "only applied to the liquid phase"); walls and unyielded sediment get delta r = 0.
  pass 3 (apply): posd += delta r (float64 master copy), pos.xyz = posd - origin (float32), x wrapped into the
         period as integrate.store does; rho (pos.w) and vel are left as they are, and particles with
         delta r = 0 (walls, unyielded sediment, the liquid's free-surface row) are not written at all.

Statistics (free-surface fraction of the liquid, largest shift) are device reductions; the host reads them only
in `stats()` / `pop_stats()`, so a step costs no extra host sync.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import warp as wp

from scourhpc.effects import free_surface as fsurf
from scourhpc.effects.kernel import wendland_f, wendland_w
from scourhpc.effects.particles import flag
from scourhpc.effects.shifting import MAX_SHIFT_FRAC, cap_shift, grad_c_pair, shift_coef, shift_vector
from scourhpc.kernels import FORWARD_ONLY
from scourhpc.kernels.loop import cells_for, context_struct, make_image, neighbour_loop
from scourhpc.kernels.neighbours import CellList, Grid, wrap_x
from scourhpc.kernels.reduce import REDUCE_THREADS
from scourhpc.kernels.rows import PhaseRow, Sim

# the pass takes a Model and a State (model.py) by duck typing: kernels sit below the model they are compiled for
Model = State = Any


# pass 2 reads pass 1's grad C and free-surface flags of the neighbours
ShiftCtx = context_struct("ShiftCtx", jtab=wp.array(dtype=wp.vec4), grad_c=wp.array(dtype=wp.vec3),
                          fs=wp.array(dtype=float))
cells = cells_for(ShiftCtx)


@wp.struct
class ShiftAcc:
    gc: wp.vec3  # pass 1: grad C (eq. 3.18); pass 2: the kernel-averaged normal
    dv: float  # pass 1: div r; pass 2: the band flag (a free-surface neighbour)


@dataclass(frozen=True)
class ShiftKernels:
    concentration: Any
    shift: Any
    apply: Any
    stats: Any


@functools.cache
def make_shift_kernels(dim3: bool, periodic: bool, fast_math: bool = False) -> ShiftKernels:
    """Kernels specialised (wp.static) by dimension and periodic x; one compiled variant per combination."""
    _OPTS = {"fast_math": fast_math, **FORWARD_ONLY}
    DIM3 = dim3
    PER = periodic
    FS_THR = fsurf.free_surface_threshold(3 if dim3 else 2)

    image = make_image(PER)

    @wp.func
    def conc_pair(j: int, c: ShiftCtx, a: ShiftAcc) -> ShiftAcc:
        pj = c.pos[j]
        xij = image(c.xi - wp.vec3(pj[0], pj[1], pj[2]), c.grid)
        r2 = wp.dot(xij, xij)
        if r2 < c.sim.support2:
            vol_j = c.jtab[c.phase[j]][0] / pj[3]  # V_j = m_j / rho_j
            f = wendland_f(wp.sqrt(r2) * c.sim.inv_h, c.sim.ad, c.sim.inv_h2)
            a.gc += grad_c_pair(vol_j, f, xij)  # eq. 3.18 (x_ii = 0: no self term)
            a.dv += fsurf.div_r_pair(vol_j, f, r2)
        return a

    @wp.func
    def band_pair(j: int, c: ShiftCtx, a: ShiftAcc) -> ShiftAcc:
        pj = c.pos[j]
        xij = image(c.xi - wp.vec3(pj[0], pj[1], pj[2]), c.grid)
        r2 = wp.dot(xij, xij)
        jt = c.jtab[c.phase[j]]
        if r2 < c.sim.support2 and jt[3] < 0.5:  # non-wall neighbours, i itself included
            a.dv = wp.max(a.dv, c.fs[j])  # the band flag
            w = wendland_w(wp.sqrt(r2) * c.sim.inv_h, c.sim.ad)
            a.gc += fsurf.normal_pair(jt[0] / pj[3], w, c.grad_c[j])  # n of eq. 3.18
        return a

    conc_loop = neighbour_loop(conc_pair, ShiftCtx, ShiftAcc, PER)
    band_loop = neighbour_loop(band_pair, ShiftCtx, ShiftAcc, PER)

    @wp.func
    def context(xi: wp.vec3, starts: wp.array(dtype=wp.int32), grid: Grid, sim: Sim, pos: wp.array(dtype=wp.vec4),
                phase: wp.array(dtype=wp.int32), jtab: wp.array(dtype=wp.vec4)) -> ShiftCtx:
        c = cells(ShiftCtx(), xi, starts, grid, sim, pos, phase)
        c.jtab = jtab
        return c

    @wp.kernel(module="unique", module_options=_OPTS)
    def concentration(pos: wp.array(dtype=wp.vec4), phase: wp.array(dtype=wp.int32),
                      starts: wp.array(dtype=wp.int32), grid: Grid, sim: Sim, rows: wp.array(dtype=PhaseRow),
                      jtab: wp.array(dtype=wp.vec4), grad_c: wp.array(dtype=wp.vec3), fs: wp.array(dtype=float)):
        """Pass 1: grad C_i (eq. 3.18) and the free-surface flag from div r_i; walls get zeros."""
        i = wp.tid()
        if rows[phase[i]].kind == 2:
            grad_c[i] = wp.vec3()
            fs[i] = 0.0
            return
        p4 = pos[i]
        a = conc_loop(context(wp.vec3(p4[0], p4[1], p4[2]), starts, grid, sim, pos, phase, jtab), ShiftAcc())
        grad_c[i] = a.gc
        fs[i] = fsurf.is_free_surface(a.dv, wp.static(FS_THR))

    @wp.kernel(module="unique", module_options=_OPTS)
    def shift(pos: wp.array(dtype=wp.vec4), vel: wp.array(dtype=wp.vec4), phase: wp.array(dtype=wp.int32),
              yielded: wp.array(dtype=float), starts: wp.array(dtype=wp.int32), grid: Grid, sim: Sim,
              rows: wp.array(dtype=PhaseRow), jtab: wp.array(dtype=wp.vec4), grad_c: wp.array(dtype=wp.vec3),
              fs: wp.array(dtype=float), a: float, dt: float, max_len: float, dr_out: wp.array(dtype=wp.vec3)):
        """Pass 2: delta r_i of eq. 3.18 with D' of eq. 3.19, for liquid and yielded sediment only."""
        i = wp.tid()
        kind = rows[phase[i]].kind
        moves = kind == 0 or (kind == 1 and flag(yielded, i) > 0.5)
        if not moves:
            dr_out[i] = wp.vec3()
            return
        p4 = pos[i]
        c = context(wp.vec3(p4[0], p4[1], p4[2]), starts, grid, sim, pos, phase, jtab)
        c.grad_c = grad_c
        c.fs = fs
        s = band_loop(c, ShiftAcc())  # (band flag, kernel-averaged normal)
        band = s.dv
        g_avg = s.gc
        surf = fs[i]
        if kind != 0:  # section 3.3.3: the free-surface treatment is for the liquid phase only
            band = 0.0
            surf = 0.0
        v4 = vel[i]
        d = shift_coef(a, sim.h, wp.vec3(v4[0], v4[1], v4[2]), dt)  # eq. 3.19
        dr = cap_shift(shift_vector(grad_c[i], fsurf.surface_normal(g_avg), band, surf, d), max_len)
        if wp.static(not DIM3):
            dr = wp.vec3(dr[0], dr[1], 0.0)
        dr_out[i] = dr

    @wp.kernel(module="unique", module_options=_OPTS)
    def apply(dr: wp.array(dtype=wp.vec3), origin: wp.vec3d, period_x: wp.float64, posd: wp.array(dtype=wp.vec3d),
              pos: wp.array(dtype=wp.vec4)):
        """Pass 3: move the float64 master position and refresh the float32 working copy (rho kept)."""
        i = wp.tid()
        d = dr[i]
        if d[0] == 0.0 and d[1] == 0.0 and d[2] == 0.0:
            return  # walls, unyielded sediment, free-surface liquid: not even re-rounded through origin
        x = posd[i] + wp.vec3d(d)
        rel = x - origin
        if wp.static(PER):
            rel = wrap_x(rel, period_x)
            x = rel + origin
        posd[i] = x
        pos[i] = wp.vec4(float(rel[0]), float(rel[1]), float(rel[2]), pos[i][3])

    @wp.kernel(module="unique", module_options=_OPTS)
    def stats(dr: wp.array(dtype=wp.vec3), fs: wp.array(dtype=float), phase: wp.array(dtype=wp.int32),
              rows: wp.array(dtype=PhaseRow), ghost: wp.array(dtype=wp.int32), has_ghost: int, n: int, nthreads: int,
              max_dr2: wp.array(dtype=wp.float64), counts: wp.array(dtype=wp.float64)):
        """max_dr2[0] = max |delta r|^2 (atomic max: kept across applies); counts += (free-surface liquid, liquid).
        Halo copies (ghost != 0, MPI runs) are another rank's particles: not counted."""
        t = wp.tid()
        m = float(0.0)
        nfs = float(0.0)
        nliq = float(0.0)
        i = t
        while i < n:
            if has_ghost != 0:
                if ghost[i] != 0:
                    i += nthreads
                    continue
            d = dr[i]
            m = wp.max(m, wp.dot(d, d))
            if rows[phase[i]].kind == 0:
                nliq += 1.0
                nfs += fs[i]
            i += nthreads
        wp.atomic_max(max_dr2, 0, wp.float64(m))
        wp.atomic_add(counts, 0, wp.float64(nfs))
        wp.atomic_add(counts, 1, wp.float64(nliq))

    return ShiftKernels(concentration=concentration, shift=shift, apply=apply, stats=stats)


class ShiftPass:
    """Shifting of eqs. 3.18-3.19 on a solver's state; `apply` after the corrector, once per step."""

    def __init__(self, model: Model):
        self.model = model
        self.device = model.device
        scene = model.scene
        self.kernels = make_shift_kernels(scene.dim == 3, model.plan.periodic_x, model.fast_math)
        self.a = float(scene.physics.shifting_a)  # A of eq. 3.19
        self.max_len = MAX_SHIFT_FRAC * scene.dx
        self.origin = wp.vec3d(*np.asarray(model.origin, np.float64))
        self.capacity = 0
        self._max_dr2 = wp.zeros(1, dtype=wp.float64, device=self.device)  # since the last pop_stats()
        self._counts = wp.zeros(2, dtype=wp.float64, device=self.device)  # (free-surface liquid, liquid), last apply
        self._no_ghost = wp.zeros(1, dtype=wp.int32, device=self.device)
        self.applies = 0

    def _reserve(self, n: int) -> None:
        if n <= self.capacity:
            return
        self.capacity = max(n, int(self.capacity * 1.25))
        d = self.device
        self.grad_c = wp.zeros(self.capacity, dtype=wp.vec3, device=d)
        self.fs = wp.zeros(self.capacity, dtype=float, device=d)
        self.dr = wp.zeros(self.capacity, dtype=wp.vec3, device=d)

    def compute(self, state: State, cells: CellList, dt: float) -> None:
        """Passes 1-2: fill grad_c, fs (free-surface flags) and dr (the shift) for the first state.n slots."""
        m, k, n = self.model, self.kernels, state.n
        self._reserve(n)
        wp.launch(k.concentration, n, inputs=[state.pos, state.phase, cells.starts, m.grid, m.sim, m.rows, m.jtab],
                  outputs=[self.grad_c, self.fs], device=self.device)
        wp.launch(k.shift, n, inputs=[state.pos, state.vel, state.phase, state.yielded, cells.starts, m.grid, m.sim,
                                      m.rows, m.jtab, self.grad_c, self.fs, self.a, float(dt), self.max_len],
                  outputs=[self.dr], device=self.device)

    def apply(self, state: State, cells: CellList, dt: float) -> None:
        """Shift the moving particles of `state` by eq. 3.18 (cells: the step's cell list, sorted arrays)."""
        n = state.n
        if n == 0:
            return
        self.compute(state, cells, dt)
        k = self.kernels
        wp.launch(k.apply, n, inputs=[self.dr, self.origin, self.model.period_x], outputs=[state.posd, state.pos],
                  device=self.device)
        self._counts.zero_()  # device memset, no host sync
        nt = min(n, REDUCE_THREADS)
        ghost = getattr(state, "ghost", None)  # MPI state: halo copies are flagged
        wp.launch(k.stats, nt, inputs=[self.dr, self.fs, state.phase, self.model.rows,
                                       ghost if ghost is not None else self._no_ghost, int(ghost is not None), n, nt],
                  outputs=[self._max_dr2, self._counts], device=self.device)
        self.applies += 1

    def stats(self, allreduce: Callable | None = None) -> dict[str, float]:
        """free_surface_fraction (free-surface liquid / liquid, last apply), max_shift (m) and max_shift_dx
        since the last pop_stats(), applies (count since construction). Reads the device (one sync).
        `allreduce(values, op)` (MPI runs) makes them global: counts summed, the shift the largest of any rank."""
        nfs, nliq = self._counts.numpy()
        m2 = float(self._max_dr2.numpy()[0])
        if allreduce is not None:
            nfs, nliq = allreduce(np.array([nfs, nliq]), "sum")
            m2 = float(allreduce(m2, "max")[0])
        ms = float(np.sqrt(max(m2, 0.0)))
        return {"free_surface_fraction": float(nfs / nliq) if nliq > 0 else 0.0, "max_shift": ms,
                "max_shift_dx": ms / self.model.scene.dx, "applies": self.applies}

    def pop_stats(self, allreduce: Callable | None = None) -> dict[str, float]:
        """stats(), then reset the running max shift."""
        s = self.stats(allreduce)
        self._max_dr2.zero_()
        return s

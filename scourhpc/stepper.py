"""One time step on explicit state: neighbours -> evaluation -> dt (eq. 3.9) -> predictor -> evaluation ->
corrector (-> shifting). The Stepper holds only what a step needs beyond the State and the cells it is given: the
model, the pass timer, the dt buffers and captured graphs, and the communication strategy (strategy.py: serial
no-op; parallel/slab.py: halos and collective reductions), which runs the neighbour search and the evaluations.

Device steps take dt on the device (kernels/reduce.py select_dt) and run in chunks with one host read per chunk,
optionally as a captured graph of two steps replayed per chunk. Small scenes (sediment, 1e4-1e5 particles,
1e5-1e6 steps) are launch-bound on a GPU: the graph removes the per-launch host cost and the per-step sync.

  SCOURHPC_DEVICE_STEPS   auto (default: graph for sediment plans on CUDA, measured; off otherwise) |
                          graph (CUDA; plain on a CPU) |
                          plain (device dt, no capture) | off
"""

from __future__ import annotations

import math
import os
import time
from collections import defaultdict
from dataclasses import dataclass

import numpy as np
import warp as wp

from scourhpc.effects.wetting import wet_phases
from scourhpc.kernels.integrate import corrector, predictor
from scourhpc.kernels.leapfrog import leapfrog
from scourhpc.kernels.reduce import DT_CODES, REDUCE_THREADS, max_force, select_dt

MAX_PAIRS = 32  # device steps between host reads: at most 64


class PassTimer:
    """Time per pass. On CUDA, events are resolved lazily after the next host sync; on CPU, wall clock."""

    def __init__(self, device: str, prefix: str = "", total: dict[str, float] | None = None):
        self.cuda = str(device).startswith("cuda")
        self.total: dict[str, float] = defaultdict(float) if total is None else total
        self.pending: list[tuple[str, object, object]] = []
        self.enabled = True
        self.prefix = prefix

    def __call__(self, name: str):
        return _Timed(self, self.prefix + name)

    def resolve(self) -> None:
        for name, a, b in self.pending:
            self.total[name] += wp.get_event_elapsed_time(a, b) * 1e-3
        self.pending.clear()

    def prefixed(self, prefix: str) -> PassTimer:
        """A timer booking into the same totals under `prefix + pass` (the overlap band's passes)."""
        t = PassTimer("cpu", prefix, self.total)
        t.cuda, t.pending, t.enabled = self.cuda, self.pending, self.enabled
        return t


class _Timed:
    def __init__(self, timer: PassTimer, name: str):
        self.t, self.name = timer, name

    def __enter__(self):
        if not self.t.enabled:
            return self
        if self.t.cuda:
            self.a = wp.Event(enable_timing=True)
            wp.record_event(self.a)
        else:
            self.a = time.perf_counter()
        return self

    def __exit__(self, *exc):
        if not self.t.enabled:
            return False
        if self.t.cuda:
            b = wp.Event(enable_timing=True)
            wp.record_event(b)
            self.t.pending.append((self.name, self.a, b))
        else:
            self.t.total[self.name] += time.perf_counter() - self.a
        return False


@dataclass
class DtReport:
    """This rank's eq. 3.9 time step before the output-time cap: its limiting criterion, whether a non-finite
    value was seen."""

    dt: float
    limit: str
    bad: bool


@dataclass
class Chunk:
    """What a chunk of device steps hands back at its one host read."""

    time: float
    dt: float
    limit: str
    bad: bool
    min_dt: float  # the smallest uncapped dt of the chunk (inf: every step was capped) and its criterion
    min_limit: str


def device_steps_mode(device: str, sediment: bool = False) -> str:
    mode = os.environ.get("SCOURHPC_DEVICE_STEPS", "auto").strip().lower()
    if mode not in ("auto", "graph", "plain", "off"):
        raise ValueError("SCOURHPC_DEVICE_STEPS must be auto, graph, plain or off")
    if mode == "auto":
        # measured on an H100 (2026-12-24, BENCHMARKS.md): the graph took sediment_collapse2d (6 k particles) from
        # 2.81 to 0.58 ms/step and erodible_dambreak2d (330 k) from 4.15 to 2.79; water plans are not measured yet
        mode = "graph" if sediment and str(device).startswith("cuda") else "off"
    if mode == "graph" and not str(device).startswith("cuda"):
        mode = "plain"  # Warp's CPU graphs do not replay the host-side radix sort of a step
    return mode


class Stepper:
    def __init__(self, model, timer: PassTimer, strategy):
        self.model, self.timer, self.strategy = model, timer, strategy
        self.device = model.device
        d = self.device
        self._fmax = wp.zeros(3, dtype=float, device=d)
        self._dt_dev = wp.zeros(1, dtype=float, device=d)  # the dt the integrator reads
        self._clock = wp.zeros(7, dtype=wp.float64, device=d)  # select_dt's [time, t_next, min dt, ...]
        self._graphs: dict[tuple, object] = {}
        self.device_steps = device_steps_mode(d, model.plan.sediment)
        self.shifter = None
        if model.plan.shifting:
            from scourhpc.kernels.shifting_pass import ShiftPass

            self.shifter = ShiftPass(model)

    # ----------------------------------------------------------------------------------------- one step
    def neighbours(self, state, cells) -> None:
        self.strategy.neighbours(state, cells, self.timer)

    def evaluate(self, state, cells, decide_yield: bool) -> None:
        self.strategy.evaluate(self.model, state, cells, self.timer, decide_yield)

    def _max_force(self, state) -> int:
        """Launch the eq. 3.9 maxima into _fmax; returns how many particles report a viscosity (0: none)."""
        m, st = self.model, state
        self._fmax.zero_()
        nt = min(st.n, REDUCE_THREADS)
        n_nu = st.n if m.passes.stress is not None else 0
        wp.launch(max_force, nt, inputs=[st.acc, st.phase, m.rows, st.nu_dt, st.pos, st.vel, st.n, n_nu, nt],
                  outputs=[self._fmax], device=self.device)
        return n_nu

    def local_dt(self, state) -> DtReport:
        """This rank's eq. 3.9 limits from its particles' maxima (one host read)."""
        self.strategy.before_dt(state)
        with self.timer("dt"):
            n_nu = self._max_force(state)
            fm = self._fmax.numpy()
            f_max = math.sqrt(float(fm[0]))
        self.timer.resolve()
        lim = self.model.dt_limits(f_max, float(fm[1]) if n_nu else None)
        limit = min(lim, key=lim.get)
        return DtReport(lim[limit], limit, bool(fm[2] > 0))

    def advance(self, state, cells, choose_dt=None) -> float:
        """Neighbours, both evaluations and the predictor-corrector of one step (or the one evaluation of the
        leapfrog: kernels/leapfrog.py). `choose_dt(state)` gives the dt from the host (one read); without it,
        select_dt takes it on the device with no host read (returns nan)."""
        m, st = self.model, state
        self.neighbours(st, cells)
        self.evaluate(st, cells, m.plan.leapfrog)  # the predictor's evaluation keeps the yield flags (stress.py)
        if choose_dt is None:
            with self.timer("dt"):
                n_nu = self._max_force(st)
                s = m.scene
                wp.launch(select_dt, 1, inputs=[self._fmax, s.h, s.courant, s.viscous_number, m.c_max, m.nu_max,
                                                int(n_nu > 0)], outputs=[self._dt_dev, self._clock],
                          device=self.device)
            dt = math.nan
        else:
            dt = choose_dt(st)
            self._dt_dev.fill_(dt)
        if m.plan.leapfrog:
            with self.timer("integrate"):
                wp.launch(leapfrog, st.n, inputs=[st.posd, st.pos, st.vel, st.phase, m.rows, st.acc, st.drho,
                                                  self._dt_dev, wp.vec3d(*m.origin), m.period_x, st.rhod,
                                                  st.vel_half, st.rhod_half, int(st.leapfrog_start)],
                          device=self.device)
            st.leapfrog_start = False
            self._wet(st)
            return dt
        args = [st.posd, st.pos, st.vel, st.phase, m.rows, st.acc, st.drho, st.yielded, st.uvisc,
                int(m.passes.plug_velocity is not None), self._dt_dev, wp.vec3d(*m.origin), m.period_x,
                st.vel0, st.rhod, st.rhod0, int("rhod0" in m.fields.full)]
        with self.timer("integrate"):
            wp.launch(predictor, st.n, inputs=args, device=self.device)
        # the corrector's evaluation decides the yield flags (it reads the predictor's accelerations)
        self.evaluate(st, cells, True)
        with self.timer("integrate"):
            wp.launch(corrector, st.n, inputs=args, device=self.device)
        self._wet(st)
        return dt

    def _wet(self, st) -> None:
        if self.model.plan.wetting:  # effects/wetting.py: drained sediment reached by the liquid becomes saturated
            with self.timer("wetting"):
                wp.launch(wet_phases, st.n, inputs=[st.phase, self.model.rows, st.wet], device=self.device)

    def step(self, state, cells, choose_dt) -> float:
        """One host-stepped step: advance, then the particle shift (kernels/shifting_pass.py) where planned."""
        dt = self.advance(state, cells, choose_dt)
        if self.shifter is not None:
            self.strategy.before_shift(state)
            with self.timer("shifting"):
                self.shifter.apply(state, cells, dt)
        return dt

    # ------------------------------------------------------------------------- steps without a host read
    def device_pairs(self, t_now: float, t_next: float, steps_left: int) -> int:
        """How many pairs of device steps to take now: as many as surely end before t_next — no step is longer
        than the sound limit Co h / c_max of eq. 3.9, whatever the other limits do — and within `steps_left`;
        0 means take host steps (they land on t_next exactly)."""
        if self.device_steps == "off" or self.shifter is not None or not self.strategy.device_steps or \
                self.model.plan.leapfrog:  # not yet measured in device steps (its start flag is the host's)
            return 0
        s = self.model.scene
        room = 0.98 * (t_next - t_now) / (s.courant * s.h / self.model.c_max)
        return max(int(min(room, steps_left, 2 * MAX_PAIRS)) // 2, 0)

    def advance_on_device(self, state, cells, pairs: int, t_now: float, dt_prev: float, t_next: float) -> Chunk:
        """2 x `pairs` steps with dt from the device and one host read at the end (module docstring)."""
        self._clock.assign(np.array([t_now, t_next, math.inf, 0.0, dt_prev, 0.0, 0.0]))
        t0 = time.perf_counter()
        enabled, self.timer.enabled = self.timer.enabled, False  # no events inside a graph
        try:
            if self.device_steps == "graph":
                graph = self._graph(state, cells)
                for _ in range(pairs):
                    wp.capture_launch(graph)
            else:
                for _ in range(2 * pairs):
                    self.advance(state, cells)
            c = self._clock.numpy()
        finally:
            self.timer.enabled = enabled
        self.timer.total["device_steps"] += time.perf_counter() - t0
        return Chunk(float(c[0]), float(c[4]), DT_CODES[int(c[5])], bool(c[3] > 0), float(c[2]), DT_CODES[int(c[6])])

    def _buffers(self, state, cells) -> tuple:
        """What a captured graph is bound to: the particle count and every buffer a step reads or swaps."""
        st, c = state, cells
        ptrs = [getattr(st, f).ptr for f in st.fields] + [st.arena.ptr]  # the step fields and sort scratch
        ptrs += [st.yielded.ptr, st.yield_next.ptr, st.anchor_next.ptr, c.keys.ptr, c.order.ptr, c.starts.ptr]
        return (st.n, *ptrs)

    def _graph(self, state, cells):
        """The captured pair of steps for the current buffers (a step swaps its double buffers: two steps put
        every one back, so a pair replays; an odd host step in between selects the other parity's graph)."""
        key = self._buffers(state, cells)
        graph = self._graphs.get(key)
        if graph is None:
            if len(self._graphs) >= 4:  # the particle count changed (outflow): old graphs are stale
                self._graphs.clear()
            with wp.ScopedCapture(device=self.device, force_module_load=False) as cap:  # loaded by host steps
                self.advance(state, cells)
                self.advance(state, cells)
            if self._buffers(state, cells) != key:
                raise RuntimeError("a captured pair of steps must leave every buffer where it found it")
            graph = self._graphs[key] = cap.graph
        return graph

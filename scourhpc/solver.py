"""The time loop: neighbours -> passes (from the effect plan) -> predictor-corrector -> dt, with recorders,
snapshots, run.json and the stability monitor. One host read per step (the time step, eq. 3.9) — or, between
output times, none: `device steps` take dt on the device (kernels/reduce.py select_dt) and run in chunks with
one host read per chunk, optionally as a captured graph of two steps replayed per chunk. Small scenes
(sediment, 1e4-1e5 particles, 1e5-1e6 steps) are launch-bound on a GPU: the graph removes the per-launch host
cost and the per-step sync.

  SCOURHPC_DEVICE_STEPS   auto (default: off, until measured on a GPU) | graph (CUDA; plain on a CPU) |
                          plain (device dt, no capture) | off
"""

from __future__ import annotations

import math
import os
import signal
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import warp as wp

from scourhpc.build import build_particles
from scourhpc.io import Progress, RunInfo, latest_snapshot, prune_after, versions, write_snapshot
from scourhpc.kernels.evaluate import evaluate
from scourhpc.kernels.integrate import corrector, predictor
from scourhpc.kernels.neighbours import CellList
from scourhpc.kernels.reduce import DT_CODES, REDUCE_THREADS, max_force, select_dt
from scourhpc.lifecycle import StopFlag, signal_name, stop_signals, utc_now
from scourhpc.model import Model, State
from scourhpc.monitor import Monitor, Unstable
from scourhpc.plan import plan_flags
from scourhpc.recorders import OutputSchedule, Recorders
from scourhpc.scene import Scene

MAX_PAIRS = 32  # device steps between host reads: at most 64


class PassTimer:
    """Time per pass. On CUDA, events are resolved lazily after the next host sync; on CPU, wall clock."""

    def __init__(self, device: str):
        self.cuda = str(device).startswith("cuda")
        self.total: dict[str, float] = defaultdict(float)
        self.pending: list[tuple[str, object, object]] = []
        self.enabled = True

    def __call__(self, name: str):
        return _Timed(self, name)

    def resolve(self) -> None:
        for name, a, b in self.pending:
            self.total[name] += wp.get_event_elapsed_time(a, b) * 1e-3
        self.pending.clear()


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


class Solver:
    def __init__(self, scene: Scene, device: str = "cpu", particles=None):
        self.scene = scene
        self.device = device
        self.model = Model(scene, device)
        self.particles = particles if particles is not None else build_particles(scene, self.model.table)
        self.state = State(self.model, self.particles)
        self.cells = CellList(self.state.capacity, self.model.grid_shape, device)
        self.time = 0.0
        self.step_count = 0
        self.dt = 0.0
        self.dt_limit = ""
        self.timer = PassTimer(device)
        self._fmax = wp.zeros(3, dtype=float, device=device)
        self._dt_dev = wp.zeros(1, dtype=float, device=device)  # the dt the integrator reads
        self._clock = wp.zeros(7, dtype=wp.float64, device=device)  # select_dt's [time, t_next, min dt, ...]
        self._graphs: dict[tuple, object] = {}
        self.device_steps = os.environ.get("SCOURHPC_DEVICE_STEPS", "auto").strip().lower()
        if self.device_steps not in ("auto", "graph", "plain", "off"):
            raise ValueError("SCOURHPC_DEVICE_STEPS must be auto, graph, plain or off")
        if self.device_steps == "auto":  # opt-in until measured on a GPU (BENCHMARKS.md)
            self.device_steps = "off"
        if self.device_steps == "graph" and not str(device).startswith("cuda"):
            self.device_steps = "plain"  # Warp's CPU graphs do not replay the host-side radix sort of a step
        self.monitor = Monitor(self)
        self.bad_state = False
        self.collective_checks = False  # the MPI solver runs the per-step checks after its reductions
        self._fault = _parse_fault(os.environ.get("SCOURHPC_FAULT", ""))
        # the yield flags are decided in the corrector's evaluation (it reads the predictor's accelerations,
        # in the same particle order); the predictor's evaluation keeps them (kernels/stress.py)
        self._decide_yield = False
        self.shifter = None
        if self.model.plan.shifting:
            from scourhpc.kernels.shifting_pass import ShiftPass

            self.shifter = ShiftPass(self.model)

    # ----------------------------------------------------------------------------------------- one step
    def neighbours(self) -> None:
        st = self.state
        with self.timer("neighbours"):
            order = self.cells.sort(st.pos, st.n, self.model.grid)
            st.permute(order)

    def rates(self) -> None:
        evaluate(self.model, self.state, self.cells, self.timer, self._decide_yield)

    def _max_force(self) -> int:
        """Launch the eq. 3.9 maxima into _fmax; returns how many particles report a viscosity (0: none)."""
        m, st = self.model, self.state
        self._fmax.zero_()
        nt = min(st.n, REDUCE_THREADS)
        n_nu = st.n if m.passes.stress is not None else 0
        wp.launch(max_force, nt, inputs=[st.acc, st.phase, m.rows, st.nu_dt, st.pos, st.vel, st.n, n_nu, nt],
                  outputs=[self._fmax], device=self.device)
        return n_nu

    def compute_dt(self, t_cap: float = math.inf) -> float:
        m = self.model
        with self.timer("dt"):
            n_nu = self._max_force()
            fm = self._fmax.numpy()
            f_max = math.sqrt(float(fm[0]))
        self.bad_state = bool(fm[2] > 0)
        if self.bad_state and not self.collective_checks:
            self.monitor.check(final=True)  # raises non_finite naming the particles where the NaN appeared
        self.timer.resolve()
        lim = m.dt_limits(f_max, float(fm[1]) if n_nu else None)
        self.dt_limit = min(lim, key=lim.get)
        dt = lim[self.dt_limit]
        if not self.collective_checks:
            self.monitor.check_dt(dt, self.dt_limit)
        if t_cap < dt:
            dt, self.dt_limit = t_cap, "output time"
        return dt

    def _advance(self, t_cap: float, on_device: bool) -> float:
        """Neighbours, both evaluations and the predictor-corrector of one step. The dt comes from the host
        (compute_dt: one read) or, `on_device`, from select_dt without any host read (returns nan then)."""
        m, st = self.model, self.state
        self.neighbours()
        self._decide_yield = False
        self.rates()
        if on_device:
            with self.timer("dt"):
                n_nu = self._max_force()
                s = self.scene
                wp.launch(select_dt, 1, inputs=[self._fmax, s.h, s.courant, s.viscous_number, m.c_max, m.nu_max,
                                                int(n_nu > 0)], outputs=[self._dt_dev, self._clock],
                          device=self.device)
            dt = math.nan
        else:
            dt = self.compute_dt(t_cap)
            self._dt_dev.fill_(dt)
        args = [st.posd, st.pos, st.vel, st.phase, m.rows, st.acc, st.drho, st.yielded, st.uvisc,
                int(m.passes.plug_velocity is not None), self._dt_dev, wp.vec3d(*m.origin), m.period_x,
                st.posd0, st.vel0, st.rhod, st.rhod0]
        with self.timer("integrate"):
            wp.launch(predictor, st.n, inputs=args, device=self.device)
        self._decide_yield = True
        self.rates()
        with self.timer("integrate"):
            wp.launch(corrector, st.n, inputs=args, device=self.device)
        return dt

    def step(self, t_cap: float = math.inf) -> float:
        dt = self._advance(t_cap, on_device=False)
        st = self.state
        if self.shifter is not None:
            with self.timer("shifting"):
                self.shifter.apply(st, self.cells, dt)
        self.time += dt
        self.step_count += 1
        self.dt = dt
        if self._fault is not None:
            self._inject_fault()
        return dt

    # ------------------------------------------------------------------------- steps without a host read
    def device_pairs(self, t_next: float, steps_left: int) -> int:
        """How many pairs of device steps to take now: as many as surely end before t_next — no step is longer
        than the sound limit Co h / c_max of eq. 3.9, whatever the other limits do — and within `steps_left`;
        0 means take host steps (they land on t_next exactly)."""
        if self.device_steps == "off" or self.shifter is not None or self._fault is not None:
            return 0
        room = 0.98 * (t_next - self.time) / (self.scene.courant * self.scene.h / self.model.c_max)
        return max(int(min(room, steps_left, 2 * MAX_PAIRS)) // 2, 0)

    def advance_on_device(self, pairs: int, t_next: float) -> None:
        """2 x `pairs` steps with dt from the device and one host read at the end (module docstring)."""
        self._clock.assign(np.array([self.time, t_next, math.inf, 0.0, self.dt, 0.0, 0.0]))
        t0 = time.perf_counter()
        enabled, self.timer.enabled = self.timer.enabled, False  # no events inside a graph
        try:
            if self.device_steps == "graph":
                graph = self._graph()
                for _ in range(pairs):
                    wp.capture_launch(graph)
            else:
                for _ in range(2 * pairs):
                    self._advance(math.inf, on_device=True)
            c = self._clock.numpy()
        finally:
            self.timer.enabled = enabled
        self.timer.total["device_steps"] += time.perf_counter() - t0
        self.time, self.dt = float(c[0]), float(c[4])
        self.step_count += 2 * pairs
        self.dt_limit = DT_CODES[int(c[5])]
        self.bad_state = bool(c[3] > 0)
        if self.bad_state:
            self.monitor.check(final=True)  # raises non_finite, naming the particles
        if math.isfinite(c[2]):
            self.monitor.check_dt(float(c[2]), DT_CODES[int(c[6])])

    def _buffers(self) -> tuple:
        """What a captured graph is bound to: the particle count and every buffer a step reads or swaps."""
        st, c = self.state, self.cells
        ptrs = [getattr(st, f).ptr for f in st.fields] + [a.ptr for a in st.spare.values()]
        ptrs += [st.yielded.ptr, st.yield_next.ptr, st.anchor_next.ptr, c.keys.ptr, c.order.ptr, c.starts.ptr]
        return (st.n, *ptrs)

    def _graph(self):
        """The captured pair of steps for the current buffers (a step swaps its double buffers: two steps put
        every one back, so a pair replays; an odd host step in between selects the other parity's graph)."""
        key = self._buffers()
        graph = self._graphs.get(key)
        if graph is None:
            if len(self._graphs) >= 4:  # the particle count changed (outflow): old graphs are stale
                self._graphs.clear()
            with wp.ScopedCapture(device=self.device, force_module_load=False) as cap:  # loaded by host steps
                self._advance(math.inf, on_device=True)
                self._advance(math.inf, on_device=True)
            if self._buffers() != key:
                raise RuntimeError("a captured pair of steps must leave every buffer where it found it")
            graph = self._graphs[key] = cap.graph
        return graph

    # ---------------------------------------------------------------------------------------- monitor
    def diagnostics(self) -> dict[str, float]:
        return self.monitor.reduce()

    def check_stable(self, final: bool = False) -> dict[str, float]:
        return self.monitor.check(final=final)

    def _inject_fault(self) -> None:
        """Test hooks: SCOURHPC_FAULT=nan:STEP:ID plants a NaN velocity in particle ID at step STEP;
        SCOURHPC_FAULT=signal:STEP:RANK[:SIGNAL] sends this process SIGNAL (default SIGTERM) at step STEP, on MPI
        rank RANK only (0 in a serial run): a stop signal that reaches one rank; SCOURHPC_FAULT=hang:STEP:RANK
        stops rank RANK at step STEP without failing (a rank that no longer answers: parallel/comm.py's watchdog)."""
        kind, step, pid, *rest = self._fault
        if kind == "hang":
            comm = getattr(self, "comm", None)
            if self.step_count == step and (comm.rank if comm is not None else 0) == pid:
                while True:
                    time.sleep(3600.0)
            return
        if kind == "signal":
            comm = getattr(self, "comm", None)
            if self.step_count == step and (comm.rank if comm is not None else 0) == pid:
                os.kill(os.getpid(), getattr(signal, rest[0] if rest else "SIGTERM"))
            return
        if kind == "nan" and self.step_count == step:
            st = self.state
            ids = st.id.numpy()[: st.n]
            k = np.nonzero(ids == pid)[0]
            if len(k):
                v = st.vel.numpy()
                v[k[0], 0] = np.nan
                st.vel.assign(v)

    # ------------------------------------------------------------------------------------------- a run
    def particle_counts(self) -> dict[str, int]:
        ph = self.particles.phase
        return {name: int(np.sum(ph == k)) for k, name in enumerate(self.model.table.names)}

    def run(self, run_dir: str | Path, end_time: float | None = None, progress: bool = True,
            meta: dict | None = None, resume: dict | None = None) -> dict:
        """Run to `end_time`, writing the run directory; returns the final run.json content. `meta`: extra
        run.json entries (provenance); `resume`: {"snapshot", "time", "step", "in_place"} of a resumed run (the
        caller has loaded its particles, time and step). A stop signal ends the run after the current step with
        a snapshot and status 'interrupted' (lifecycle.py)."""
        with stop_signals() as flag:
            return self._run(Path(run_dir), end_time, progress, meta or {}, resume, flag)

    def stop_requested(self, flag: StopFlag) -> int:
        """The signal that asks this run to stop after the current step (0: none); collective under MPI."""
        return flag.signum

    def _run(self, run_dir: Path, end_time: float | None, progress: bool, meta: dict, resume: dict | None,
             flag: StopFlag) -> dict:
        s = self.scene
        run_dir.mkdir(parents=True, exist_ok=True)
        end = s.end_time if end_time is None else end_time
        info = RunInfo(run_dir, {
            "scene": s.raw, "scene_name": s.name, "versions": versions(), "devices": [str(self.device)],
            "ranks": 1, "particles": self.particle_counts(), "n_particles": int(self.state.n),
            "effects": [{"name": e.name, "reason": e.reason} for e in self.model.effects],
            "plan": plan_flags(self.model.plan), "dx": s.dx, "h": s.h, "c0": dict(zip(self.model.table.names,
                                                                                       self.model.table.c0.tolist())),
            "status": "running", "end_time": end, **meta, **_resume_meta(resume, self)})
        info.write()
        rec = Recorders(self.model, run_dir)
        sched = _schedule(s, end, self.time, rec, resume, run_dir)
        shift_log: list[dict] = []
        bar = Progress(end, enabled=progress, log_interval_s=s.output.log_interval)
        wall0 = time.perf_counter()
        status, diag, stop = "completed", None, 0
        mass0 = self._mass_by_phase()

        def record(final: bool = False) -> None:
            t = self.time
            if sched.due("gauge", t, final):
                rec.sample_gauges(t, self.state, self.cells.starts)
            walls = sched.wall_due(t, final)
            if walls is not None:
                rec.sample_walls(t, walls, self.state, self.cells.starts)
            if sched.profile_due(t):
                rec.sample_profiles(t, self.state, self.cells.starts)
            if sched.due("snapshot", t, final):
                self.write_snapshot(run_dir)
                rec.flush()
                if self.shifter is not None:  # issue 4: free-surface fraction and largest shift per output
                    shift_log.append({"time": t, "step": self.step_count, **self.shifter.pop_stats()})
                info.update(steps=self.step_count, simulated_time=t, wall_time=time.perf_counter() - wall0,
                            time_per_pass=dict(self.timer.total), shifting=shift_log or None)
                info.write()

        try:
            # sample the initial state on sorted arrays
            self.neighbours()
            record()
            self.monitor.save_good()  # the initial state is the first good one
            every = s.stability.check_every
            next_check = (self.step_count // every + 1) * every  # a resumed run checks at the same steps
            while self.time < end * (1 - 1e-12):
                nxt = sched.next_time()
                pairs = self.device_pairs(nxt, next_check - self.step_count)
                if pairs:
                    self.advance_on_device(pairs, nxt)
                else:
                    self.step(t_cap=max(nxt - self.time, 0.0) if nxt > self.time else math.inf)
                if self.step_count >= next_check:
                    self.check_stable()
                    next_check = (self.step_count // every + 1) * every
                if sched.reached(self.time):
                    self.neighbours()  # recorders search cells of the current positions
                    record()
                bar.update(self.time, self.dt, self.step_count)
                stop = self.stop_requested(flag)
                if stop:
                    status = "interrupted"
                    break
            else:
                self.check_stable(final=True)  # not at an interrupt: the final check may remove outflow
        except Unstable as e:
            status, diag = "unstable", e.diagnostic
            snap = self.monitor.write_last_good(run_dir)
            diag["last_good_snapshot"] = snap
        except BaseException as e:
            info.update(status="failed", steps=self.step_count, simulated_time=self.time,
                        wall_time=time.perf_counter() - wall0, finished_utc=utc_now(),
                        error=f"{type(e).__name__}: {e}")
            info.write()
            bar.close("failed")
            raise
        finally:
            self.timer.resolve()
        if status == "completed":
            self.neighbours()
            record(final=True)
        elif status == "interrupted":
            # the state as the uninterrupted run has it after this step (same order too: the next step's sort
            # starts from it), so a resume continues bit for bit; no gauge sample, the schedule has none here
            snap = self.write_snapshot(run_dir) if sched.last["snapshot"] != self.time else None
            info.update(interrupted={"signal": signal_name(stop), "utc": flag.utc or utc_now(),
                                     "step": self.step_count, "simulated_time": self.time,
                                     "snapshot": snap or latest_snapshot(run_dir)})
        rec.flush()
        mass1 = self._mass_by_phase()
        info.update(status=status, steps=self.step_count, simulated_time=self.time,
                    wall_time=time.perf_counter() - wall0, time_per_pass=dict(self.timer.total),
                    mass_initial=mass0, mass_final=mass1, outflow=dict(self.monitor.removed),
                    outflow_mass=dict(self.monitor.removed_mass),
                    diagnostics=self.diagnostics() if diag is None else None,
                    particle_steps_per_second=self.state.n * (self.step_count - info.data.get("start_step", 0))
                    / max(time.perf_counter() - wall0, 1e-9), finished_utc=utc_now())
        if diag is not None:
            info.update(diagnostic=diag)
        info.write()
        bar.close(status)
        return dict(info.data)

    def _mass_by_phase(self) -> dict[str, float]:
        ph = self.state.phase.numpy()[: self.state.n]
        t = self.model.table
        return {name: float(np.sum(ph == k) * t.mass[k]) for k, name in enumerate(t.names)}

    def write_snapshot(self, run_dir: Path) -> str:
        """Snapshot of the current state (float64 positions: a run resumes from it exactly)."""
        h = self.state.host()
        return write_snapshot(run_dir, step=self.step_count, time=self.time, dx=self.scene.dx, h=self.scene.h,
                              phase_names=self.model.table.names, fields=h)


def _resume_meta(resume: dict | None, solver) -> dict:
    """run.json entries of the run's start: its first step and time, and the snapshot it continues."""
    out = {"start_step": int(solver.step_count), "start_time": float(solver.time)}
    if resume:
        out["resumed_from"] = {"snapshot": str(resume["snapshot"]), "time": float(resume["time"]),
                               "step": int(resume["step"]), "in_place": bool(resume.get("in_place"))}
    return out


def _schedule(scene: Scene, end: float, start: float, rec: Recorders, resume: dict | None, run_dir: Path,
              root: bool = True) -> OutputSchedule:
    """The output timetable; a run continued in place takes back its gauges and profiles up to the snapshot and
    records nothing twice (no gauge sample or snapshot at its start: the run it continues wrote them), so its
    files equal those of the run that was never stopped."""
    sched = OutputSchedule(scene.output, end, start=start, wall_intervals=[w.interval for w in scene.wall_probes])
    if resume and resume.get("in_place"):
        gone = prune_after(run_dir, start) if root else []
        if gone:
            print(f"scourhpc: {len(gone)} snapshot(s) after t = {start:.6g} s removed: the run continues from "
                  f"{resume['snapshot']}", file=sys.stderr)
        tg, tp = rec.continue_from(start)
        if tg is not None:
            sched.book("gauge", tg)
        if rec.last_wall is not None:
            sched.book_walls(rec.last_wall)
        if tp is not None:
            sched.drop_profiles_until(tp)
        sched.book("snapshot", start)
    return sched


def _parse_fault(spec: str):
    if not spec:
        return None
    kind, step, pid, *rest = spec.split(":")
    return kind, int(step), int(pid), *rest

"""A Solver: the objects of one run, built once — Model (static), State and cells (the particles of this
process), pass timer, stability monitor, Stepper (stepper.py: one step on that state) — and the run's clock (time,
step, dt). The communication strategy (strategy.py `Serial`, parallel/slab.py `Slab`) is the only thing that
differs between one process and a rank of a slab decomposition; `run()` hands the solver to the one run driver
(driver.py)."""

from __future__ import annotations

import math
import os
import signal
import time
from pathlib import Path

import numpy as np

from scourhpc.build import build_particles
from scourhpc.io import write_snapshot
from scourhpc.model import Model
from scourhpc.monitor import Unstable
from scourhpc.scene import Scene
from scourhpc.stepper import PassTimer, Stepper
from scourhpc.strategy import Serial

__all__ = ["PassTimer", "Solver", "Unstable"]


class Solver:
    def __init__(self, scene: Scene, device: str = "cpu", particles=None, strategy: Serial | None = None):
        """`particles`: the whole initial set (default: built from the scene); `strategy`: Serial (default) or
        a parallel.slab.Slab, which keeps this rank's share."""
        self.scene = scene
        self.device = device
        self.strategy = strategy if strategy is not None else Serial()
        self.model = Model(scene, device)
        whole = particles if particles is not None else build_particles(scene, self.model.table)
        self.particles = self.strategy.local_particles(scene, self.model, whole)
        self.time = 0.0
        self.step_count = 0
        self.dt = 0.0
        self.dt_limit = ""
        self.bad_state = False
        self.timer = PassTimer(device)
        self.state = self.strategy.make_state(self.model, self.particles)
        self.cells = self.strategy.make_cells(self.model, self.state, whole)
        self.stepper = Stepper(self.model, self.timer, self.strategy)
        self.monitor = self.strategy.make_monitor(self, whole)
        self._fault = _parse_fault(os.environ.get("SCOURHPC_FAULT", ""))
        self._decide_yield = False  # what rates() passes when called on its own (tests, tools)
        self.strategy.bind(self)

    @property
    def shifter(self):
        return self.stepper.shifter

    @property
    def device_steps(self) -> str:
        return self.stepper.device_steps

    # ----------------------------------------------------------------------------------------- one step
    def neighbours(self) -> None:
        self.stepper.neighbours(self.state, self.cells)

    def rates(self, decide_yield: bool | None = None) -> None:
        """One evaluation on the current state (kernels/evaluate.py)."""
        self.stepper.evaluate(self.state, self.cells, self._decide_yield if decide_yield is None else decide_yield)

    def compute_dt(self, t_cap: float = math.inf) -> float:
        """The run's eq. 3.9 time step (the same on every rank), checked by the monitor, capped at `t_cap`."""
        r = self.strategy.combine_dt(self.stepper.local_dt(self.state))
        self.bad_state = r.bad
        if r.bad:
            self.monitor.check(final=True)  # raises non_finite naming the particles where the NaN appeared
        self.dt_limit = r.limit
        self.monitor.check_dt(r.dt, r.limit)
        if t_cap < r.dt:
            self.dt_limit = "output time"
            return t_cap
        return r.dt

    def step(self, t_cap: float = math.inf) -> float:
        self.strategy.before_step(self.step_count)
        dt = self.stepper.step(self.state, self.cells, lambda st: self.compute_dt(t_cap))
        self.time += dt
        self.step_count += 1
        self.dt = dt
        if self._fault is not None:
            self._inject_fault()
        self.strategy.after_step(self.step_count)
        return dt

    def device_pairs(self, t_next: float, steps_left: int) -> int:
        if self._fault is not None:
            return 0
        return self.stepper.device_pairs(self.time, t_next, steps_left)

    def advance_on_device(self, pairs: int, t_next: float) -> None:
        """2 x `pairs` steps with dt from the device and one host read (stepper.py), then the monitor's checks."""
        c = self.stepper.advance_on_device(self.state, self.cells, pairs, self.time, self.dt, t_next)
        self.time, self.dt, self.dt_limit, self.bad_state = c.time, c.dt, c.limit, c.bad
        self.step_count += 2 * pairs
        if self.bad_state:
            self.monitor.check(final=True)  # raises non_finite, naming the particles
        if math.isfinite(c.min_dt):
            self.monitor.check_dt(c.min_dt, c.min_limit)

    # ---------------------------------------------------------------------------------------- monitor
    def diagnostics(self) -> dict[str, float]:
        return self.monitor.reduce()

    def check_stable(self, final: bool = False) -> dict[str, float]:
        d = self.monitor.check(final=final)
        self.strategy.after_check(d, self.dt)
        return d

    def _inject_fault(self) -> None:
        """Test hooks: SCOURHPC_FAULT=nan:STEP:ID plants a NaN velocity in particle ID at step STEP;
        SCOURHPC_FAULT=signal:STEP:RANK[:SIGNAL] sends this process SIGNAL (default SIGTERM) at step STEP, on MPI
        rank RANK only (0 in a serial run): a stop signal that reaches one rank; SCOURHPC_FAULT=hang:STEP:RANK
        stops rank RANK at step STEP without failing (a rank that no longer answers: parallel/comm.py's watchdog)."""
        kind, step, pid, *rest = self._fault
        here = self.step_count == step and self.strategy.rank == pid
        if kind == "hang":
            while here:
                time.sleep(3600.0)
        elif kind == "signal":
            if here:
                os.kill(os.getpid(), getattr(signal, rest[0] if rest else "SIGTERM"))
        elif kind == "nan" and self.step_count == step:
            st = self.state
            k = np.nonzero(st.id.numpy()[: st.n] == pid)[0]
            if len(k):
                v = st.vel.numpy()
                v[k[0], 0] = np.nan
                st.vel.assign(v)

    # ------------------------------------------------------------------------------------------- a run
    def particle_counts(self) -> dict[str, int]:
        return self.strategy.particle_counts(self.state, self.model.table)

    def _mass_by_phase(self) -> dict[str, float]:
        t = self.model.table
        c = self.particle_counts()
        return {name: float(c[name] * t.mass[k]) for k, name in enumerate(t.names)}

    def write_snapshot(self, run_dir: Path, state=None, step: int | None = None,
                       t: float | None = None) -> str | None:
        """Snapshot of the current state, or of `state` at (`step`, `t`) (float64 positions: a run resumes
        from it exactly); under MPI gathered to rank 0 and written as one file, sorted by id (None on the other
        ranks)."""
        h = self.strategy.owned_host(self.state if state is None else state)
        if h is None:
            return None
        return write_snapshot(run_dir, step=self.step_count if step is None else step,
                              time=self.time if t is None else t, dx=self.scene.dx, h=self.scene.h,
                              phase_names=self.model.table.names, fields=h)

    def run(self, run_dir: str | Path, end_time: float | None = None, progress: bool = True,
            meta: dict | None = None, resume: dict | None = None) -> dict:
        """Run to `end_time`, writing the run directory; returns the final run.json content (driver.py)."""
        from scourhpc.driver import run

        return run(self, Path(run_dir), end_time, progress, meta or {}, resume)


def _parse_fault(spec: str):
    if not spec:
        return None
    kind, step, pid, *rest = spec.split(":")
    return kind, int(step), int(pid), *rest

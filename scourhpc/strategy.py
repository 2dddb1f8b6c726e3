"""The communication strategy a Solver and the run driver (driver.py) go through: everything that differs
between one process and a slab decomposition. `Serial` is the one-process strategy, every hook a no-op or the
local answer; parallel/slab.py's `Slab` fills the same hooks with halos, migration, rebalancing, collective
reductions and rank-0 writes (MPI stays in scourhpc/parallel/)."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from scourhpc.build import Particles
from scourhpc.kernels.evaluate import evaluate
from scourhpc.kernels.neighbours import CellList
from scourhpc.model import Model, State
from scourhpc.monitor import Monitor
from scourhpc.recorders import Recorders


class Serial:
    root = True  # writes the run directory
    rank = 0
    size = 1
    device_steps = True  # a step needs no collective: device steps may run without host reads

    # ------------------------------------------------------------------------------------- built once
    def local_particles(self, scene, model: Model, particles: Particles) -> Particles:
        """This process's share of the whole particle set."""
        return particles

    def make_state(self, model: Model, particles: Particles) -> State:
        return State(model, particles)

    def make_cells(self, model: Model, state: State, particles: Particles) -> CellList:
        return CellList(state.capacity, model.grid_shape, model.device, arena=state)

    def make_monitor(self, solver, particles: Particles) -> Monitor:
        return Monitor(solver, particles)

    def bind(self, solver) -> None:
        """Called once the solver holds its model, state, cells, timer and monitor."""

    # ---------------------------------------------------------------------------------- inside a step
    def neighbours(self, state: State, cells, timer) -> None:
        with timer("neighbours"):
            order = cells.sort(state.pos, state.n, state.model.grid)
            state.permute(order)

    def evaluate(self, model: Model, state: State, cells, timer, decide_yield: bool) -> None:
        evaluate(model, state, cells, timer, decide_yield)

    def before_dt(self, state: State) -> None:
        """Before this rank's eq. 3.9 maxima are taken."""

    def combine_dt(self, report):
        """This rank's DtReport -> the run's (the same on every rank)."""
        return report

    def before_shift(self, state: State) -> None:
        """Before the particle shift reads the neighbours' corrected state."""

    def before_step(self, step: int) -> None:
        """At the start of step `step` (test fault hooks)."""

    def after_step(self, step: int) -> None:
        """After step `step` (and its clock update)."""

    def stop_requested(self, flag) -> int:
        """The signal that asks this run to stop after the current step (0: none); collective under MPI."""
        return flag.signum

    def after_check(self, diagnostics: dict, dt: float) -> None:
        """After a stability check passed."""

    # -------------------------------------------------------------------------------- views of the run
    def particle_counts(self, state: State, table) -> dict[str, int]:
        ph = state.phase.numpy()[: state.n]
        return {name: int(np.sum(ph == k)) for k, name in enumerate(table.names)}

    def owned_host(self, state: State) -> dict[str, np.ndarray] | None:
        """The particles to snapshot on this process (None: another rank writes)."""
        return state.host()

    def compact(self) -> None:
        """Leave only owned particles in the state (before a last-good swap or a gather)."""

    def recorders(self, model: Model, run_dir: Path) -> Recorders:
        return Recorders(model, run_dir)

    @contextlib.contextmanager
    def timed(self, name: str) -> Iterator[None]:
        """A wall-clock section of the run booked as a pass (MPI: recorders' collectives); nothing here."""
        yield

    def shift_stats(self, shifter) -> dict[str, float]:
        return shifter.pop_stats()

    def run_info(self, solver) -> dict:
        """run.json entries at the start of a run."""
        return {"devices": [str(solver.device)], "ranks": 1, "particles": solver.particle_counts(),
                "n_particles": int(solver.state.n)}

    def decomposition_info(self) -> dict:
        """run.json entries that describe how the particles are split (none for one process)."""
        return {}

    def failure_info(self, e: BaseException) -> dict:
        """run.json entries of a failed run."""
        return {"error": f"{type(e).__name__}: {e}"}

    def final_info(self, solver, info) -> None:
        """run.json entries at the end of a run (after the driver's)."""
        info.update(time_per_pass=dict(solver.timer.total))

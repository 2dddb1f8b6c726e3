"""The slab strategy: a Solver (solver.py) on one rank of a slab decomposition.

Layout: between steps a rank holds only the particles it owns, at [0, n_own) of the State arrays ("compact").
The neighbour search appends read-only halo copies of the partners' particles within `halo_width` of this slab,
then sorts owned + halo together by (cell, id); a `ghost` flag, permuted with the particles, tells them apart
("expanded"). The serial step (stepper.py) runs unchanged; this strategy fills its hooks:

  neighbours    halo build (every travelling State field) + (cell, id) sort (halos.py)
  evaluate      halo refresh (model.fields.refresh) when a predictor ran since the last evaluation, then the serial
                evaluation (kernels/evaluate.py). Halo values that a pass computes and a later pass reads from
                neighbours (tau, yield flags, ...) are made exact in one of two ways (config.py, SCOURHPC_HALO_MODE):
                  exchange  2h halos; the stress outputs are copied from their owners between the stress and
                            rates passes (the evaluation's after("stress") hook)
                  deep      halos k x 2h deep for the k neighbour passes of an evaluation: each pass eats 2h of
                            exactness, so the halo values the slab's particles read are exact without any
                            exchange inside the evaluation (chosen automatically for passes we do not know);
                            the wall-velocity pass reads around mirror points, so the halo also adds the largest
                            wall-mirror offset along the slab axis
  overlap       (SCOURHPC_HALO_OVERLAP=on) the corrector's refresh is posted non-blocking and the evaluation runs
                on the whole rank while it travels (overlap.py): the band within reach of the slab faces is then
                evaluated again, on its own sub-problem state and cells, with the arrived halos; bit for bit the
                run without overlap. Not overlapped: the halo build (the sort needs every halo), the exchange
                mode's mid-evaluation stress exchange, the refresh before shifting.
  shifting      (when the plan shifts particles) halos refreshed before the shift and 2 x 2h deep at least
  dt            halo accelerations zeroed before the maxima, then the global MIN over ranks (with the stop signal
                and the non-finite flag in the same collective)
  after a step  migration (owners by coordinate; halos dropped) and every N steps a rebalance (migration.py)
  checks        the serial monitor with collective reductions (monitor.py): non-finite values, domain exits
                (open-side outflow removed and counted, closed sides a failure), density band, energy growth
  outputs       recorders summed by owners (recorders.py), snapshots gathered to rank 0, rank 0 writes

Halos are integrated with the rest (cheaper than masking every kernel) but never read afterwards: they are
overwritten by the refresh and dropped at migration. Halo particle order is fixed for the step, so refreshes
send the same particles and the receiver scatters them into the slots the sort gave them.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np
import warp as wp

from scourhpc.build import Particles
from scourhpc.kernels.evaluate import evaluate
from scourhpc.lifecycle import STOP
from scourhpc.parallel import decomp
from scourhpc.parallel.buffers import Buffers
from scourhpc.parallel.comm import Comm, RemoteFailure, Unresponsive
from scourhpc.parallel.config import ParallelConfig
from scourhpc.parallel.halos import Halos
from scourhpc.parallel.kernels import zero_ghost_float, zero_ghost_vec3
from scourhpc.parallel.migration import Migration
from scourhpc.parallel.monitor import ParallelMonitor
from scourhpc.parallel.overlap import OverlapBand
from scourhpc.parallel.state import ParallelState, SlabCellList, subset
from scourhpc.scene import AXES, Scene, SceneError
from scourhpc.stepper import DtReport
from scourhpc.strategy import Serial

KNOWN_PASSES = {"stress", "rates"}  # the pipeline whose halo refresh points the exchange mode knows
DT_LIMITS = ("force", "sound", "viscous")
SHIFT_DEPTH = 2  # the shifting pass: concentration, then its gradient, both over neighbours


class Slab(Halos, Migration, OverlapBand, Serial):
    device_steps = False  # every step needs the global dt and a migration: no chunk runs without the host

    def __init__(self, comm: Comm, config: ParallelConfig | None = None):
        self.comm = comm
        self.cfg = config or ParallelConfig.from_env()
        self.rank, self.size = comm.rank, comm.size
        self.root = comm.rank == 0

    # ------------------------------------------------------------------------------------- built once
    def local_particles(self, scene: Scene, model, particles: Particles) -> Particles:
        """Communication-free: every rank builds (or reads) the whole particle set and keeps its slab, so a
        setup error on one rank cannot leave the others blocked."""
        self.scene, self.model, self.device = scene, model, model.device
        self.axis = self.cfg.slab_axis(scene)
        R = self.comm.size
        x = particles.position[:, self.axis]
        if self.cfg.init == "uniform" or particles.n == 0:
            cuts = np.linspace(scene.domain_min[self.axis], scene.domain_max[self.axis], R + 1)[1:-1]
        else:
            cuts = decomp.quantile_cuts(x, R)
        self._set_cuts(cuts)
        self.period = model.period_x if self.axis == 0 else 0.0
        self.extent = (float(scene.domain_min[self.axis]), float(scene.domain_max[self.axis]))
        self.halo_mode, self.halo_depth = self._halo_plan()
        self.mirror_reach = self._mirror_reach(particles)
        self.width = self.cfg.halo_width(scene, self.halo_depth) + self.mirror_reach
        self.skin = self.cfg.halo_skin * scene.h
        self.buf = Buffers(self.device)
        self._stale = False  # a predictor ran since the halos were last filled
        self._stop_all = 0
        self.global_counts = {name: int(np.sum(particles.phase == k)) for k, name in enumerate(model.table.names)}
        self.n_global = int(particles.n)
        self._expanded = False
        self.send_counts = np.zeros(R, np.int64)
        self.recv_counts = np.zeros(R, np.int64)
        self.halo_sum = 0.0  # halo particles summed over builds, for the mean in run.json
        self.halo_builds = 0
        self.balance_log: list[dict] = []
        self.skin_warnings = 0
        self._compute_mark = 0.0
        self.initial_imbalance = decomp.imbalance(np.bincount(decomp.owners(x, self.cuts), minlength=R))
        self.overlap = {"migrate_compact_s": 0.0, "migrate_wait_s": 0.0}
        self.halo_overlap, self.overlap_note = self._overlap_plan(particles)
        self.band_sum = self.band_sub_sum = 0.0  # band and sub-problem sizes summed over windows, for run.json
        self.band_windows = 0
        return subset(particles, decomp.owners(x, self.cuts) == self.comm.rank)

    def make_state(self, model, particles: Particles) -> ParallelState:
        return ParallelState(model, particles, capacity=int(1.3 * particles.n) + 64)

    def make_cells(self, model, state, particles: Particles) -> SlabCellList:
        id_bits = max(1, int(particles.id.max()).bit_length()) if particles.n else 1
        return SlabCellList(state.capacity, model.grid_shape, model.device, id_bits, arena=state)

    def make_monitor(self, solver, particles: Particles) -> ParallelMonitor:
        return ParallelMonitor(solver, self, particles)  # the serial checks, decided together by every rank

    def bind(self, solver) -> None:
        self.solver, self.state, self.cells, self.timer = solver, solver.state, solver.cells, solver.timer

    def _halo_plan(self) -> tuple[str, int]:
        """(mode, depth): every non-empty kernel of the plan's Passes is a neighbour pass of one evaluation.
        The exchange mode knows where to refresh halos between the stress and rates passes only; with any
        other pass, halos are made deep enough to compute every pass's halo values locally and exactly."""
        present = sorted(k for k, v in vars(self.model.passes).items() if v is not None)
        mode = self.cfg.halo_mode
        if mode == "auto":
            mode = "exchange" if set(present) <= KNOWN_PASSES else "deep"
        elif mode == "exchange" and not set(present) <= KNOWN_PASSES:
            raise SceneError(f"SCOURHPC_HALO_MODE=exchange: the plan has passes "
                             f"{sorted(set(present) - KNOWN_PASSES)} whose halo outputs the exchange mode does "
                             "not know; use deep or auto")
        depth = 1 if mode == "exchange" else len(present)
        if self.model.plan.shifting:
            depth = max(depth, SHIFT_DEPTH)
        return mode, depth

    def _mirror_reach(self, particles: Particles) -> float:
        """Extra halo depth for the wall-velocity pass: it reads 2h around a wall's mirror point, which lies up to
        the largest mirror offset along the slab axis (walls facing the axis: end walls, obstacle faces) beyond
        the wall, so a deep halo of 2h per pass alone would cut those reads short."""
        if not self.model.passes.mirror_passes or particles.mirror is None or not len(particles.mirror):
            return 0.0
        return float(np.max(np.abs(particles.mirror[:, self.axis]), initial=0.0))

    def _overlap_plan(self, particles: Particles) -> tuple[bool, str]:
        """Whether the corrector's refresh overlaps its evaluation, and why not where it does not."""
        self._widths: tuple[float, float] | None = None  # (band, sub-problem) depths, per set of cuts
        if not self.cfg.halo_overlap:
            return False, "off (SCOURHPC_HALO_OVERLAP)"
        if self.comm.size == 1:
            return False, "off: one rank, no halos"
        if self.halo_mode == "exchange" and self.model.passes.stress is not None:
            # the band's evaluation would need the stress outputs exchanged in the middle of it
            return False, "off: the exchange mode refreshes halos between the passes of an evaluation"
        present = [k for k, v in vars(self.model.passes).items() if v is not None]
        self._chain = (len(present), self.model.passes.mirror_passes)  # neighbour passes; a wall-mirror pass among them
        m = particles.mirror
        self._mirror_global = float(np.max(np.abs(m[:, self.axis]), initial=0.0)) if m is not None and len(m) else 0.0
        return True, "on"

    # ------------------------------------------------------------------------------------------- helpers
    def _set_cuts(self, cuts: np.ndarray) -> None:
        self.cuts = np.asarray(cuts, dtype=np.float64)
        self._widths = None
        self._cuts_dev = wp.array(self.cuts if self.cuts.size else np.zeros(1), dtype=wp.float64, device=self.device)

    @contextmanager
    def _wall(self, name: str, sync: bool = True) -> Iterator[None]:
        """Wall-clock section for work that mixes host, device and MPI; on CUDA the device is drained first so
        earlier kernels are not billed here. sync=False: host-only work that device work overlaps (MPI waits
        while kernels run), so nothing is drained."""
        sync = sync and self.buf.cuda
        if sync:
            wp.synchronize_device(self.device)
        t0 = time.perf_counter()
        try:
            yield
        finally:
            if sync:
                wp.synchronize_device(self.device)
            self.timer.total[name] += time.perf_counter() - t0

    timed = _wall  # the driver's recorder sections

    # ---------------------------------------------------------------------------------- inside a step
    def evaluate(self, model, state, cells, timer, decide_yield: bool) -> None:
        if self._stale:  # the corrector evaluation: halos must carry the owners' half-step state
            if self.halo_overlap and int(self.recv_counts.sum()):
                self._overlapped_evaluate(decide_yield)
                return
            self._refresh()
        exchange = self.halo_mode == "exchange" and model.passes.stress is not None
        evaluate(model, state, cells, timer, decide_yield, after=self._after_pass if exchange else None)
        self._stale = True  # the serial step integrates after every evaluation

    def before_dt(self, state) -> None:
        """Halo accelerations (and viscosities) zeroed: the maxima are the owners' alone."""
        st = state
        if self._expanded and int(self.recv_counts.sum()):
            wp.launch(zero_ghost_vec3, st.n, inputs=[st.ghost], outputs=[st.acc], device=self.device)
            nu = getattr(st, "nu_dt", None)
            if isinstance(nu, wp.array) and nu.shape[0] == st.capacity:
                wp.launch(zero_ghost_float, st.n, inputs=[st.ghost], outputs=[nu], device=self.device)

    def combine_dt(self, r: DtReport) -> DtReport:
        """The MIN over ranks. Every limit falls with the maximum it is computed from, so the min of the ranks'
        dt is the dt of the global maxima, the 1-rank value bit for bit."""
        code = DT_LIMITS.index(r.limit) if r.limit in DT_LIMITS else len(DT_LIMITS)
        with self._wall("allreduce"):
            # (dt, limit, non-finite flag, stop signal) of every rank: one collective for all four; a stop signal
            # that reached any rank (mpiexec may forward it to rank 0 only) stops every rank after this step
            both = self.comm.allgather([r.dt, code, float(r.bad), float(STOP.signum)])
        self._stop_all = int(both[:, 3].max())
        k = int(np.argmin(both[:, 0]))
        c = int(both[k, 1])
        return DtReport(float(both[k, 0]), DT_LIMITS[c] if c < len(DT_LIMITS) else "other", bool(np.any(both[:, 2])))

    def before_shift(self, state) -> None:
        self._refresh()  # the shift reads the neighbours' corrected state

    def before_step(self, step: int) -> None:
        c = self.cfg
        if c.fault_rank is not None and c.fault_rank == self.comm.rank and c.fault_step == step:
            raise RuntimeError(f"fault injected on rank {c.fault_rank} at step {c.fault_step} "
                               "(SCOURHPC_FAULT_RANK/SCOURHPC_FAULT_STEP)")

    def after_step(self, step: int) -> None:
        """Migration, and every N steps a rebalance."""
        self._stale = False
        self.migrate()
        every = self.cfg.balance_every
        if every and self.comm.size > 1 and step % every == 0:
            self.balance()

    def stop_requested(self, flag) -> int:
        """The stop signal as every rank saw it in this step's dt collective: the same answer on every rank."""
        return self._stop_all

    def after_check(self, d: dict, dt: float) -> None:
        if d["max_speed"] * dt > self.skin:
            # the halo skin no longer covers a step's relative motion: neighbours near slab faces may be missed
            if self.skin_warnings == 0 and self.root:
                import sys

                print(f"scourhpc: warning: u_max dt = {d['max_speed'] * dt:.3g} m exceeds the halo skin "
                      f"{self.skin:.3g} m; raise SCOURHPC_HALO_SKIN", file=sys.stderr)
            self.skin_warnings += 1

    # -------------------------------------------------------------------------------- views of the run
    def particle_counts(self, state, table) -> dict[str, int]:
        ph = state.phase.numpy()[: state.n][state.ghost.numpy()[: state.n] == 0]
        loc = np.bincount(ph, minlength=table.n).astype(np.float64)
        tot = self.comm.allreduce(loc, "sum")
        return {name: int(tot[k]) for k, name in enumerate(table.names)}

    def owned_host(self, state) -> dict[str, np.ndarray] | None:
        """Gathered to rank 0, sorted by id (so any rank count gives the same snapshot); None elsewhere."""
        with self._wall("snapshot"):
            parts = self.comm.gather_obj(state.owned_host(), root=0)
            if parts is None:
                return None
            h = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
            order = np.argsort(h["id"], kind="stable")
            return {k: v[order] for k, v in h.items()}

    def compact(self) -> None:
        if self._expanded:
            self.migrate()  # drops the halos

    def recorders(self, model, run_dir):
        from scourhpc.parallel.recorders import ParallelRecorders

        return ParallelRecorders(model, run_dir, self)

    def shift_stats(self, shifter) -> dict[str, float]:
        return shifter.pop_stats(self.comm.allreduce)

    def run_info(self, solver) -> dict:
        return {"devices": [str(d) for d in self.comm.allgather_obj(str(self.device))], "ranks": self.comm.size,
                "particles": dict(self.global_counts), "n_particles": self.n_global}

    def decomposition_info(self) -> dict:
        counts0 = [int(v) for v in self.comm.allgather(float(self.state.n)).ravel()]
        return {"decomposition": {
            "axis": AXES[self.axis], "init": self.cfg.init, "cuts_initial": self.cuts.tolist(),
            "halo_width": self.width, "halo_mirror_reach": self.mirror_reach, "halo_mode": self.halo_mode,
            "halo_depth": self.halo_depth, "halo_overlap": self.overlap_note, "balance_every": self.cfg.balance_every,
            "balance_by": self.cfg.balance_by, "particles_per_rank_initial": counts0,
            "imbalance_initial": self.initial_imbalance}}

    def failure_info(self, e: BaseException) -> dict:
        rank, msg = (e.rank, e.message) if isinstance(e, RemoteFailure) else (0, f"{type(e).__name__}: {e}")
        if isinstance(e, Unresponsive) and e.ranks:
            rank = e.ranks[0]  # the (first) rank that stopped answering, not rank 0 which found it
        return {"error": msg, "failed_rank": rank}

    def final_info(self, solver, info) -> None:
        """Per pass the slowest rank's time (the critical path), the decomposition at the end, per-rank details."""
        per_rank = self.comm.allgather_obj({
            "time_per_pass": dict(self.timer.total), "mpi_wait_s": self.comm.wait_time, "n_own": int(self.state.n),
            "overlap": dict(self.overlap), "mean_halo": self.halo_sum / max(self.halo_builds, 1),
            "mean_band": self.band_sum / max(self.band_windows, 1),
            "mean_band_subproblem": self.band_sub_sum / max(self.band_windows, 1),
            "band_widths": None if not self.halo_overlap else self._widths})
        passes = sorted({k for r in per_rank for k in r["time_per_pass"]})
        counts1 = [r["n_own"] for r in per_rank]
        info.update(time_per_pass={k: max(r["time_per_pass"].get(k, 0.0) for r in per_rank) for k in passes})
        info.data["decomposition"].update(
            cuts_final=self.cuts.tolist(), particles_per_rank_final=counts1,
            imbalance_final=decomp.imbalance(counts1), halo_particles_per_rank=[r["mean_halo"] for r in per_rank],
            skin_warnings=self.skin_warnings)
        info.update(balance=self.balance_log, ranks_detail=per_rank)


def parallel_solver(scene: Scene, device: str, comm: Comm, particles: Particles | None = None,
                    config: ParallelConfig | None = None):
    """A Solver on this rank of `comm` (every rank passes the whole particle set, or none to build it)."""
    from scourhpc.solver import Solver

    return Solver(scene, device, particles=particles, strategy=Slab(comm, config))

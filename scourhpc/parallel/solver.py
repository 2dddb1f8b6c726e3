"""The solver on one rank of a slab decomposition.

Layout: between steps a rank holds only the particles it owns, at [0, n_own) of the State arrays ("compact").
`neighbours()` appends read-only halo copies of the partners' particles within `halo_width` of this slab, then
sorts owned + halo together by (cell, id); a `ghost` flag, permuted with the particles, tells them apart
("expanded"). The serial step runs unchanged on top of a few overrides, so new kernel arguments in solver.py
need no copy here:

  neighbours()  halo build (every State field but posd) + (cell, id) sort
  rates()       halo refresh (the same fields) when a predictor ran since the last evaluation, then the serial
                rates(). Halo values that a pass computes and a later pass reads from neighbours (tau, yield
                flags, ...) are made exact in one of two ways (config.py, SCOURHPC_HALO_MODE):
                  exchange  2h halos; the stress outputs are copied from their owners between the stress and
                            rates passes (a timer hook: the one point between those launches)
                  deep      halos k x 2h deep for the k neighbour passes of an evaluation: each pass eats 2h of
                            exactness, so the halo values the slab's particles read are exact without any
                            exchange inside the evaluation (chosen automatically for passes we do not know);
                            the wall-velocity pass reads around mirror points, so the halo also adds the largest
                            wall-mirror offset along the slab axis
  overlap       (SCOURHPC_HALO_OVERLAP=on) the corrector's refresh is posted non-blocking and the evaluation runs
                on the whole rank while it travels (on CUDA the host waits in MPI while the device computes):
                exact for every particle no stale halo value reaches through the chain of neighbour passes
                (2h per pass, plus, for the wall-velocity pass, how far wall mirror points shift toward the
                faces). The band within that reach + skin of the slab faces, and the halos, are then evaluated
                again on a sub-problem holding the band and everything its results depend on, copied before the
                evaluation ran (later passes overwrite fields earlier ones read) and updated with the arrived
                halos; the band's results replace the stale ones (_band_widths). The sub-problem is the full
                (cell, id) order restricted, so its sums run in the same order: bit for bit the run without
                overlap. Not overlapped: the halo build (the sort needs every halo), the exchange mode's
                mid-evaluation stress exchange, the refresh before shifting (its two passes, same cost/benefit).
  shifting      (when the plan shifts particles) halos refreshed after the corrector and 2 x 2h deep at least
  compute_dt()  halo accelerations zeroed, the serial dt, then the global MIN over ranks
  step()        the serial step, then migration (owners by coordinate; halos dropped) and every N steps a
                rebalance (new cuts + migration)
  check_stable() the serial monitor with collective reductions (monitor.py): non-finite values, domain exits
                (open-side outflow removed and counted, closed sides a failure), density band, energy growth

Halos are integrated with the rest (cheaper than masking every kernel) but never read afterwards: they are
overwritten by the refresh and dropped at migration. Halo particle order is fixed for the step, so refreshes
send the same particles and the receiver scatters them into the slots the sort gave them.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import warp as wp

from scourhpc.build import Particles, build_particles
from scourhpc.io import Progress, RunInfo, latest_snapshot, versions, write_snapshot
from scourhpc.kernels.neighbours import CellList, gather
from scourhpc.lifecycle import STOP, signal_name, stop_signals, utc_now
from scourhpc.model import State
from scourhpc.parallel import decomp
from scourhpc.parallel.buffers import Buffers
from scourhpc.parallel.comm import Comm, RemoteFailure, Unresponsive
from scourhpc.parallel.config import ParallelConfig
from scourhpc.parallel.kernels import (
    compact_index,
    flag_total,
    invert,
    near_slab,
    scatter,
    sort_keys,
    starts_from_keys,
    zero_ghost_float,
    zero_ghost_vec3,
)
from scourhpc.parallel.migration import TAG_BASE, Migration
from scourhpc.parallel.monitor import ParallelMonitor
from scourhpc.parallel.overlap import OverlapBand
from scourhpc.phases import build_table
from scourhpc.plan import plan_flags
from scourhpc.scene import AXES, Scene, SceneError
from scourhpc.solver import PassTimer, Solver, Unstable, _resume_meta, _schedule

KNOWN_PASSES = {"stress", "rates"}  # the pipeline whose halo refresh points the exchange mode knows
DT_LIMITS = ("force", "sound", "viscous", "output time")
SHIFT_DEPTH = 2  # the shifting pass: concentration, then its gradient, both over neighbours


class ParallelState(State):
    """State plus a `ghost` flag (0 owned, 1 halo) that travels with every permutation."""

    FIELDS = (*State.FIELDS, "ghost")

    def _alloc(self, cap: int) -> None:
        self.ghost = wp.zeros(cap, dtype=wp.int32, device=self.device)  # before super(): spare[] copies dtypes
        super()._alloc(cap)

    def load(self, p: Particles) -> None:
        super().load(p)
        self.ghost.zero_()

    def reserve(self, need: int) -> None:
        """Grow the arrays keeping the first n particles (halos and incoming migrants append)."""
        if need <= self.capacity:
            return
        keep = {f: getattr(self, f) for f in self.fields}
        self.capacity = int(need * 1.25) + 64
        self._alloc(self.capacity)
        for f, old in keep.items():
            if self.n:
                wp.copy(getattr(self, f), old, count=self.n)

    def owned_host(self) -> dict[str, np.ndarray]:
        h = self.host()
        keep = self.ghost.numpy()[: self.n] == 0
        return {k: v[keep] for k, v in h.items()}


class SlabCellList(CellList):
    """Cell sort on 64-bit keys (cell << id_bits | id): cell order with the particle id as tie-break."""

    def __init__(self, capacity: int, grid_shape: tuple[int, int, int], device, id_bits: int):
        self.id_bits = id_bits
        super().__init__(capacity, grid_shape, device)
        self.key_bits = id_bits + max(1, int(self.ncells).bit_length())
        if self.key_bits > 63:
            raise RuntimeError(f"sort keys need {self.key_bits} bits (> 63): too many cells or particle ids")

    def reserve(self, n: int) -> None:
        if n <= self.capacity:
            return
        self.capacity = max(n, int(self.capacity * 1.25))
        self.keys = wp.zeros(2 * self.capacity, dtype=wp.int64, device=self.device)
        self.order = wp.zeros(2 * self.capacity, dtype=wp.int32, device=self.device)

    def sort(self, pos: wp.array, ids: wp.array, n: int, grid) -> wp.array:  # type: ignore[override]
        self.reserve(n)
        if n:
            wp.launch(sort_keys, n, inputs=[pos, ids, grid, self.id_bits], outputs=[self.keys, self.order],
                      device=self.device)
            wp.utils.radix_sort_pairs(self.keys, self.order, n, 0, self.key_bits)
        wp.launch(starts_from_keys, self.ncells + 1, inputs=[self.keys, n, self.id_bits], outputs=[self.starts],
                  device=self.device)
        return self.order


class HookedTimer(PassTimer):
    """PassTimer that runs a callback when a named pass is about to start: the only point between the serial
    rates()'s stress and rates launches where the halo exchange can go without copying those launches."""

    def __init__(self, device: str):
        super().__init__(device)
        self.before: dict[str, Callable[[], None]] = {}

    def __call__(self, name: str):
        hook = self.before.get(name)
        if hook is not None:
            hook()
        return super().__call__(name)


def subset(p: Particles, mask: np.ndarray) -> Particles:
    """The particles where `mask` holds, every per-particle field of the dataclass kept (wall mirrors, ...)."""
    return dataclasses.replace(p, **{f.name: getattr(p, f.name)[mask] for f in dataclasses.fields(p)
                                     if isinstance(getattr(p, f.name), np.ndarray)})


class ParallelSolver(Migration, OverlapBand, Solver):
    def __init__(self, scene: Scene, device: str, comm: Comm, particles: Particles | None = None,
                 config: ParallelConfig | None = None):
        """Communication-free: every rank builds (or reads) the whole particle set and keeps its slab, so a
        setup error on one rank cannot leave the others blocked."""
        self.comm = comm
        self.cfg = config or ParallelConfig.from_env()
        if particles is None:
            particles = build_particles(scene, build_table(scene))
        self.axis = self.cfg.slab_axis(scene)
        R = comm.size
        x = particles.position[:, self.axis]
        if self.cfg.init == "uniform" or particles.n == 0:
            cuts = np.linspace(scene.domain_min[self.axis], scene.domain_max[self.axis], R + 1)[1:-1]
        else:
            cuts = decomp.quantile_cuts(x, R)
        self._set_cuts(cuts)
        mine = decomp.owners(x, self.cuts) == comm.rank
        super().__init__(scene, device, particles=subset(particles, mine))
        self._set_cuts(self.cuts)  # again, now that the device is known
        self.monitor = ParallelMonitor(self, particles)  # the serial checks, decided together by every rank
        self.period = self.model.period_x if self.axis == 0 else 0.0
        self.extent = (float(scene.domain_min[self.axis]), float(scene.domain_max[self.axis]))
        self.halo_mode, self.halo_depth = self._halo_plan()
        self.mirror_reach = self._mirror_reach(particles)
        self.width = self.cfg.halo_width(scene, self.halo_depth) + self.mirror_reach
        self.skin = self.cfg.halo_skin * scene.h
        self.state = ParallelState(self.model, self.particles, capacity=int(1.3 * self.particles.n) + 64)
        id_bits = max(1, int(particles.id.max()).bit_length()) if particles.n else 1
        self.cells = SlabCellList(self.state.capacity, self.model.grid_shape, device, id_bits)
        self.buf = Buffers(device)
        self.timer = HookedTimer(device)
        if self.halo_mode == "exchange" and self.model.passes.stress is not None:
            self.timer.before["rates"] = self._after_stress
        if getattr(self, "shifter", None) is not None:
            self.timer.before["shifting"] = self._refresh  # the shift reads the neighbours' corrected state
        self._stale = False  # a predictor ran since the halos were last filled
        self.global_counts = {name: int(np.sum(particles.phase == k)) for k, name in enumerate(self.model.table.names)}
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
        if getattr(self, "shifter", None) is not None:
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
        self._widths: tuple[float, float] | None = None  # (band, sub-problem) depths, per set of cuts
        return True, "on"

    # ------------------------------------------------------------------------------------------- helpers
    @property
    def root(self) -> bool:
        return self.comm.rank == 0

    def _set_cuts(self, cuts: np.ndarray) -> None:
        self.cuts = np.asarray(cuts, dtype=np.float64)
        self._widths = None
        device = getattr(self, "device", None)
        if device is not None:
            self._cuts_dev = wp.array(self.cuts if self.cuts.size else np.zeros(1), dtype=wp.float64, device=device)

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

    def _inject_test_fault(self) -> None:
        c = self.cfg
        if c.fault_rank is not None and c.fault_rank == self.comm.rank and c.fault_step == self.step_count:
            raise RuntimeError(f"fault injected on rank {c.fault_rank} at step {c.fault_step} "
                               "(SCOURHPC_FAULT_RANK/SCOURHPC_FAULT_STEP)")

    # ------------------------------------------------------------------------------------------- halos
    def _select_halo(self) -> np.ndarray:
        """Send lists (indices into the compact arrays, grouped by destination rank); returns counts per rank."""
        st, R, me = self.state, self.comm.size, self.comm.rank
        n = st.n
        counts = np.zeros(R, np.int64)
        partners = decomp.halo_partners(self.cuts, me, self.width, self.period, self.extent)
        self._send_idx = self.buf.scratch("send_idx", wp.int32, 1)
        if n == 0 or not partners:
            return counts
        tot = self.buf.scratch("halo_tot", wp.int32, len(partners))
        flags = []
        for k, d in enumerate(partners):
            lo, hi = decomp.slab_extent(self.cuts, d, self.period, self.extent[0])
            f = self.buf.scratch(f"hflag{k}", wp.int32, n)
            s = self.buf.scratch(f"hscan{k}", wp.int32, n)
            wp.launch(near_slab, n, inputs=[st.posd, self.axis, lo, hi, self.width, self.period], outputs=[f],
                      device=self.device)
            wp.utils.array_scan(f[:n], s[:n], inclusive=False)
            wp.launch(flag_total, 1, inputs=[f, s, n, k], outputs=[tot], device=self.device)
            flags.append((f, s))
        cnt = tot.numpy()[: len(partners)].astype(np.int64)
        off = np.r_[0, np.cumsum(cnt)]
        self._send_idx = self.buf.scratch("send_idx", wp.int32, int(off[-1]))
        for k, (f, s) in enumerate(flags):
            if cnt[k]:
                wp.launch(compact_index, n, inputs=[f, s, int(off[k])], outputs=[self._send_idx], device=self.device)
        counts[partners] = cnt
        return counts

    def _transfer(self, fields: tuple[str, ...], index: wp.array,
                  deliver: Callable[[str, wp.array, int], None]) -> None:
        """Send `fields` of the particles `index` (grouped by destination per send_counts) and hand what
        arrives (grouped by source per recv_counts) to `deliver(field, device_array, n)`."""
        pending = self._transfer_start(fields, index)
        if pending is not None:
            self._transfer_finish(pending, deliver)

    def _transfer_start(self, fields: tuple[str, ...], index: wp.array) -> tuple | None:
        """Pack and post (non-blocking); None when this rank neither sends nor receives."""
        st, R = self.state, self.comm.size
        sc, rc = self.send_counts, self.recv_counts
        ns, nr = int(sc.sum()), int(rc.sum())
        if ns == 0 and nr == 0:
            return None
        so, ro = np.r_[0, np.cumsum(sc)], np.r_[0, np.cumsum(rc)]
        with self._wall("halo_pack"):
            for f in fields:
                arr = getattr(st, f)
                b = self.buf.get("s:" + f, arr.dtype, ns)
                if ns:
                    wp.launch(gather, ns, inputs=[arr, index], outputs=[b.dev], device=self.device)
                    b.to_host(ns)
            self.buf.sync()
        with self._wall("halo_transfer", sync=False):
            sends, recvs = [], []
            for t, f in enumerate(fields):
                dtype = getattr(st, f).dtype
                sv = self.buf.get("s:" + f, dtype, ns).view(ns)
                rv = self.buf.get("r:" + f, dtype, nr).view(nr)
                sends += [(d, TAG_BASE + t, sv[so[d]:so[d + 1]]) for d in range(R) if sc[d]]
                recvs += [(s, TAG_BASE + t, rv[ro[s]:ro[s + 1]]) for s in range(R) if rc[s]]
            reqs = self.comm.post(sends, recvs)
        return fields, reqs, nr

    def _transfer_finish(self, pending: tuple, deliver: Callable[[str, wp.array, int], None],
                         overlapped: bool = False) -> None:
        """Wait for the posted messages, then unpack. overlapped: device work was queued since the post, so the
        wait drains nothing and the unpack is timed on the device, behind that work."""
        fields, reqs, nr = pending
        st = self.state
        with self._wall("halo_transfer", sync=False):
            self.comm.wait(reqs)
        with (self.timer("halo_unpack") if overlapped else self._wall("halo_unpack")):
            for f in fields:
                b = self.buf.get("r:" + f, getattr(st, f).dtype, nr)
                b.to_device(nr)
                if nr:
                    deliver(f, b.dev, nr)

    def _append(self, f: str, src: wp.array, n: int) -> None:
        wp.copy(getattr(self.state, f), src, dest_offset=self.state.n, count=n)

    def _scatter(self, f: str, src: wp.array, n: int) -> None:
        wp.launch(scatter, n, inputs=[src, self._halo_slot], outputs=[getattr(self.state, f)], device=self.device)

    def neighbours(self) -> None:
        """Halo build + (cell, id) sort; a no-op while the halos are current (recorders and the next step
        share one build, where the serial solver sorts twice)."""
        if self._expanded:
            return
        st = self.state
        n_own = st.n
        with self._wall("halo_pack"):
            self.send_counts = self._select_halo()
        with self._wall("halo_transfer"):
            self.recv_counts = self.comm.alltoall(self.send_counts)
        nr = int(self.recv_counts.sum())
        st.reserve(n_own + nr)
        self._transfer(tuple(f for f in st.fields if f not in ("posd", "ghost")), self._send_idx, self._append)
        self._stale = False
        if nr:
            st.ghost[n_own : n_own + nr].fill_(1)
        st.n = n_own + nr
        self.halo_sum += nr
        self.halo_builds += 1
        with self.timer("neighbours"):
            order = self.cells.sort(st.pos, st.id, st.n, self.model.grid)
            st.permute(order)
            # where the sort put the particles we send, and the halo copies we receive
            ns = int(self.send_counts.sum())
            slot = self.buf.scratch("slot", wp.int32, st.n)
            if st.n:
                wp.launch(invert, st.n, inputs=[order], outputs=[slot], device=self.device)
            self._send_sorted = self.buf.scratch("send_sorted", wp.int32, ns)
            if ns:
                wp.launch(gather, ns, inputs=[slot, self._send_idx], outputs=[self._send_sorted], device=self.device)
            self._halo_slot = self.buf.scratch("halo_slot", wp.int32, nr)
            if nr:
                wp.copy(self._halo_slot, slot, src_offset=n_own, count=nr)
        self._expanded = True

    # ------------------------------------------------------------------------------------- evaluations
    def _after_stress(self) -> None:
        """Halo copies of what the stress pass wrote: the rates pass reads tau (and yield flags) of neighbours,
        and halo values computed here would miss the neighbours beyond the halo."""
        # stress-pass outputs that a later pass reads of neighbours, as the plan's effects declare them
        self._transfer(self.model.fields.post_stress, self._send_sorted, self._scatter)

    def _refresh(self) -> None:
        """Halo copies of what the step changed in the owners' state (model.fields.refresh; the halo build sent
        the rest)."""
        self._transfer(self._refresh_fields, self._send_sorted, self._scatter)

    @property
    def _refresh_fields(self) -> tuple[str, ...]:
        """What a step changes before neighbours read it again, as the plan's effects declare it: positions and
        densities, velocities and pressures, the yield flags, the predictor's accelerations (read by the
        corrector's yield decision) and the plugs' path lengths (relaxed each evaluation)."""
        return self.model.fields.refresh

    def rates(self) -> None:
        if self._stale:  # the corrector evaluation: halos must carry the owners' half-step state
            if self.halo_overlap and int(self.recv_counts.sum()):
                self._overlapped_rates()
                return
            self._refresh()
        super().rates()
        self._stale = True  # the serial step integrates after every evaluation

    def compute_dt(self, t_cap: float = math.inf) -> float:
        """The serial dt with halo accelerations (and viscosities) zeroed, then the MIN over ranks. Every limit
        falls with the maximum it is computed from, so the min of the ranks' dt is the dt of the global maxima,
        the 1-rank value bit for bit."""
        st = self.state
        if self._expanded and int(self.recv_counts.sum()):
            wp.launch(zero_ghost_vec3, st.n, inputs=[st.ghost], outputs=[st.acc], device=self.device)
            nu = getattr(st, "nu_dt", None)
            if isinstance(nu, wp.array) and nu.shape[0] == st.capacity:
                wp.launch(zero_ghost_float, st.n, inputs=[st.ghost], outputs=[nu], device=self.device)
        self.collective_checks = True
        dt = super().compute_dt(t_cap)
        code = DT_LIMITS.index(self.dt_limit) if self.dt_limit in DT_LIMITS else len(DT_LIMITS)
        with self._wall("allreduce"):
            # (dt, limit, non-finite flag, stop signal) of every rank: one collective for all four; a stop signal
            # that reached any rank (mpiexec may forward it to rank 0 only) stops every rank after this step
            both = self.comm.allgather([dt, code, float(self.bad_state), float(STOP.signum)])
        self._stop_all = int(both[:, 3].max())
        if np.any(both[:, 2] > 0):
            self.monitor.check(final=True)  # collective: every rank gets here and raises the same non_finite
        k = int(np.argmin(both[:, 0]))
        c = int(both[k, 1])
        self.dt_limit = DT_LIMITS[c] if c < len(DT_LIMITS) else "other"
        dt = float(both[k, 0])
        self.monitor.check_dt(dt, self.dt_limit)  # the same global dt on every rank: a collective decision
        return dt

    def step(self, t_cap: float = math.inf) -> float:
        """The serial step on owned + halo particles, then migration and, every N steps, a rebalance."""
        self._inject_test_fault()
        dt = super().step(t_cap)
        self._stale = False
        self.migrate()
        every = self.cfg.balance_every
        if every and self.comm.size > 1 and self.step_count % every == 0:
            self.balance()
        return dt

    def stop_requested(self, flag) -> int:
        """The stop signal as every rank saw it in this step's dt collective: the same answer on every rank."""
        return getattr(self, "_stop_all", 0)

    # ------------------------------------------------------------------------------------- global views
    def check_stable(self, final: bool = False) -> dict[str, float]:
        """The serial monitor's checks, collective (parallel/monitor.py): non-finite values, domain exits (open
        sides: removal and counting; closed sides: left_domain), density band, energy growth; then the last good
        state (the compact, owned particles) is kept for --resume. Every rank raises the same Unstable."""
        d = self.monitor.check(final=final)
        if d["max_speed"] * self.dt > self.skin:
            # the halo skin no longer covers a step's relative motion: neighbours near slab faces may be missed
            if self.skin_warnings == 0 and self.root:
                print(f"scourhpc: warning: u_max dt = {d['max_speed'] * self.dt:.3g} m exceeds the halo skin "
                      f"{self.skin:.3g} m; raise SCOURHPC_HALO_SKIN", file=sys.stderr)
            self.skin_warnings += 1
        return d

    def particle_counts(self) -> dict[str, int]:
        ph = self.state.phase.numpy()[: self.state.n][self.state.ghost.numpy()[: self.state.n] == 0]
        loc = np.bincount(ph, minlength=self.model.table.n).astype(np.float64)
        tot = self.comm.allreduce(loc, "sum")
        return {name: int(tot[k]) for k, name in enumerate(self.model.table.names)}

    def _mass_by_phase(self) -> dict[str, float]:
        t = self.model.table
        c = self.particle_counts()
        return {name: float(c[name] * t.mass[k]) for k, name in enumerate(t.names)}

    def write_snapshot(self, run_dir: Path) -> str | None:
        """Gathered to rank 0 and written as one file (sorted by id, so any rank count gives the same file)."""
        with self._wall("snapshot"):
            parts = self.comm.gather_obj(self.state.owned_host(), root=0)
            if parts is None:
                return None
            h = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
            order = np.argsort(h["id"], kind="stable")
            h = {k: v[order] for k, v in h.items()}
            return write_snapshot(run_dir, step=self.step_count, time=self.time, dx=self.scene.dx, h=self.scene.h,
                                  phase_names=self.model.table.names, fields=h)

    # -------------------------------------------------------------------------------------------- a run
    def run(self, run_dir: str | Path, end_time: float | None = None, progress: bool = True,  # type: ignore[override]
            monitor_every: int = 20, meta: dict | None = None, resume: dict | None = None) -> dict:
        """The serial loop, made collective: every rank takes the same decisions (same t, same global dt),
        rank 0 alone writes files. A stop signal on any rank stops all after the same step (stop_requested)."""
        with stop_signals() as flag:
            return self._run_parallel(Path(run_dir), end_time, progress, meta or {}, resume, flag)

    def _run_parallel(self, run_dir: Path, end_time: float | None, progress: bool,  # noqa: C901
                      meta: dict, resume: dict | None, flag) -> dict:
        from scourhpc.parallel.recorders import ParallelRecorders

        s, comm = self.scene, self.comm
        run_dir = Path(run_dir)
        if self.root:
            run_dir.mkdir(parents=True, exist_ok=True)
        end = s.end_time if end_time is None else end_time
        devices = [str(d) for d in comm.allgather_obj(str(self.device))]
        counts0 = [int(v) for v in comm.allgather(float(self.state.n)).ravel()]
        info = RunInfo(run_dir, {
            "scene": s.raw, "scene_name": s.name, "versions": versions(), "devices": devices,
            "ranks": comm.size, "particles": dict(self.global_counts), "n_particles": self.n_global,
            "effects": [{"name": e.name, "reason": e.reason} for e in self.model.effects],
            "plan": plan_flags(self.model.plan), "dx": s.dx, "h": s.h, "c0": dict(zip(self.model.table.names,
                                                                                       self.model.table.c0.tolist())),
            "status": "running", "end_time": end, **meta, **_resume_meta(resume, self),
            "decomposition": {"axis": AXES[self.axis], "init": self.cfg.init, "cuts_initial": self.cuts.tolist(),
                              "halo_width": self.width, "halo_mirror_reach": self.mirror_reach,
                              "halo_mode": self.halo_mode,
                              "halo_depth": self.halo_depth, "halo_overlap": self.overlap_note,
                              "balance_every": self.cfg.balance_every,
                              "balance_by": self.cfg.balance_by, "particles_per_rank_initial": counts0,
                              "imbalance_initial": self.initial_imbalance}})
        self.info = info
        write = info.write if self.root else (lambda: None)
        write()
        rec = ParallelRecorders(self.model, run_dir, self)
        sched = _schedule(s, end, self.time, rec, resume, run_dir, root=self.root)
        shift_log: list[dict] = []
        bar = Progress(end, enabled=progress and self.root, log_interval_s=s.output.log_interval)
        wall0 = time.perf_counter()
        status, diag, stop = "completed", None, 0
        self._stop_all = 0
        mass0 = self._mass_by_phase()

        def record(final: bool = False) -> None:
            t = self.time
            if sched.due("gauge", t, final):
                with self._wall("record"):
                    rec.sample_gauges(t, self.state, self.cells.starts)
            walls = sched.wall_due(t, final)
            if walls is not None:
                with self._wall("record"):
                    rec.sample_walls(t, walls, self.state, self.cells.starts)
            if sched.profile_due(t):
                with self._wall("record"):
                    rec.sample_profiles(t, self.state, self.cells.starts)
            if sched.due("snapshot", t, final):
                self.write_snapshot(run_dir)
                rec.flush()
                if getattr(self, "shifter", None) is not None:  # collective: all ranks record at the same times
                    shift_log.append({"time": t, "step": self.step_count,
                                      **self.shifter.pop_stats(self.comm.allreduce)})
                info.update(steps=self.step_count, simulated_time=t, wall_time=time.perf_counter() - wall0,
                            time_per_pass=dict(self.timer.total), shifting=shift_log or None)
                write()

        try:
            self.neighbours()
            record()
            self.monitor.save_good()  # the initial state is the first good one
            while self.time < end * (1 - 1e-12):
                nxt = sched.next_time()
                self.step(t_cap=max(nxt - self.time, 0.0) if nxt > self.time else math.inf)
                if self.step_count % s.stability.check_every == 0:
                    self.check_stable()
                if sched.reached(self.time):
                    self.neighbours()
                    record()
                bar.update(self.time, self.dt, self.step_count)
                stop = self.stop_requested(flag)
                if stop:
                    status = "interrupted"
                    break
            else:
                self.check_stable(final=True)
        except Unstable as e:
            if not getattr(e, "collective", False):
                # raised by one rank alone (a serial check inside the step): the others are blocked in MPI, so
                # it ends the job like any failure (exit 1, run.json failed with the diagnostic's message)
                if self.root:
                    info.update(status="failed", steps=self.step_count, simulated_time=self.time,
                                wall_time=time.perf_counter() - wall0, error=f"Unstable: {e}", failed_rank=0,
                                diagnostic=e.diagnostic)
                    info.write()
                raise RuntimeError(f"unstable on rank {self.comm.rank}: {e}") from e
            status, diag = "unstable", e.diagnostic
            if self._expanded:
                self.migrate()  # drop halos before any collective gather
            snap = self.monitor.write_last_good(run_dir)  # collective: every rank swaps in its saved arrays
            if self.root:
                diag["last_good_snapshot"] = snap
        except BaseException as e:
            if self.root:
                rank, msg = (e.rank, e.message) if isinstance(e, RemoteFailure) else (0, f"{type(e).__name__}: {e}")
                if isinstance(e, Unresponsive) and e.ranks:
                    rank = e.ranks[0]  # the (first) rank that stopped answering, not rank 0 which found it
                info.update(status="failed", steps=self.step_count, simulated_time=self.time,
                            wall_time=time.perf_counter() - wall0, error=msg, failed_rank=rank,
                            finished_utc=utc_now())
                info.write()
                bar.close("failed")
            raise
        finally:
            self.timer.resolve()
        if status == "completed":
            self.neighbours()
            record(final=True)
        elif status == "interrupted":  # after a step: compact (migrated), every rank here (serial solver's note)
            snap = self.write_snapshot(run_dir) if sched.last["snapshot"] != self.time else None
            if self.root:
                info.update(interrupted={"signal": signal_name(stop), "utc": flag.utc or utc_now(),
                                         "step": self.step_count, "simulated_time": self.time,
                                         "snapshot": snap or latest_snapshot(run_dir)})
        rec.flush()
        mass1 = self._mass_by_phase()
        wall = time.perf_counter() - wall0
        final_diag = self.diagnostics() if diag is None else None
        per_rank = comm.allgather_obj({"time_per_pass": dict(self.timer.total), "mpi_wait_s": comm.wait_time,
                                       "n_own": int(self.state.n), "overlap": dict(self.overlap),
                                       "mean_halo": self.halo_sum / max(self.halo_builds, 1),
                                       "mean_band": self.band_sum / max(self.band_windows, 1),
                                       "mean_band_subproblem": self.band_sub_sum / max(self.band_windows, 1),
                                       "band_widths": None if not self.halo_overlap else self._widths})
        passes = sorted({k for r in per_rank for k in r["time_per_pass"]})
        tmax = {k: max(r["time_per_pass"].get(k, 0.0) for r in per_rank) for k in passes}
        counts1 = [r["n_own"] for r in per_rank]
        info.update(status=status, steps=self.step_count, simulated_time=self.time, wall_time=wall,
                    time_per_pass=tmax, mass_initial=mass0, mass_final=mass1, outflow=dict(self.monitor.removed),
                    outflow_mass=dict(self.monitor.removed_mass), diagnostics=final_diag,
                    particle_steps_per_second=self.n_global * (self.step_count - info.data["start_step"])
                    / max(wall, 1e-9), finished_utc=utc_now())
        info.data["decomposition"].update(
            cuts_final=self.cuts.tolist(), particles_per_rank_final=counts1,
            imbalance_final=decomp.imbalance(counts1), halo_particles_per_rank=[r["mean_halo"] for r in per_rank],
            skin_warnings=self.skin_warnings)
        info.update(balance=self.balance_log, ranks_detail=per_rank)
        if diag is not None:
            info.update(diagnostic=diag)
        write()
        bar.close(status)
        return dict(info.data)

"""Particle migration between slabs and load balancing (moving the cuts): a mixin of Slab (parallel/slab.py), which
owns the state, buffers, communicator and cuts these methods read."""

from __future__ import annotations

import math
import time

import numpy as np
import warp as wp

from scourhpc.kernels.neighbours import gather
from scourhpc.parallel import decomp
from scourhpc.parallel.kernels import classify, compact_index, fill_holes, scan_flags
from scourhpc.parallel.pack import pack, unpack

TAG_BASE = 100  # MPI tags: TAG_BASE + the field's index
COMPUTE_PASSES = ("neighbours", "stress", "rates", "dt", "integrate")


class Migration:
    """Slab's migration and rebalance."""

    def migrate(self) -> None:
        """Drop halos and send every owned particle whose coordinate left the slab to the owner of its new
        coordinate (any rank, so a particle may jump several slabs); the arrays end compact."""
        st, R, me = self.state, self.comm.size, self.comm.rank
        if R == 1:  # no halos, one owner: nothing to drop or send (10 % of a 250 k-particle GPU step)
            self._expanded = False
            return
        fields = tuple(f for f in st.fields if f != "ghost")
        n = st.n
        with self._wall("migrate"):
            stay = self.buf.scratch("stay", wp.int32, n)
            leave = self.buf.scratch("leave", wp.int32, n)
            dest = self.buf.scratch("dest", wp.int32, n)
            n_stay = n_leave = 0
            if n:
                wp.launch(classify, n, inputs=[st.posd, st.ghost, self._cuts_dev, len(self.cuts), self.axis, me],
                          outputs=[stay, leave, dest], device=self.device)
                sscan, lscan, n_stay, n_leave = scan_flags(self.buf, ("stay_scan", "leave_scan"), (stay, leave), n,
                                                           self.device)
            # leavers to the host as rows of every field (parallel/pack.py), grouped by destination: one message
            # per partner
            counts = np.zeros(R, np.int64)
            layout = self._layout("migrate", [getattr(st, f) for f in fields])
            w = layout.width
            rows = np.zeros(0, np.int32)
            if n_leave:
                lidx = self.buf.scratch("leave_idx", wp.int32, n_leave)
                wp.launch(compact_index, n, inputs=[leave, lscan, 0], outputs=[lidx], device=self.device)
                bd = self.buf.get("m:dest", wp.int32, n_leave)
                wp.launch(gather, n_leave, inputs=[dest, lidx], outputs=[bd.dev], device=self.device)
                bd.to_host(n_leave)
                b = self.buf.get("m:rows", wp.int32, n_leave * w)
                pack(layout, lidx, n_leave, b.dev, self.device)
                b.to_host(n_leave * w)
                self.buf.sync()
                d_h = bd.view(n_leave)
                order = np.argsort(d_h, kind="stable")
                counts = np.bincount(d_h, minlength=R).astype(np.int64)
                rows = b.view(n_leave * w).reshape(n_leave, w)[order].ravel()
            incoming = self.comm.alltoall(counts)
            n_in = int(incoming.sum())
            so, ro = np.r_[0, np.cumsum(counts)] * w, np.r_[0, np.cumsum(incoming)] * w
            rv = self.buf.get("i:rows", wp.int32, n_in * w).view(n_in * w)
            reqs = self.comm.post([(d, TAG_BASE, rows[so[d]:so[d + 1]]) for d in range(R) if counts[d]],
                                  [(s, TAG_BASE, rv[ro[s]:ro[s + 1]]) for s in range(R) if incoming[s]])
            # while the migrants travel: the stayers into slots [0, n_stay) on the device (one host read: the holes)
            t0 = time.perf_counter()
            if n_stay < n:
                self._fill_holes(stay, sscan, n, n_stay)
            if self.buf.cuda:
                wp.synchronize_device(self.device)
            t1 = time.perf_counter()
            self.comm.wait(reqs)
            self.overlap["migrate_compact_s"] += t1 - t0
            self.overlap["migrate_wait_s"] += time.perf_counter() - t1
            st.n = n_stay
            st.reserve(n_stay + n_in)
            b = self.buf.get("i:rows", wp.int32, n_in * w)
            b.to_device(n_in * w)
            # after reserve: the arrays may have moved
            unpack(self._layout("arrive", [getattr(st, f) for f in fields]), b.dev, n_in, self.device, first=n_stay)
            if n_in:
                st.ghost[n_stay : n_stay + n_in].zero_()
            st.n = n_stay + n_in
        self._expanded = False

    def _fill_holes(self, stay: wp.array, sscan: wp.array, n: int, n_stay: int) -> None:
        """The stayers into slots [0, n_stay), every field at once: the stayers past n_stay fill the holes below it
        (leavers, halo copies), one row each, so the work is the holes' count, not n. The order changes; the next
        cell sort restores it (its keys break ties by particle id, so the result is the same whatever the order)."""
        if n_stay == 0:
            return
        st = self.state
        holes = self.buf.scratch("holes", wp.int32, n - n_stay)
        movers = self.buf.scratch("movers", wp.int32, n - n_stay)
        count = self.buf.scratch("holes:n", wp.int32, 1)
        wp.launch(fill_holes, n, inputs=[stay, sscan, n_stay], outputs=[holes, movers, count], device=self.device)
        m = int(count.numpy()[0])
        if m:
            layout = self._layout("compact", [getattr(st, f) for f in st.fields])
            rows = self.buf.scratch("compact_rows", wp.int32, m * layout.width)
            pack(layout, movers, m, rows, self.device)
            unpack(layout, rows, m, self.device, slot=holes)

    # ------------------------------------------------------------------------------------ load balancing
    def _compute_time(self) -> float:
        self.timer.resolve()
        return sum(v for k, v in self.timer.total.items() if k in COMPUTE_PASSES or k.startswith("band_"))

    def balance(self) -> dict:
        """Move the cuts so the measured load evens out. Load = particle count, or (balance_by = time) the
        compute time since the last rebalance, spread over the rank's particles as a per-particle cost. A
        global histogram along the slab axis (bins of dx/2, so lattice columns are not split) gives the cuts;
        the migration then moves the particles, across as many slabs as needed."""
        st, R = self.state, self.comm.size
        with self._wall("balance"):
            if self._expanded:
                self.migrate()
            n = st.n
            t = self._compute_time()
            window = t - self._compute_mark
            self._compute_mark = t
            by_time = self.cfg.balance_by == "time"
            load = window if by_time else float(n)
            loads = self.comm.allgather(load).ravel()
            counts0 = self.comm.allgather(float(n)).ravel()
            x = st.posd.numpy()[:n, self.axis] if n else np.zeros(0)
            lo = float(self.comm.allreduce(x.min() if n else math.inf, "min")[0])
            hi = float(self.comm.allreduce(x.max() if n else -math.inf, "max")[0])
            if not hi > lo:
                hi = lo + self.scene.dx
            bins = int(np.clip(math.ceil((hi - lo) / (0.5 * self.scene.dx)) + 1, 64, 1 << 18))
            edges = np.linspace(lo, hi + 1e-9 * max(1.0, abs(hi)), bins + 1)
            w = (window / n if n else 0.0) if by_time else 1.0
            hist = np.histogram(x, bins=edges)[0].astype(np.float64) * w
            hist = self.comm.allreduce(hist, "sum")
            cuts = decomp.histogram_cuts(edges, hist, R)
            share = np.diff(np.r_[0.0, np.interp(cuts, edges, np.r_[0.0, np.cumsum(hist)]), hist.sum()])
            self._set_cuts(cuts)
            self.migrate()
            counts1 = self.comm.allgather(float(st.n)).ravel()
        ev = {"step": self.solver.step_count, "time": self.solver.time, "by": self.cfg.balance_by,
              "imbalance_before": decomp.imbalance(loads), "imbalance_after": decomp.imbalance(share),
              "count_imbalance_before": decomp.imbalance(counts0), "count_imbalance_after": decomp.imbalance(counts1),
              "particles_before": counts0.astype(int).tolist(), "particles_after": counts1.astype(int).tolist(),
              "cuts": self.cuts.tolist()}
        self.balance_log.append(ev)
        return ev

"""Halos of a slab: the read-only copies of the partner ranks' particles within `width` of this slab, built
with the (cell, id) sort of each step and refreshed in place (parallel/slab.py's docstring). A mixin of Slab, which
owns the state, cells, buffers, communicator, cuts and timer these methods read."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import warp as wp

from scourhpc.kernels.neighbours import gather
from scourhpc.parallel import decomp
from scourhpc.parallel.kernels import compact_index, flag_total, invert, near_slab
from scourhpc.parallel.migration import TAG_BASE
from scourhpc.parallel.pack import Layout, pack, unpack


class Halos:
    """Slab's halo build, transfers and refreshes."""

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
                  deliver: Callable[[tuple[str, ...], wp.array, int], None]) -> None:
        """Send `fields` of the particles `index` (grouped by destination per send_counts) and hand what
        arrives (grouped by source per recv_counts) to `deliver(fields, rows, n)`: n rows of words on the device,
        one per particle, laid out as parallel/pack.py packs `fields`."""
        pending = self._transfer_start(fields, index)
        if pending is not None:
            self._transfer_finish(pending, deliver)

    def _transfer_start(self, fields: tuple[str, ...], index: wp.array) -> tuple | None:
        """Pack every field into one row buffer (one launch, one device-host copy) and post one message per
        partner (non-blocking); None when this rank neither sends nor receives."""
        st, R = self.state, self.comm.size
        sc, rc = self.send_counts, self.recv_counts
        ns, nr = int(sc.sum()), int(rc.sum())
        if ns == 0 and nr == 0 or not fields:
            return None
        layout = self._layout("send", [getattr(st, f) for f in fields])
        w = layout.width
        so, ro = np.r_[0, np.cumsum(sc)] * w, np.r_[0, np.cumsum(rc)] * w
        with self._wall("halo_pack"):
            b = self.buf.get("s:rows", wp.int32, ns * w)
            pack(layout, index, ns, b.dev, self.device)
            b.to_host(ns * w)
            self.buf.sync()
        with self._wall("halo_transfer", sync=False):
            sv = b.view(ns * w)
            rv = self.buf.get("r:rows", wp.int32, nr * w).view(nr * w)
            reqs = self.comm.post([(d, TAG_BASE, sv[so[d]:so[d + 1]]) for d in range(R) if sc[d]],
                                  [(s, TAG_BASE, rv[ro[s]:ro[s + 1]]) for s in range(R) if rc[s]])
        return fields, reqs, nr, w

    def _transfer_finish(self, pending: tuple, deliver: Callable[[tuple[str, ...], wp.array, int], None],
                         overlapped: bool = False) -> None:
        """Wait for the posted messages, then unpack. overlapped: device work was queued since the post, so the
        wait drains nothing and the unpack is timed on the device, behind that work."""
        fields, reqs, nr, w = pending
        with self._wall("halo_transfer", sync=False):
            self.comm.wait(reqs)
        with (self.timer("halo_unpack") if overlapped else self._wall("halo_unpack")):
            b = self.buf.get("r:rows", wp.int32, nr * w)
            b.to_device(nr * w)
            if nr:
                deliver(fields, b.dev, nr)

    def _layout(self, name: str, arrays: list[wp.array]) -> Layout:
        layouts = self.__dict__.setdefault("_layouts", {})
        if name not in layouts:
            layouts[name] = Layout(self.device)
        return layouts[name].bind(arrays)

    def _append(self, fields: tuple[str, ...], rows: wp.array, n: int) -> None:
        unpack(self._layout("append", [getattr(self.state, f) for f in fields]), rows, n, self.device,
               first=self.state.n)

    def _scatter(self, fields: tuple[str, ...], rows: wp.array, n: int) -> None:
        unpack(self._layout("scatter", [getattr(self.state, f) for f in fields]), rows, n, self.device,
               slot=self._halo_slot)

    def neighbours(self, state, cells, timer) -> None:
        """Halo build + (cell, id) sort; a no-op while the halos are current (recorders and the next step
        share one build, where the serial solver sorts twice). `state`, `cells`: this rank's (Slab.bind)."""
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
        # posd too: the predictor takes the halos' half step from it (it leaves posd at the step start,
        # kernels/integrate.py), and the overlapped corrector evaluates on those stale halo positions
        self._transfer(tuple(f for f in st.fields if f != "ghost"), self._send_idx, self._append)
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
    def _after_pass(self, name: str) -> None:
        """The exchange mode's hook inside an evaluation (kernels/evaluate.py `after`): after the stress pass,
        halo copies of its outputs."""
        if name == "stress":
            self._after_stress()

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

"""The corrector's halo refresh overlapped with its evaluation (SCOURHPC_HALO_OVERLAP=on; parallel/slab.py's
docstring, "overlap"): the whole rank is evaluated on stale halos while the refresh travels, then the band near the
slab faces that a stale value can reach is evaluated again, exactly, on a sub-problem, and its results replace the
stale ones. A mixin of Slab (parallel/slab.py): it reads the rank's state, cells, buffers, cuts and timer, and evaluates
the band by passing its sub-problem's own state and cells to the evaluation."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import warp as wp

from scourhpc.kernels.evaluate import evaluate
from scourhpc.kernels.neighbours import gather
from scourhpc.model import State
from scourhpc.parallel import decomp
from scourhpc.parallel.kernels import (
    band_flags,
    band_index,
    band_starts,
    mirror_reach,
    scan_flags,
    scatter_pairs,
)
from scourhpc.parallel.pack import unpack

# per-particle fields no evaluation reads or writes (the integrator's, the sort's, the decomposition's): left out
# of the band's copy
NOT_EVALUATED = ("posd", "posd0", "rhod", "rhod0", "vel0", "id", "ghost")


class BandState:
    """State-like view of the band's sub-problem: every per-particle State field gathered at the band's indices
    (`arrays`), the absent effects' placeholders shared; the serial evaluation runs on it unchanged."""

    def __init__(self, full: State, n: int, arrays: dict[str, wp.array]):
        for k, v in vars(full).items():
            if isinstance(v, wp.array):
                setattr(self, k, v)
        for k, v in arrays.items():
            setattr(self, k, v)
        self.n = self.capacity = n
        self.model, self.device = full.model, full.device


class OverlapBand:
    """Slab's overlapped corrector evaluation."""

    def _overlapped_evaluate(self, decide_yield: bool) -> None:
        """The corrector's evaluation with its halo refresh in flight (module docstring, "overlap")."""
        band = self._band_gather()
        pending = self._transfer_start(self._refresh_fields, self._send_sorted)
        evaluate(self.model, self.state, self.cells, self.timer, decide_yield)  # stale halos: exact outside the band
        self._stale = True
        arrays, hslot = band["arrays"], band["hslot"]

        def deliver(fields: tuple[str, ...], rows: wp.array, n: int) -> None:  # arrived halo values into the band
            unpack(self._layout("band", [arrays[f] for f in fields]), rows, n, self.device, slot=hslot)

        if pending is not None:
            self._transfer_finish(pending, deliver, overlapped=True)
        self._band_evaluate(band, decide_yield)

    def _band_widths(self) -> tuple[float, float]:
        """(d_band, d_sub): depths into the slab, from its nearer face, of the band whose results a stale halo
        value can reach and of the sub-problem that evaluates the band exactly.

        Each neighbour pass carries a value 2h. The wall-velocity pass reads around the wall's mirror point, not
        the wall: a mirror offset toward a face makes a deeper wall read stale halos (toward: the band grows by
        the largest such shift among mirror points within 2h + skin of a face); one away from the faces makes a
        wall near the sub-problem's inner edge read beyond it (away: the sub-problem grows by the largest such
        shift among the walls the band depends on). Walls never move, so this is worked out once per set of
        cuts (two small reductions); halos are in the band whatever their position."""
        if self._widths is None:
            st, n = self.state, self.state.n
            h2, skin = 2.0 * self.scene.h, self.skin
            k, wall = self._chain
            toward = away = 0.0
            if wall and n:
                lo, hi = decomp.slab_extent(self.cuts, self.comm.rank, self.period, self.extent[0])
                out = self.buf.scratch("mirror_reach", float, 2)

                def reduce(zone: float) -> np.ndarray:
                    out.zero_()
                    wp.launch(mirror_reach, n, inputs=[st.posd, st.ghost, st.mirror, self.axis, lo, hi, h2 + skin,
                                                       zone], outputs=[out], device=self.device)
                    return out.numpy()[:2].astype(np.float64)

                toward = float(reduce(0.0)[0])
                away = float(reduce(k * h2 + toward + skin + (k - 1) * h2)[1])  # walls within 2(k-1)h of the band
            d_band = k * h2 + toward + skin  # halos may have come `skin` into the slab since they were chosen
            d_sub = d_band + k * h2 + away + skin
            if wall:  # halo walls whose mirror points into the slab read up to 2h beyond it
                d_sub = max(d_sub, self._mirror_global + h2 + 2.0 * skin)
            self._widths = (d_band, d_sub)
        return self._widths

    def _band_gather(self) -> dict:
        """Select the band (redone) and its sub-problem, and copy every per-particle field of the sub-problem
        before the evaluation overwrites any."""
        st, n = self.state, self.state.n
        with self._wall("halo_band"):
            d_band, d_sub = self._band_widths()
            lo, hi = decomp.slab_extent(self.cuts, self.comm.rank, self.period, self.extent[0])
            fb, fs = self.buf.scratch("band_fb", wp.int32, n), self.buf.scratch("band_fs", wp.int32, n)
            wp.launch(band_flags, n, inputs=[st.pos, float(self.model.origin[self.axis]), st.ghost, self.axis, lo, hi,
                                             d_band, d_sub], outputs=[fb, fs],
                      device=self.device)
            sb, ss, n_b, n_s = scan_flags(self.buf, ("band_sb", "band_ss"), (fb, fs), n, self.device)
            s_idx = self.buf.scratch("band_s_idx", wp.int32, n_s)
            b_full = self.buf.scratch("band_b_full", wp.int32, n_b)
            b_sub = self.buf.scratch("band_b_sub", wp.int32, n_b)
            wp.launch(band_index, n, inputs=[fs, ss, fb, sb], outputs=[s_idx, b_full, b_sub], device=self.device)
            nr = int(self.recv_counts.sum())
            hslot = self.buf.scratch("band_hslot", wp.int32, nr)  # each arriving halo's slot in the sub-problem
            wp.launch(gather, nr, inputs=[ss, self._halo_slot], outputs=[hslot], device=self.device)
            arrays = {}
            for k, v in vars(st).items():
                if isinstance(v, wp.array) and v.shape[0] == st.capacity and k not in NOT_EVALUATED:
                    a = arrays[k] = self.buf.scratch("band:" + k, v.dtype, n_s)
                    wp.launch(gather, n_s, inputs=[v, s_idx], outputs=[a], device=self.device)
        self.band_sum += n_b
        self.band_sub_sum += n_s
        self.band_windows += 1
        return {"n_b": n_b, "n_s": n_s, "flag_s": fs, "scan_s": ss, "b_full": b_full, "b_sub": b_sub,
                "hslot": hslot, "arrays": arrays}

    def _band_evaluate(self, band: dict, decide_yield: bool) -> None:
        """The serial evaluation on the band's sub-problem; its results replace the stale ones."""
        st = self.state
        with self.timer("halo_band"):
            starts = self.buf.scratch("band_starts", wp.int32, self.cells.ncells + 1)
            wp.launch(band_starts, self.cells.ncells + 1, inputs=[self.cells.starts, band["scan_s"], band["flag_s"],
                                                                  st.n], outputs=[starts], device=self.device)
        view = BandState(st, band["n_s"], band["arrays"])
        # its passes are booked as band_<pass>; no halo exchange of its own
        evaluate(self.model, view, SimpleNamespace(starts=starts), self.timer.prefixed("band_"), decide_yield)
        with self.timer("halo_band"):
            for k in band["arrays"]:
                wp.launch(scatter_pairs, band["n_b"], inputs=[getattr(view, k), band["b_sub"], band["b_full"]],
                          outputs=[getattr(st, k)], device=self.device)

"""Every field of a transfer in one buffer: particle rows of 32-bit words (row i holds particle idx[i]'s fields one
after the other), packed and unpacked by one launch each, whatever the number of fields.

Why: the halo build, the refreshes and the migration move 3-11 fields. One gather, one device-host copy and one
MPI message per field made the exchange launch- and latency-bound (11 ms/step at 2 ranks on one H100, 250 k
particles; 4 ms/step on 2 CPU ranks at 24 k, BENCHMARKS.md). Rows grouped by destination make each partner's
message one contiguous slice of the buffer. The kernels see the fields as raw words through their device pointers
(`wp.array(ptr=...)` in the kernel), so one kernel serves every plan's field list and every dtype whose size is a
multiple of 4 bytes (all State fields: float32/int32 scalars and vectors, float64 positions and densities).
"""

from __future__ import annotations

import numpy as np
import warp as wp

from scourhpc.kernels import FORWARD_ONLY

wp.set_module_options(FORWARD_ONLY)

BIG = 1 << 30  # the raw views' length: never bounds-checked in release builds, only has to be a valid int


@wp.kernel
def pack_rows(ptrs: wp.array(dtype=wp.uint64), words: wp.array(dtype=wp.int32), woff: wp.array(dtype=wp.int32),
              nf: int, width: int, idx: wp.array(dtype=wp.int32), out: wp.array(dtype=wp.int32)):
    """out[i*width + woff[k] + q] = word q of field k at particle idx[i]."""
    i = wp.tid()
    j = idx[i]
    for k in range(nf):
        w = words[k]
        src = wp.array(ptr=ptrs[k], shape=(BIG,), dtype=wp.int32)
        base = i * width + woff[k]
        for q in range(w):
            out[base + q] = src[j * w + q]


@wp.kernel
def unpack_rows(ptrs: wp.array(dtype=wp.uint64), words: wp.array(dtype=wp.int32), woff: wp.array(dtype=wp.int32),
                nf: int, width: int, rows: wp.array(dtype=wp.int32), slot: wp.array(dtype=wp.int32), use_slot: int,
                first: int):
    """Row i into particle slot[i] (use_slot) or first + i of every field."""
    i = wp.tid()
    j = first + i
    if use_slot != 0:
        j = slot[i]
    for k in range(nf):
        w = words[k]
        dst = wp.array(ptr=ptrs[k], shape=(BIG,), dtype=wp.int32)
        base = i * width + woff[k]
        for q in range(w):
            dst[j * w + q] = rows[base + q]


def word_count(a: wp.array) -> int:
    """32-bit words per element of a contiguous 1-D array."""
    size = wp.types.type_size_in_bytes(a.dtype)
    if size % 4 or a.ndim != 1 or (a.strides and a.strides[0] != size):
        raise TypeError(f"pack: {a.dtype} arrays of stride {a.strides} cannot travel as 32-bit rows")
    return size // 4


class Layout:
    """The row layout of a list of arrays (their word counts and offsets) and their pointers on the device, kept
    while the arrays keep their addresses (they move only when a State or a scratch grows)."""

    def __init__(self, device: str):
        self.device = device
        self._key: tuple | None = None
        self.width = 0
        self.n = 0

    def bind(self, arrays: list[wp.array]) -> Layout:
        key = tuple((a.ptr, str(a.dtype)) for a in arrays)
        if key != self._key:
            w = np.array([word_count(a) for a in arrays], np.int32)
            off = np.r_[0, np.cumsum(w)][:-1].astype(np.int32)
            dev = self.device
            self.ptrs = wp.array(np.array([a.ptr for a in arrays], np.uint64), dtype=wp.uint64, device=dev)
            self.words = wp.array(w if w.size else np.zeros(1, np.int32), dtype=wp.int32, device=dev)
            self.woff = wp.array(off if off.size else np.zeros(1, np.int32), dtype=wp.int32, device=dev)
            self.width, self.n = int(w.sum()), len(arrays)
            self._arrays = arrays  # the pointers stay valid while these live
            self._key = key
        return self


def pack(layout: Layout, index: wp.array, n: int, out: wp.array, device: str) -> None:
    """Rows of the particles index[:n] into out (int32, at least n * layout.width words)."""
    if n and layout.n:
        wp.launch(pack_rows, n, inputs=[layout.ptrs, layout.words, layout.woff, layout.n, layout.width, index],
                  outputs=[out], device=device)


def unpack(layout: Layout, rows: wp.array, n: int, device: str, slot: wp.array | None = None,
           first: int = 0) -> None:
    """Rows into the layout's arrays: row i to slot[i], or to first + i without a slot array."""
    if n and layout.n:
        wp.launch(unpack_rows, n, inputs=[layout.ptrs, layout.words, layout.woff, layout.n, layout.width, rows,
                                          slot if slot is not None else rows, int(slot is not None), first],
                  device=device)

"""Device kernels of the decomposition: the (cell, id) sort, halo selection, migration classes, compaction.

Why sort by (cell, id) rather than by cell alone: the interaction passes sum neighbours in array order, and
float32 sums depend on that order. With the id as tie-break, every rank's arrays are the global sorted order
restricted to the particles it holds, so each particle sees the same neighbours in the same order whatever
the number of ranks: N-rank runs reproduce the 1-rank run bit for bit.
"""

from __future__ import annotations

from typing import Any

import warp as wp

from scourhpc.kernels.neighbours import Grid, cell_coord, cell_id


@wp.kernel
def sort_keys(pos: wp.array(dtype=wp.vec4), ids: wp.array(dtype=wp.int32), g: Grid, id_bits: int,
              keys: wp.array(dtype=wp.int64), order: wp.array(dtype=wp.int32)):
    i = wp.tid()
    p = pos[i]
    c = cell_id(cell_coord(wp.vec3(p[0], p[1], p[2]), g), g)
    keys[i] = (wp.int64(c) << wp.int64(id_bits)) | wp.int64(ids[i])
    order[i] = i


@wp.kernel
def starts_from_keys(keys: wp.array(dtype=wp.int64), n: int, id_bits: int, starts: wp.array(dtype=wp.int32)):
    """starts[c] = first sorted index whose cell is >= c (lower bound of c << id_bits)."""
    c = wp.tid()
    target = wp.int64(c) << wp.int64(id_bits)
    lo = int(0)
    hi = int(n)
    while lo < hi:
        mid = (lo + hi) // 2
        if keys[mid] < target:
            lo = mid + 1
        else:
            hi = mid
    starts[c] = lo


@wp.kernel
def invert(order: wp.array(dtype=wp.int32), slot: wp.array(dtype=wp.int32)):
    """slot[old] = new for the permutation order[new] = old."""
    k = wp.tid()
    slot[order[k]] = k


@wp.func
def gap_to(x: wp.float64, lo: wp.float64, hi: wp.float64) -> wp.float64:
    return wp.max(wp.max(lo - x, x - hi), wp.float64(0.0))


@wp.kernel
def near_slab(posd: wp.array(dtype=wp.vec3d), axis: int, lo: wp.float64, hi: wp.float64, width: wp.float64,
              period: wp.float64, flag: wp.array(dtype=wp.int32)):
    """flag = 1 for particles closer than `width` to the slab [lo, hi) (over periodic images too)."""
    i = wp.tid()
    x = posd[i][axis]
    d = gap_to(x, lo, hi)
    if period > wp.float64(0.0):
        d = wp.min(d, wp.min(gap_to(x + period, lo, hi), gap_to(x - period, lo, hi)))
    f = int(0)
    if d < width:
        f = 1
    flag[i] = f


@wp.kernel
def classify(posd: wp.array(dtype=wp.vec3d), ghost: wp.array(dtype=wp.int32), cuts: wp.array(dtype=wp.float64),
             ncuts: int, axis: int, me: int, stay: wp.array(dtype=wp.int32), leave: wp.array(dtype=wp.int32),
             dest: wp.array(dtype=wp.int32)):
    """Owner of each particle (number of cuts <= x); halo copies are dropped (neither stay nor leave)."""
    i = wp.tid()
    if ghost[i] != 0:
        stay[i] = 0
        leave[i] = 0
        dest[i] = -1
        return
    x = posd[i][axis]
    lo = int(0)
    hi = int(ncuts)
    while lo < hi:
        mid = (lo + hi) // 2
        if cuts[mid] <= x:
            lo = mid + 1
        else:
            hi = mid
    dest[i] = lo
    s = int(0)
    if lo == me:
        s = 1
    stay[i] = s
    leave[i] = 1 - s


@wp.kernel
def compact_index(flag: wp.array(dtype=wp.int32), scan: wp.array(dtype=wp.int32), base: int,
                  out: wp.array(dtype=wp.int32)):
    i = wp.tid()
    if flag[i] != 0:
        out[base + scan[i]] = i


@wp.kernel
def flag_total(flag: wp.array(dtype=wp.int32), scan: wp.array(dtype=wp.int32), n: int, k: int,
               out: wp.array(dtype=wp.int32)):
    out[k] = scan[n - 1] + flag[n - 1]


@wp.kernel
def scatter(src: wp.array(dtype=Any), idx: wp.array(dtype=wp.int32), dst: wp.array(dtype=Any)):
    k = wp.tid()
    dst[idx[k]] = src[k]


@wp.kernel
def zero_ghost_vec3(ghost: wp.array(dtype=wp.int32), x: wp.array(dtype=wp.vec3)):
    """Halo accelerations are incomplete: zero them before the serial dt reduction reads them."""
    i = wp.tid()
    if ghost[i] != 0:
        x[i] = wp.vec3()


@wp.kernel
def zero_ghost_float(ghost: wp.array(dtype=wp.int32), x: wp.array(dtype=float)):
    i = wp.tid()
    if ghost[i] != 0:
        x[i] = 0.0

"""Device kernels of the decomposition: the (cell, id) sort, halo selection, migration classes, compaction.

Why sort by (cell, id) rather than by cell alone: the interaction passes sum neighbours in array order, and
float32 sums depend on that order. With the id as tie-break, every rank's arrays are the global sorted order
restricted to the particles it holds, so each particle sees the same neighbours in the same order whatever
the number of ranks: N-rank runs reproduce the 1-rank run bit for bit.
"""

from __future__ import annotations

from typing import Any

import warp as wp

from scourhpc.kernels import FORWARD_ONLY
from scourhpc.kernels.neighbours import Grid, cell_coord, cell_id

wp.set_module_options(FORWARD_ONLY)


@wp.kernel
def sort_keys(pos: wp.array(dtype=wp.vec4), ids: wp.array(dtype=wp.int32), g: Grid, id_bits: int,
              keys: wp.array(dtype=wp.int64), order: wp.array(dtype=wp.int32)):
    i = wp.tid()
    p = pos[i]
    c = cell_id(cell_coord(wp.vec3(p[0], p[1], p[2]), g), g)
    keys[i] = (wp.int64(c) << wp.int64(id_bits)) | wp.int64(ids[i])
    order[i] = i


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
def fill_holes(stay: wp.array(dtype=wp.int32), scan: wp.array(dtype=wp.int32), n_stay: int,
               holes: wp.array(dtype=wp.int32), movers: wp.array(dtype=wp.int32), count: wp.array(dtype=wp.int32)):
    """The slots below n_stay that do not stay (holes, in order) and the stayers at or past n_stay (movers, in
    order): as many of each. scan is the exclusive scan of stay; count[0] = their number."""
    i = wp.tid()
    if i < n_stay:
        if stay[i] == 0:
            holes[i - scan[i]] = i
        if i == n_stay - 1:
            count[0] = n_stay - (scan[i] + stay[i])
    elif stay[i] != 0:
        movers[scan[i] - scan[n_stay]] = i


@wp.kernel
def flag_total(flag: wp.array(dtype=wp.int32), scan: wp.array(dtype=wp.int32), n: int, k: int,
               out: wp.array(dtype=wp.int32)):
    out[k] = scan[n - 1] + flag[n - 1]


def scan_flags(buf, names: tuple[str, str], flags: tuple[wp.array, wp.array], n: int,
               device) -> tuple[wp.array, wp.array, int, int]:
    """Exclusive scans of two 0/1 flag arrays of length n > 0 (into the scratch buffers `names` of `buf`) and
    their totals, read back in one copy: the compaction indices and sizes of a two-way selection."""
    sa, sb = buf.scratch(names[0], wp.int32, n), buf.scratch(names[1], wp.int32, n)
    wp.utils.array_scan(flags[0][:n], sa[:n], inclusive=False)
    wp.utils.array_scan(flags[1][:n], sb[:n], inclusive=False)
    tot = buf.scratch(names[0] + ":tot", wp.int32, 2)
    wp.launch(flag_total, 1, inputs=[flags[0], sa, n, 0], outputs=[tot], device=device)
    wp.launch(flag_total, 1, inputs=[flags[1], sb, n, 1], outputs=[tot], device=device)
    na, nb = (int(v) for v in tot.numpy()[:2])
    return sa, sb, na, nb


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


# ------------------------------------------------------------------------ overlap: the band near the slab faces
@wp.func
def depth_in_slab(x: wp.float64, lo: wp.float64, hi: wp.float64) -> wp.float64:
    """Distance from x into the slab [lo, hi), from its nearer face (negative outside)."""
    return wp.min(x - lo, hi - x)


@wp.kernel
def band_flags(pos: wp.array(dtype=wp.vec4), origin: wp.float64, ghost: wp.array(dtype=wp.int32), axis: int,
               lo: wp.float64, hi: wp.float64, d_band: wp.float64, d_sub: wp.float64, flag_b: wp.array(dtype=wp.int32),
               flag_s: wp.array(dtype=wp.int32)):
    """flag_b: the band whose results are redone (halos, and owned particles within d_band of a face);
    flag_s: the band's sub-problem (halos, and owned particles within d_sub > d_band), a superset of flag_b.
    Depths from the positions the corrector's evaluation reads (pos, the half step, + the grid origin along the
    axis): posd holds the step start until the corrector (kernels/integrate.py)."""
    i = wp.tid()
    fb = int(1)
    fs = int(1)
    if ghost[i] == 0:
        d = depth_in_slab(wp.float64(pos[i][axis]) + origin, lo, hi)
        if d >= d_band:
            fb = 0
        if d >= d_sub:
            fs = 0
    flag_b[i] = fb
    flag_s[i] = fs


@wp.kernel
def mirror_reach(posd: wp.array(dtype=wp.vec3d), ghost: wp.array(dtype=wp.int32), mirror: wp.array(dtype=wp.vec3),
                 axis: int, lo: wp.float64, hi: wp.float64, near: wp.float64, zone: wp.float64,
                 out: wp.array(dtype=float)):
    """How far the wall mirror offsets of owned particles move the point the wall-velocity pass reads around:
    out[0] = largest shift toward the faces among mirror points within `near` of a face (walls that read stale
    halo values though they lie deeper), out[1] = largest shift away from the faces among walls within `zone`."""
    i = wp.tid()
    if ghost[i] != 0:
        return
    m = wp.float64(mirror[i][axis])
    if m == wp.float64(0.0):
        return
    x = posd[i][axis]
    d0 = depth_in_slab(x, lo, hi)
    d1 = depth_in_slab(x + m, lo, hi)
    if d1 < near:
        wp.atomic_max(out, 0, float(d0 - d1))
    if d0 < zone:
        wp.atomic_max(out, 1, float(d1 - d0))


@wp.kernel
def band_index(flag_s: wp.array(dtype=wp.int32), scan_s: wp.array(dtype=wp.int32), flag_b: wp.array(dtype=wp.int32),
               scan_b: wp.array(dtype=wp.int32), s_idx: wp.array(dtype=wp.int32), b_full: wp.array(dtype=wp.int32),
               b_sub: wp.array(dtype=wp.int32)):
    """s_idx: full index of each sub-problem slot (cell order kept); (b_full, b_sub): each redone particle's
    full index and its slot in the sub-problem."""
    i = wp.tid()
    if flag_s[i] != 0:
        k = scan_s[i]
        s_idx[k] = i
        if flag_b[i] != 0:
            m = scan_b[i]
            b_full[m] = i
            b_sub[m] = k


@wp.kernel
def band_starts(starts: wp.array(dtype=wp.int32), scan_s: wp.array(dtype=wp.int32), flag_s: wp.array(dtype=wp.int32),
                n: int, out: wp.array(dtype=wp.int32)):
    """The cell starts of the sub-problem: the number of its particles before each cell's first full index (the
    sub-problem is the full sorted order restricted to it, so its cells are the full cells restricted)."""
    c = wp.tid()
    k = starts[c]
    if k >= n:
        out[c] = scan_s[n - 1] + flag_s[n - 1]
    else:
        out[c] = scan_s[k]


@wp.kernel
def scatter_pairs(src: wp.array(dtype=Any), src_idx: wp.array(dtype=wp.int32), dst_idx: wp.array(dtype=wp.int32),
                  dst: wp.array(dtype=Any)):
    k = wp.tid()
    dst[dst_idx[k]] = src[src_idx[k]]

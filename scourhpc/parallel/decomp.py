"""Slab geometry on the host: cut points, owners, halo partners, load-balancing cuts.

Rank r owns the half-open slab [cuts[r-1], cuts[r]) along the slab axis, with cuts[-1] = -inf and
cuts[R-1] = +inf (R-1 interior cuts). Along a periodic x, positions are wrapped into the period, so the same
rule holds and ranks 0 and R-1 are neighbours across the seam.
"""

from __future__ import annotations

import numpy as np

BIG = 1.0e300


def owners(x: np.ndarray, cuts: np.ndarray) -> np.ndarray:
    """Rank owning each coordinate: the number of cuts <= x (the same rule as the device kernel)."""
    return np.searchsorted(np.asarray(cuts, float), np.asarray(x, float), side="right").astype(np.int64)


def slab_bounds(cuts: np.ndarray, r: int) -> tuple[float, float]:
    lo = -BIG if r == 0 else float(cuts[r - 1])
    hi = BIG if r == len(cuts) else float(cuts[r])
    return lo, hi


def slab_extent(cuts: np.ndarray, r: int, period: float, origin: float) -> tuple[float, float]:
    """Slab bounds for distance tests. Along a periodic axis the end slabs are finite ([origin, cut) and
    [cut, origin + period)): an infinite one would be within reach of every particle's periodic image."""
    lo, hi = slab_bounds(cuts, r)
    if period > 0.0:
        lo, hi = max(lo, origin), min(hi, origin + period)
    return lo, hi


def interval_gap(a: tuple[float, float], b: tuple[float, float], period: float) -> float:
    """Distance between two intervals, the shortest over periodic images when `period` > 0."""

    def gap(p, q):
        return max(q[0] - p[1], p[0] - q[1], 0.0)

    g = gap(a, b)
    if period > 0.0:
        g = min(g, gap(a, (b[0] + period, b[1] + period)), gap(a, (b[0] - period, b[1] - period)))
    return g


def halo_partners(cuts: np.ndarray, me: int, width: float, period: float, lo_hi: tuple[float, float]) -> list[int]:
    """Ranks whose slab lies within `width` of my slab: they may need my particles, I may need theirs. The
    relation is symmetric, so both sides agree on who talks to whom. `lo_hi` is the domain's extent along
    the axis (its lower end is the periodic origin)."""
    R = len(cuts) + 1
    mine = slab_extent(cuts, me, period, lo_hi[0])
    return [r for r in range(R)
            if r != me and interval_gap(mine, slab_extent(cuts, r, period, lo_hi[0]), period) < width]


def quantile_cuts(x: np.ndarray, nranks: int, weights: np.ndarray | None = None) -> np.ndarray:
    """Exact cuts splitting the (weighted) particles into `nranks` equal parts; each cut lies midway between
    two neighbouring coordinates so that no particle sits on a cut."""
    x = np.asarray(x, float)
    if nranks <= 1 or x.size == 0:
        return np.zeros(0) if nranks <= 1 else np.linspace(0.0, 1.0, nranks + 1)[1:-1]
    order = np.argsort(x, kind="stable")
    xs = x[order]
    w = np.ones_like(xs) if weights is None else np.asarray(weights, float)[order]
    cw = np.cumsum(w)
    cuts = []
    for k in range(1, nranks):
        i = int(np.searchsorted(cw, cw[-1] * k / nranks, side="left"))
        i = min(max(i + 1, 1), xs.size - 1)
        cuts.append(0.5 * (xs[i - 1] + xs[i]))
    return np.maximum.accumulate(np.array(cuts))


def histogram_cuts(edges: np.ndarray, hist: np.ndarray, nranks: int) -> np.ndarray:
    """Cuts at equal shares of a (global, weighted) histogram: the cumulative load is interpolated inside a
    bin, then the cut is snapped to the nearer bin edge, where the load on each side is exactly known."""
    c = np.r_[0.0, np.cumsum(hist)]
    total = c[-1]
    if nranks <= 1:
        return np.zeros(0)
    if total <= 0:
        return np.linspace(edges[0], edges[-1], nranks + 1)[1:-1]
    cuts = np.interp(total * np.arange(1, nranks) / nranks, c, edges)
    idx = np.clip(np.searchsorted(edges, cuts), 1, len(edges) - 1)
    lo, hi = edges[idx - 1], edges[idx]
    snapped = np.where(cuts - lo < hi - cuts, lo, hi)
    return np.maximum.accumulate(snapped)


def imbalance(loads: np.ndarray) -> float:
    """max / mean - 1 (0 = perfectly even)."""
    loads = np.asarray(loads, float)
    m = loads.mean() if loads.size else 0.0
    return float(loads.max() / m - 1.0) if m > 0 else 0.0

"""Cell-linked neighbour search on particles reordered by cell (x fastest), rebuilt every step.

Cells are h wide (half the support). A particle scans only the cells that its support box [x - 2h, x + 2h]
touches, and skips the rows (fixed y, z) whose footprint lies farther than 2h: about 100 h^3 of candidates in
3-D instead of the 216 h^3 of 2h cells, for a 33.5 h^3 sphere. With x-fastest cell ids each row is one
contiguous index range of the sorted arrays, so neighbours are read as coalesced runs, not hashed lookups.
Particles outside the grid are clamped into its edge cells: clamping is monotone, so no pair within 2h is
ever missed.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import warp as wp

from scourhpc.kernels import FORWARD_ONLY

wp.set_module_options(FORWARD_ONLY)


@wp.struct
class Grid:
    inv_cell: float
    cell: float
    reach: float  # kernel support 2h
    nx: int
    ny: int
    nz: int
    # periodic length along x (0 = not periodic); positions are relative to the grid origin
    period_x: float


@wp.func
def wrap_x(rel: wp.vec3d, period: wp.float64) -> wp.vec3d:
    """A position relative to the grid origin wrapped into [0, period) along a periodic x, in float64: the
    period must be the exact float64 domain length (Grid.period_x is float32: 1.9e-10 m longer at 4 mm, which
    let particles wrap to just past the domain's x+ side and fail the closed-side check)."""
    x = rel[0] - period * wp.floor(rel[0] / period)
    if x >= period:  # rel[0] = -tiny rounds to exactly the period
        x -= period
    return wp.vec3d(x, rel[1], rel[2])


@wp.func
def cell_coord(p: wp.vec3, g: Grid) -> wp.vec3i:
    cx = wp.clamp(int(wp.floor(p[0] * g.inv_cell)), 0, g.nx - 1)
    cy = wp.clamp(int(wp.floor(p[1] * g.inv_cell)), 0, g.ny - 1)
    cz = wp.clamp(int(wp.floor(p[2] * g.inv_cell)), 0, g.nz - 1)
    return wp.vec3i(cx, cy, cz)


@wp.func
def cell_id(c: wp.vec3i, g: Grid) -> int:
    return c[0] + g.nx * (c[1] + g.ny * c[2])


@wp.kernel
def cell_keys(pos: wp.array(dtype=wp.vec4), g: Grid, keys: wp.array(dtype=wp.int32),
              order: wp.array(dtype=wp.int32)):
    i = wp.tid()
    p = pos[i]
    keys[i] = cell_id(cell_coord(wp.vec3(p[0], p[1], p[2]), g), g)
    order[i] = i


@wp.kernel
def starts_ends(keys: wp.array(dtype=Any), n: int, shift: int, starts: wp.array(dtype=wp.int32)):
    """starts[c] (the first sorted index whose cell is >= c, c in [0, ncells]) for the cells up to the first
    particle's (0) and past the last one's (n); with starts_gaps, every c is written once. The cell of a sorted key
    is key >> shift (0: the key is the cell; a slab's (cell, id) keys: the id's bits)."""
    c = wp.tid()
    if n == 0:
        starts[c] = 0
        return
    if c <= int(wp.int64(keys[0]) >> wp.int64(shift)):
        starts[c] = 0
    elif c > int(wp.int64(keys[n - 1]) >> wp.int64(shift)):
        starts[c] = n


@wp.kernel
def starts_gaps(keys: wp.array(dtype=Any), shift: int, starts: wp.array(dtype=wp.int32)):
    """Sorted particle i (from 1) starts the cells after its predecessor's, up to its own: a pass over the
    particles and the cells (n + ncells writes), where a lower-bound search per cell costs ncells log n reads over
    the whole grid on every rank (2.5 ms of a 27 ms step at 12 k particles per CPU rank, dambreak2d a/100)."""
    i = wp.tid() + 1
    a = int(wp.int64(keys[i - 1]) >> wp.int64(shift))
    b = wp.min(int(wp.int64(keys[i]) >> wp.int64(shift)), starts.shape[0] - 1)
    for c in range(a + 1, b + 1):
        starts[c] = i


def fill_starts(keys: wp.array, n: int, shift: int, starts: wp.array, device) -> None:
    """starts[0 .. ncells] from the first n sorted keys (two launches)."""
    wp.launch(starts_ends, starts.shape[0], inputs=[keys, n, shift], outputs=[starts], device=device)
    if n > 1:
        wp.launch(starts_gaps, n - 1, inputs=[keys, shift], outputs=[starts], device=device)


@wp.kernel
def gather(src: wp.array(dtype=Any), order: wp.array(dtype=wp.int32), dst: wp.array(dtype=Any)):
    i = wp.tid()
    dst[i] = src[order[i]]


@wp.func
def scan_lo(p: wp.vec3, g: Grid) -> wp.vec3i:
    """Lowest cell touched by the support box of p (x unclamped along a periodic x)."""
    cx = int(wp.floor((p[0] - g.reach) * g.inv_cell))
    if g.period_x <= 0.0:
        cx = wp.clamp(cx, 0, g.nx - 1)
    cy = wp.clamp(int(wp.floor((p[1] - g.reach) * g.inv_cell)), 0, g.ny - 1)
    cz = wp.clamp(int(wp.floor((p[2] - g.reach) * g.inv_cell)), 0, g.nz - 1)
    return wp.vec3i(cx, cy, cz)


@wp.func
def scan_hi(p: wp.vec3, g: Grid) -> wp.vec3i:
    cx = int(wp.floor((p[0] + g.reach) * g.inv_cell))
    if g.period_x <= 0.0:
        cx = wp.clamp(cx, 0, g.nx - 1)
    cy = wp.clamp(int(wp.floor((p[1] + g.reach) * g.inv_cell)), 0, g.ny - 1)
    cz = wp.clamp(int(wp.floor((p[2] + g.reach) * g.inv_cell)), 0, g.nz - 1)
    return wp.vec3i(cx, cy, cz)


@wp.func
def row_gap2(p: wp.vec3, cy: int, cz: int, g: Grid) -> float:
    """Squared distance from p to the y-z footprint of row (cy, cz); edge rows extend to infinity (clamping)."""
    y0 = float(cy) * g.cell
    z0 = float(cz) * g.cell
    dy = float(0.0)
    dz = float(0.0)
    if p[1] < y0 and cy > 0:
        dy = y0 - p[1]
    if p[1] > y0 + g.cell and cy < g.ny - 1:
        dy = p[1] - y0 - g.cell
    if p[2] < z0 and cz > 0:
        dz = z0 - p[2]
    if p[2] > z0 + g.cell and cz < g.nz - 1:
        dz = p[2] - z0 - g.cell
    return dy * dy + dz * dz


@wp.func
def run_range(starts: wp.array(dtype=wp.int32), x0: int, x1: int, cy: int, cz: int, g: Grid) -> wp.vec2i:
    """Index range [begin, end) of the contiguous cells x0..x1 of row (cy, cz)."""
    base = g.nx * (cy + g.ny * cz)
    return wp.vec2i(starts[base + x0], starts[base + x1 + 1])


@wp.func
def cell_range(starts: wp.array(dtype=wp.int32), cx: int, y: int, z: int, g: Grid) -> wp.vec2i:
    """Index range of a single cell, x wrapped periodically; empty when y or z is off-grid."""
    if y < 0 or y >= g.ny or z < 0 or z >= g.nz:
        return wp.vec2i(0, 0)
    x = (cx + g.nx) % g.nx
    c = x + g.nx * (y + g.ny * z)
    return wp.vec2i(starts[c], starts[c + 1])


class CellList:
    """Device buffers for sorting one rank's particles by cell; reused every step. With `arena` (the State: its
    `sort_buffers`), the keys and the permutation live in the State's step arena instead of buffers of their own."""

    KEY = wp.int32

    def __init__(self, capacity: int, grid_shape: tuple[int, int, int], device, arena: Any = None):
        self.device = device
        self.capacity = 0
        self.arena = arena
        self.ncells = int(np.prod(grid_shape))
        self.starts = wp.zeros(self.ncells + 1, dtype=wp.int32, device=device)
        self.reserve(capacity)

    def reserve(self, n: int) -> None:
        if self.arena is not None:  # the State's capacity holds every particle it sorts
            self.keys, self.order = self.arena.sort_buffers(self.KEY)
            self.capacity = self.keys.shape[0] // 2
            return
        if n <= self.capacity:
            return
        self.capacity = max(n, int(self.capacity * 1.25))
        self.keys = wp.zeros(2 * self.capacity, dtype=self.KEY, device=self.device)
        self.order = wp.zeros(2 * self.capacity, dtype=wp.int32, device=self.device)

    def sort(self, pos: wp.array, n: int, grid: Grid) -> wp.array:
        """Sort by cell; returns the permutation (sorted slot -> old slot) and fills `starts`."""
        self.reserve(n)
        wp.launch(cell_keys, n, inputs=[pos, grid], outputs=[self.keys, self.order], device=self.device)
        wp.utils.radix_sort_pairs(self.keys, self.order, n)
        fill_starts(self.keys, n, 0, self.starts, self.device)
        return self.order

"""The one neighbour loop: every pass that sums over the particles within 2h of a point is generated here.

`neighbour_loop(pair, Ctx, Acc, periodic, row_gap)` returns a wp.func `loop(c: Ctx, acc: Acc) -> Acc` that visits
the cells of the support box of `c.xi` (kernels/neighbours.py) and calls `acc = pair(j, c, acc)` for every
candidate j, in the order of the cell-sorted arrays (so sums keep one order wherever the loop is used). `Ctx` is
a wp.struct holding the point `xi`, the cell `starts`, the `grid`, the `sim` constants and whatever else the pair
reads (i's values and the arrays); `Acc` is what the pair accumulates (a wp.struct or a value).

  periodic  (static) cells one by one with x wrapped (a periodic x); otherwise each row of cells is one index run
  row_gap   (static) skip the rows whose footprint lies beyond 2h of xi; off where a pair reads farther than 2h or
            must see every candidate of the box (the plug paths, the recorders' sums)

`context_struct(name, **fields)` makes such a struct: the fields every loop reads (`CELLS`: xi, starts, grid, sim,
and the pos and phase arrays every pair reads) and the pass's own; `cells_for(ctx)` fills the common ones.
`make_image(periodic)` gives the pair the nearest periodic image of x_i - x_j.
"""

from typing import Any

import warp as wp

from scourhpc.kernels.neighbours import Grid, cell_range, row_gap2, run_range, scan_hi, scan_lo
from scourhpc.kernels.rows import Sim

CELLS = {"xi": wp.vec3, "starts": wp.array(dtype=wp.int32), "grid": Grid, "sim": Sim,
         "pos": wp.array(dtype=wp.vec4), "phase": wp.array(dtype=wp.int32)}


def make_struct(name: str, fields: dict[str, Any]) -> Any:
    """A wp.struct with the given fields, in order."""
    return wp.struct(type(name, (), {"__annotations__": dict(fields), "__qualname__": name, "__module__": __name__}))


def context_struct(name: str, **fields: Any) -> Any:
    """A pass context: the loop's fields (CELLS), then the pass's own."""
    return make_struct(name, {**CELLS, **fields})


def cells_for(ctx: Any) -> Any:
    """wp.func cells(c, xi, starts, grid, sim, pos, phase) -> c with the loop's fields set, for contexts of type
    ctx (concrete types: Warp's module hash does not see what a generic function generates)."""

    @wp.func
    def cells(c: ctx, xi: wp.vec3, starts: wp.array(dtype=wp.int32), grid: Grid, sim: Sim,
              pos: wp.array(dtype=wp.vec4), phase: wp.array(dtype=wp.int32)) -> ctx:
        c.xi = xi
        c.starts = starts
        c.grid = grid
        c.sim = sim
        c.pos = pos
        c.phase = phase
        return c

    return cells


def chain(terms: list, ctx: Any, pair: Any, acc: Any) -> Any:
    """One wp.func (j, c, p, a) -> a applying the pair terms in order (the identity for none). Each is a closure
    variable of the next link, not a wp.static over a list index: Warp's module hash sees functions referenced
    so, but not those an index of an unrolled loop selects (the kernel of one plan was loaded for another)."""

    @wp.func
    def none(j: int, c: ctx, p: pair, a: acc) -> acc:
        return a

    f = none
    for g in terms:
        f = _then(f, g, ctx, pair, acc)
    return f


def _then(f: Any, g: Any, ctx: Any, pair: Any, acc: Any) -> Any:
    @wp.func
    def then(j: int, c: ctx, p: pair, a: acc) -> acc:
        return g(j, c, p, f(j, c, p, a))

    return then


def make_image(periodic: bool) -> Any:
    """wp.func image(xij, grid): the nearest image of xij along a periodic x (static switch), else xij."""

    @wp.func
    def image(xij: wp.vec3, grid: Grid) -> wp.vec3:
        if wp.static(periodic):
            return wp.vec3(xij[0] - grid.period_x * wp.round(xij[0] / grid.period_x), xij[1], xij[2])
        return xij

    return image


def neighbour_loop(pair: Any, ctx: Any, acc_type: Any, periodic: bool, row_gap: bool = True) -> Any:
    """wp.func loop(c: ctx, acc: acc_type) -> acc_type over the candidates j of c.xi's support box (docstring)."""

    @wp.func
    def row_near(c: ctx, cy: int, cz: int) -> bool:
        if wp.static(row_gap):
            return row_gap2(c.xi, cy, cz, c.grid) < c.sim.support2
        return True

    @wp.func
    def loop(c: ctx, acc: acc_type):
        lo = scan_lo(c.xi, c.grid)
        hi = scan_hi(c.xi, c.grid)
        for cz in range(lo[2], hi[2] + 1):
            for cy in range(lo[1], hi[1] + 1):
                if row_near(c, cy, cz):
                    if wp.static(periodic):
                        for cx in range(lo[0], hi[0] + 1):
                            rr = cell_range(c.starts, cx, cy, cz, c.grid)
                            for j in range(rr[0], rr[1]):
                                acc = wp.static(pair)(j, c, acc)
                    else:
                        rr = run_range(c.starts, lo[0], hi[0], cy, cz, c.grid)
                        for j in range(rr[0], rr[1]):
                            acc = wp.static(pair)(j, c, acc)
        return acc

    return loop

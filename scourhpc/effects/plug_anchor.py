"""Anchored plugs: un-yielded sediment joined to a wall through un-yielded sediment does not move (section 3.4.3).

Why (a departure in how plugs move, not in the criterion). The paper sets du/dt = 0 for un-yielded sediment;
here a plug moves at the Shepard mean of the sediment and walls around it (kernels/plugs.py
plug_velocity), so that a block riding on a yielded band slides with it (sediment_collapse2d). That mean is a
diffusion: the velocity of a yielded surface layer spreads down through every plug to the floor, and the whole
un-yielded bed of erodible_dambreak2d sheared at a few mm/s (5 mm/s ten rows down at dx = 0.02, BENCHMARKS.md,
"The un-yielded bed"), as did the resting heap of sediment_collapse2d at dx = 0.002 (plugs at 1-1.6 mm/s to 2 s).
A plug that is held by a wall through a chain of other plugs carries the wall's load as a solid: it takes the
mean of the walls and of the anchored plugs around it only (at rest on resting walls), and no yielded neighbour
drags it. A plug cut off from every wall by yielded sediment (a sliding block) keeps the full mean.

How. Each plug keeps a path length to the walls, relaxed once per evaluation (one Bellman-Ford sweep):
d_i = min over neighbours j within r_ij < h of (0 for a wall j, d_j for an un-yielded sediment j) + r_ij,
and d = `FLOATING` for everything else. Links shorter than h join the nearest ring only, so one yielded row
between two plug rows (2 dx apart) cuts them. A block that is cut off counts up: its smallest d grows by at
least its smallest link each sweep, so it is floating (d >= reach) within reach / dx sweeps; reach is twice the
domain diagonal, longer than any path through a connected bed. The lengths travel with the particles.
"""

from __future__ import annotations

import numpy as np
import warp as wp
from numpy.typing import ArrayLike

from scourhpc.effects.layer import Declaration, Field, Snapshot

FLOATING = 1.0e30  # path length of a particle that is not an anchored plug


@wp.func
def anchor_link(d_i: float, r: float, link: float, d_j: float, is_wall: float, is_plug: float) -> float:
    """d_i lowered by the path through neighbour j at distance r (< link = h): a wall anchors at r, an un-yielded
    sediment j at its own d_j + r; anything else leaves d_i."""
    if r >= link:
        return d_i
    if is_wall > 0.5:
        return wp.min(d_i, r)
    if is_plug > 0.5:
        return wp.min(d_i, d_j + r)
    return d_i


@wp.func
def anchored(d: float, reach: float) -> float:
    """1.0 for a plug whose path to a wall is shorter than reach, else 0.0."""
    return wp.where(d < reach, 1.0, 0.0)


def anchor_sweep_np(x: ArrayLike, d: ArrayLike, is_wall: ArrayLike, is_plug: ArrayLike, link: float) -> np.ndarray:
    """Float64 reference of one sweep over all pairs (brute force): new d of every particle."""
    x = np.asarray(x, np.float64)
    d = np.asarray(d, np.float64)
    wall = np.asarray(is_wall, bool)
    plug = np.asarray(is_plug, bool)
    r = np.linalg.norm(x[:, None, :] - x[None, :, :], axis=-1)
    near = (r < link) & ~np.eye(len(x), dtype=bool)
    via = np.where(near & wall[None, :], r, np.inf)
    via = np.minimum(via, np.where(near & plug[None, :], d[None, :] + r, np.inf))
    return np.where(plug, np.minimum(FLOATING, via.min(axis=1)), FLOATING)


# Each plug's path length, relaxed once per evaluation (double-buffered), travels with the particles; plugs move
# only with the stress form and the yield criterion (kernels/plugs.py)
DECLARATION = Declaration(
    name="plug_anchor",
    active=lambda plan: plan.laminar and plan.yield_dp,
    reads_j=("pos", "phase", "yielded", "anchor"),
    writes=("anchor_next", "uvisc"),
    fields=(Field("anchor", float, fill=FLOATING, travels=True, halo=("refresh",)),
            Field("anchor_next", float, fill=FLOATING)),
    snapshots=(Snapshot("plug_anchor", "anchor", lambda a, dim: a.astype(np.float64)),),
)

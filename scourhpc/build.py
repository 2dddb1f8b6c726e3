"""Particle lattices for fluid blocks and walls, and the hydrostatic / lithostatic initial density.

All objects share one global lattice with nodes at (i + 1/2) dx, so blocks and walls whose faces lie on
multiples of dx tile without gaps or overlaps. Wall particles are ordinary particles whose phase is the
builder-added "wall" phase (dynamic boundary particles, section 3.2.2).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scourhpc.scene import AXES, Scene


@dataclass
class Particles:
    """Host-side (numpy, float64) particle set in build order: fluid first, then walls."""

    position: np.ndarray  # (N, dim)
    velocity: np.ndarray  # (N, dim)
    density: np.ndarray  # (N,)
    phase: np.ndarray  # (N,) int32 index into the phase table (walls last)
    id: np.ndarray  # (N,) int32
    mirror: np.ndarray | None = None  # (N, dim) wall particle -> its mirror point in the fluid (0 for fluid)
    yielded: np.ndarray | None = None  # (N,) yielded flags of a resumed run (None: all start yielded)
    anchor: np.ndarray | None = None  # (N,) plugs' path lengths to the walls of a resumed run (None: floating)
    # (N,) pressures of a resumed run: the float32 values the integrator stored, which an equation of state
    # evaluated again on the host need not reproduce to the bit (None: from the density)
    pressure: np.ndarray | None = None
    # (N, dim), (N,): the leapfrog's half-step velocity and density of a resumed run (None: the next step starts
    # the scheme; kernels/leapfrog.py)
    velocity_half: np.ndarray | None = None
    density_half: np.ndarray | None = None

    @property
    def n(self) -> int:
        return len(self.id)


def _lattice_range(lo: float, hi: float, dx: float) -> np.ndarray:
    """Integer lattice indices k whose node (k + 1/2) dx lies strictly inside (lo, hi)."""
    k = np.arange(int(np.floor(lo / dx)) - 1, int(np.ceil(hi / dx)) + 1)
    p = (k + 0.5) * dx
    eps = 1e-6 * dx
    return k[(p > lo + eps) & (p < hi - eps)]


def _grid(ranges: list[np.ndarray]) -> np.ndarray:
    mesh = np.meshgrid(*ranges, indexing="ij")
    return np.stack([m.ravel() for m in mesh], axis=1).astype(np.int64)


def block_indices(scene: Scene, b) -> np.ndarray:
    dx = scene.dx
    idx = _grid([_lattice_range(b.min[a], b.max[a], dx) for a in range(scene.dim)])
    if b.shape == "sphere":
        p = (idx + 0.5) * dx
        idx = idx[np.sum((p - np.asarray(b.center)) ** 2, axis=1) < b.radius**2]
    return idx


def wall_layers(scene: Scene, w) -> int:
    return w.layers or int(np.ceil(2.0 * scene.h_over_dx))


def wall_indices(scene: Scene, w) -> np.ndarray:
    dx, dim = scene.dx, scene.dim
    if w.type == "box":
        idx = _grid([_lattice_range(w.min[a], w.max[a], dx) for a in range(dim)])
        if w.layers:  # a shell of that many layers: the inside of a large obstacle is never reached
            p = (idx + 0.5) * dx
            depth = np.minimum(p - np.asarray(w.min), np.asarray(w.max) - p).min(axis=1)
            idx = idx[depth < w.layers * dx]
        return idx
    t = wall_layers(scene, w) * dx
    lo = [w.min[a] - (t if f"{AXES[a]}-" in w.sides else 0.0) for a in range(dim)]
    hi = [w.max[a] + (t if f"{AXES[a]}+" in w.sides else 0.0) for a in range(dim)]
    idx = _grid([_lattice_range(lo[a], hi[a], dx) for a in range(dim)])
    p = (idx + 0.5) * dx
    inner = np.all((p > np.asarray(w.min)) & (p < np.asarray(w.max)), axis=1)
    return idx[~inner]


def mirror_offsets(scene: Scene, w, p: np.ndarray) -> np.ndarray:
    """Offset from each wall particle to its mirror image across the wall surface (2 d n), for the no-slip
    extrapolation of the viscous stress: tank walls mirror across every face they lie beyond (corners across
    both), solid boxes across their nearest face."""
    dim = scene.dim
    off = np.zeros_like(p)
    if w.type == "tank":
        for a in range(dim):
            if f"{AXES[a]}-" in w.sides:
                d = np.maximum(w.min[a] - p[:, a], 0.0)
                off[:, a] += 2 * d
            if f"{AXES[a]}+" in w.sides:
                d = np.maximum(p[:, a] - w.max[a], 0.0)
                off[:, a] -= 2 * d
        return off
    lo, hi = np.asarray(w.min), np.asarray(w.max)
    dist = np.concatenate([p - lo, hi - p], axis=1)  # distance to each face: (x-, y-, .., x+, y+, ..)
    k = np.argmin(dist, axis=1)
    rows = np.arange(len(p))
    axis = k % dim
    sign = np.where(k < dim, -1.0, 1.0)  # outward normal of the nearest face
    off[rows, axis] = 2 * dist[rows, k] * sign
    return off


def build_particles(scene: Scene, table) -> Particles:
    """Lattice particles with hydrostatic (fluid) and matching wall densities. `table` is a PhaseTable."""
    dim, dx, vert = scene.dim, scene.dx, scene.vertical
    g = abs(scene.gravity[vert])
    idx, vel, phase, mir = [], [], [], []
    for b in scene.fluid:
        i = block_indices(scene, b)
        idx.append(i)
        vel.append(np.tile(np.asarray(b.velocity, float), (len(i), 1)))
        phase.append(np.full(len(i), scene.phase(b.phase).index, np.int32))
        mir.append(np.zeros((len(i), dim)))
    for w in scene.walls:
        i = wall_indices(scene, w)
        idx.append(i)
        vel.append(np.tile(np.asarray(w.velocity or (0.0,) * dim, float), (len(i), 1)))
        phase.append(np.full(len(i), table.wall_index, np.int32))
        mir.append(mirror_offsets(scene, w, (i + 0.5) * dx))
    lattice = np.concatenate(idx) if idx else np.zeros((0, dim), np.int64)
    velocity = np.concatenate(vel) if vel else np.zeros((0, dim))
    ph = np.concatenate(phase).astype(np.int32) if phase else np.zeros(0, np.int32)
    # a node claimed twice keeps its first owner (fluid before walls, earlier objects first)
    _, first = np.unique(lattice, axis=0, return_index=True)
    keep = np.sort(first)
    mirror = np.concatenate(mir) if mir else np.zeros((0, dim))
    lattice, velocity, ph, mirror = lattice[keep], velocity[keep], ph[keep], mirror[keep]
    n_fluid = int(np.sum(ph != table.wall_index))
    pressure = initial_pressure(lattice, ph, n_fluid, table.rho0[ph], g, dx, vert,
                                wall_layers=max([wall_layers(scene, w) for w in scene.walls] or [0]))
    density = table.density_from_pressure(pressure, ph)
    position = (lattice + 0.5) * dx
    position[:n_fluid, vert] -= settle_offsets(lattice[:n_fluid], table.rho0[ph[:n_fluid]] / density[:n_fluid], dx,
                                               vert)
    return Particles(position=position, velocity=velocity, density=density, phase=ph,
                     id=np.arange(len(ph), dtype=np.int32), mirror=mirror)


def settle_offsets(lattice: np.ndarray, ratio: np.ndarray, dx: float, vert: int) -> np.ndarray:
    """Downward shift of each fluid particle that gives it the volume its hydrostatic density implies.

    A particle's mass is rho0 dx^dim, so at density rho its SPH volume m / rho is dx^dim rho0 / rho: on the
    uniform lattice the water at depth would hold more volume than its density says, every SPH sum (m_j / rho_j)
    would see the lattice ~(rho - rho0) / rho0 too sparse, and the column would carry that much more pressure
    than its weight (hydrostatic2d, dx = 0.02, c0 = 39.6 m/s: bed +0.78 %, mid-depth +0.57 % averaged over
    0.5 s; +0.46 / +0.38 % with c0 doubled; BENCHMARKS.md). Shrinking each particle's cell to dx rho0 / rho along
    the vertical, from the bottom of each contiguous run of fluid cells in a lattice column upwards, makes the
    volumes match; the column's top comes down by the integral of (rho - rho0) / rho (0.5 mm of a 0.4 m column
    at that c0). `ratio` = rho0 / rho per particle, `lattice` its integer cell."""
    n = len(ratio)
    out = np.zeros(n)
    if n == 0:
        return out
    horiz = [a for a in range(lattice.shape[1]) if a != vert]
    _, col = np.unique(lattice[:, horiz], axis=0, return_inverse=True)
    col = col.ravel()
    z = lattice[:, vert]
    order = np.lexsort((z, col))  # by column, then upwards
    short = dx * (1.0 - ratio[order])  # each cell's shortening
    co, zo = col[order], z[order]
    out[order] = _sum_before(short, np.r_[True, (co[1:] != co[:-1]) | (zo[1:] != zo[:-1] + 1)]) + 0.5 * short
    return out


def _sum_before(w: np.ndarray, starts_group: np.ndarray) -> np.ndarray:
    """For values in group order, the sum of the values before each one in its group (`starts_group` marks the
    first of each group)."""
    csum = np.cumsum(w)
    first = np.maximum.accumulate(np.where(starts_group, np.arange(len(w)), 0))
    return csum - w - np.where(first > 0, csum[first - 1], 0.0)


def initial_pressure(lattice: np.ndarray, phase: np.ndarray, n_fluid: int, rho0: np.ndarray, g: float,
                     dx: float, vert: int, wall_layers: int) -> np.ndarray:
    """Hydrostatic/lithostatic pressure (eq. 3.32): the weight of the fluid above each particle in its column.

    Fluid: integrated down each vertical lattice column (water over sediment gives the lithostatic load).
    Walls below a column continue that column with the wall's (liquid) density; other walls (side walls)
    take the hydrostatic pressure of the tallest fluid column within `wall_layers` cells, so DBC walls start
    in balance with the fluid next to them.
    """
    n = len(phase)
    p = np.zeros(n)
    if n == 0 or g == 0.0:
        return p
    horiz = [a for a in range(lattice.shape[1]) if a != vert]
    key = lattice[:, horiz]
    z = lattice[:, vert]
    fluid = np.arange(n) < n_fluid
    # column id per particle
    cols, col_of = np.unique(key, axis=0, return_inverse=True)
    col_of = col_of.ravel()
    # fluid: sort by column, then from the top down; cumulative weight above each particle
    f = np.nonzero(fluid)[0]
    order = f[np.lexsort((-z[f], col_of[f]))]
    w = rho0[order] * g * dx
    co = col_of[order]
    p[order] = _sum_before(w, np.r_[True, co[1:] != co[:-1]]) + 0.5 * w
    # column bottoms: lowest fluid node and its pressure (+ half a cell), and column tops
    ncol = len(cols)
    bottom_z = np.full(ncol, np.iinfo(np.int64).max)
    np.minimum.at(bottom_z, col_of[f], z[f])
    bottom_p = np.zeros(ncol)
    low = f[z[f] == bottom_z[col_of[f]]]
    bottom_p[col_of[low]] = p[low] + 0.5 * rho0[low] * g * dx
    top_z = np.full(ncol, np.iinfo(np.int64).min)
    np.maximum.at(top_z, col_of[f], z[f])
    has_fluid = np.zeros(ncol, bool)
    has_fluid[col_of[f]] = True
    wl = np.nonzero(~fluid)[0]
    if len(wl) == 0:
        return p
    wc = col_of[wl]
    below = has_fluid[wc] & (z[wl] < bottom_z[wc])
    wb = wl[below]
    p[wb] = bottom_p[col_of[wb]] + rho0[wb] * g * dx * (bottom_z[col_of[wb]] - z[wb] - 0.5)
    # side walls: tallest fluid top within `wall_layers` columns (a max filter over a dense column map)
    rest = wl[~below]
    if len(rest) and has_fluid.any():
        kmin = key.min(axis=0) - wall_layers
        shape = tuple(key.max(axis=0) - kmin + wall_layers + 1)
        top = np.full(shape, np.iinfo(np.int64).min)
        fc = cols[has_fluid] - kmin
        top[tuple(fc.T)] = top_z[has_fluid] + 1  # top face of each fluid column, in cells
        dil = top.copy()
        for ax in range(len(shape)):  # separable max filter of half-width wall_layers
            src_ = dil.copy()
            for s in range(1, wall_layers + 1):
                for sgn in (s, -s):
                    shifted = np.roll(src_, sgn, axis=ax)
                    sl = [slice(None)] * len(shape)
                    sl[ax] = slice(0, s) if sgn > 0 else slice(shape[ax] - s, None)
                    shifted[tuple(sl)] = np.iinfo(np.int64).min
                    dil = np.maximum(dil, shifted)
        t = dil[tuple((key[rest] - kmin).T)]
        ok = t > np.iinfo(np.int64).min
        r = rest[ok]
        p[r] = np.maximum(0.0, rho0[r] * g * dx * (t[ok] - z[r] - 0.5))
    return p

"""The bed map (output.bed_map, bed.nc): many vertical columns on a regular horizontal grid of a 3-D scene with a
sediment phase, sampled at output.profile_times.

Each column is a recorders.Columns line: the same kernel sums (kernels/sampling.py) at points dx/2 apart, the same
fractions and crossings (free surface: fluid fraction 1/2; bed: sediment fraction 1/2; a dry line: the floor top),
computed for all lines at once (levels.column_levels, the gauges' and profiles' own rules; the free surface in
output.gauge_mode). The cost is bounded:
only the heights of output.bed_map_z are sampled (default: the domain's bottom to the highest fluid block's top
+ 4 h, not the whole domain), and the points go to the device in launches of at most `CHUNK_POINTS`, so the map
holds no device memory between samples. Under MPI (parallel/recorders.py) each rank samples only the lines of its
slab (its halos cover their supports) and the levels are summed across ranks: the 1-rank values, bit for bit.
"""

from __future__ import annotations

import numpy as np

from scourhpc import __version__
from scourhpc.io.bedmap import BedMapWriter, cell_centres
from scourhpc.levels import column_levels
from scourhpc.model import Model
from scourhpc.recorders import Sampler

CHUNK_POINTS = 1 << 21  # sample points per launch (~2 M: 24 MB of positions + 32 MB of sums on the device)


def map_heights(model: Model) -> np.ndarray:
    """The sample heights of a column: output.bed_map_z (default: the domain's bottom to the highest fluid block's
    top + 4 h), dx/2 apart as in recorders.Columns."""
    s = model.scene
    v = s.vertical
    if s.output.bed_map_z is not None:
        z0, z1 = s.output.bed_map_z
    else:
        tops = [b.max[v] if b.shape == "box" else b.center[v] + b.radius for b in s.fluid]
        z0, z1 = s.domain_min[v], min(s.domain_max[v], max(tops, default=s.domain_max[v]) + 4.0 * s.h)
    dz = 0.5 * s.dx
    return np.arange(z0, z1 + 0.5 * dz, dz)


class BedMap:
    """The map's grid and sampler, and its writer on the writing rank (`write`)."""

    def __init__(self, model: Model, run_dir, write: bool = True):
        s = model.scene
        o = s.output
        self.model = model
        self.mode = model.scene.output.gauge_mode  # the free surface as the gauges read it
        step = o.bed_map_dx
        x0, x1 = o.bed_map_x or (s.domain_min[0], s.domain_max[0])
        y0, y1 = o.bed_map_y or (s.domain_min[1], s.domain_max[1])
        self.x, self.y = cell_centres(x0, x1, step), cell_centres(y0, y1, step)
        self.z = map_heights(model)
        gx, gy = np.meshgrid(self.x, self.y)  # (ny, nx): row-major lines, y outer
        self.lines = np.stack([gx.ravel(), gy.ravel()], axis=1)
        self.per_launch = max(1, CHUNK_POINTS // len(self.z))
        # MPI hooks (parallel/recorders.py): the lines this rank samples, the sum of the ranks' levels, the
        # sampler of one launch
        self.owned = lambda: np.ones(len(self.lines), dtype=bool)
        self.reduce = lambda a: a
        self.sampler = Sampler
        self.writer = BedMapWriter(
            f"{run_dir}/bed.nc", scene_name=s.name, version=__version__, x=self.x, y=self.y,
            cell_dx=(x1 - x0) / len(self.x), cell_dy=(y1 - y0) / len(self.y),
            attrs={"dx": s.dx, "bed_map_dx": step, "z_range": [float(self.z[0]), float(self.z[-1])]},
        ) if write else None

    @property
    def n_points(self) -> int:
        return len(self.lines) * len(self.z)

    def levels(self, state, starts) -> tuple[np.ndarray, np.ndarray]:
        """(free surface, bed) maps (ny, nx) [m] of the state; collective under MPI."""
        nz = len(self.z)
        idx = np.nonzero(self.owned())[0]
        surf = np.zeros(len(self.lines))
        bed = np.zeros(len(self.lines))
        for c in range(0, len(idx), self.per_launch):
            part = idx[c: c + self.per_launch]
            pts = np.empty((len(part), nz, 3))
            pts[:, :, :2] = self.lines[part, None, :]
            pts[:, :, 2] = self.z[None, :]
            sums = self.sampler(self.model, pts.reshape(-1, 3)).sums(state, starts).reshape(len(part), nz, 4)
            surf[part], bed[part] = column_levels(self.z, sums, self.mode, skin=2.0 * self.model.scene.h)
        shape = (len(self.y), len(self.x))
        return self.reduce(surf).reshape(shape), self.reduce(bed).reshape(shape)

    def sample(self, t: float, state, starts) -> None:
        surf, bed = self.levels(state, starts)
        if self.writer is not None:
            self.writer.append(t, bed, surf)

    def continue_from(self, path, t: float) -> None:
        """A run continued in place: take back the maps bed.nc holds up to time t (the writing rank)."""
        import os

        import xarray as xr

        if self.writer is None or not os.path.exists(path):
            return
        eps = 1e-9 * max(1.0, abs(t))
        with xr.open_dataset(path) as ds:
            keep = ds["time"].values <= t + eps
            bed, surf = ds["bed_level"].values[keep], ds["free_surface"].values[keep]
            for j, tj in enumerate(ds["time"].values[keep].astype(np.float64)):
                self.writer.append(float(tj), bed[j], surf[j])

    def flush(self) -> None:
        if self.writer is not None:
            self.writer.flush()

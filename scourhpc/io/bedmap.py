"""The bed map of a 3-D sediment scene, written to ``bed.nc`` (CF-1.8).

A file of its own: profiles.nc's ``bed_level`` keeps dims (time, section, x) by the interface contract
(/work/shared/DESIGN.md), while the map's ``bed_level`` is (time, y, x); one file could not hold both under one
name. Variables: ``bed_level``, ``free_surface`` and ``bed_change`` (time, y, x) [m] on a cell-centred grid,
``eroded_volume`` and ``deposited_volume`` (time) [m3]: the sums over the cells of max(0, bed0 - bed) and
max(0, bed - bed0) times the cell area, bed0 the first sample (the run's start where output.profile_times begins
at it). Cells with no bed (NaN: a line that meets neither sediment nor wall) count for nothing.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np
import xarray as xr

from scourhpc.io._netcdf import global_attrs, utc_now
from scourhpc.io.levelseries import LevelSeries


def bed_volumes(bed: np.ndarray, bed0: np.ndarray, cell_area: float) -> tuple[np.ndarray, np.ndarray]:
    """(eroded, deposited) volume [m3] of each bed in `bed` (..., ny, nx) against `bed0` (ny, nx): the sums of
    max(0, bed0 - bed) and max(0, bed - bed0) over the cells, times the cell area; NaN cells count for nothing."""
    d = np.asarray(bed, np.float64) - np.asarray(bed0, np.float64)
    d = np.where(np.isfinite(d), d, 0.0)
    axes = (-2, -1)
    return (np.maximum(-d, 0.0).sum(axis=axes) * cell_area, np.maximum(d, 0.0).sum(axis=axes) * cell_area)


def cell_centres(lo: float, hi: float, step: float) -> np.ndarray:
    """Centres of the cells that tile [lo, hi] with a spacing as close to `step` as a whole number of cells allows
    (at least one cell)."""
    n = max(1, int(round((hi - lo) / step)))
    return lo + (np.arange(n) + 0.5) * ((hi - lo) / n)


class BedMapWriter(LevelSeries):
    """Accumulate bed and free-surface maps; ``flush()`` rewrites the whole file atomically."""

    def __init__(self, path: str | os.PathLike[str], *, scene_name: str, version: str, x: np.ndarray,
                 y: np.ndarray, cell_dx: float, cell_dy: float, attrs: dict[str, Any] | None = None) -> None:
        super().__init__(path)
        self.x = np.asarray(x, np.float64).reshape(-1)
        self.y = np.asarray(y, np.float64).reshape(-1)
        for name, c in (("x", self.x), ("y", self.y)):
            if c.size == 0 or not np.all(np.isfinite(c)) or np.any(np.diff(c) <= 0):
                raise ValueError(f"BedMapWriter: {name} must be a non-empty increasing array of finite positions")
        self.cell_dx, self.cell_dy = float(cell_dx), float(cell_dy)
        if not (self.cell_dx > 0 and self.cell_dy > 0):
            raise ValueError(f"BedMapWriter: cell sizes {cell_dx}, {cell_dy} must be > 0")
        extra = {**(attrs or {}), "cell_dx": self.cell_dx, "cell_dy": self.cell_dy}
        self._attrs = global_attrs("bed map", scene_name, version, utc_now(), extra)

    @property
    def shape(self) -> tuple[int, int]:
        return (self.y.size, self.x.size)

    def dataset(self) -> xr.Dataset:
        """The dataset that ``flush()`` writes."""
        time, bed, surface = self.stacked()
        bed0 = bed[0] if len(bed) else np.zeros(self.shape)
        eroded, deposited = bed_volumes(bed, bed0, self.cell_dx * self.cell_dy)
        t0 = f"{self._time[0]:g} s" if self._time else "the first sample"
        dims = ("time", "y", "x")
        coords = {
            "time": ("time", time,
                     {"units": "s", "long_name": "simulated time", "axis": "T"}),
            "x": ("x", self.x, {"units": "m", "long_name": "distance along the flume (cell centre)", "axis": "X"}),
            "y": ("y", self.y, {"units": "m", "long_name": "cross-stream position (cell centre)", "axis": "Y"}),
        }
        data_vars = {
            "bed_level": (dims, bed, {"units": "m", "long_name": "sediment-water interface height"}),
            "free_surface": (dims, surface, {"units": "m", "long_name": "free-surface height"}),
            "bed_change": (dims, bed - bed0[None], {"units": "m", "long_name": f"bed level change since t = {t0}",
                                                    "comment": "bed_level - bed_level at the first time"}),
            "eroded_volume": ("time", eroded, {
                "units": "m3", "long_name": f"bed volume eroded since t = {t0}",
                "comment": "sum over the cells of max(0, bed0 - bed) cell_dx cell_dy"}),
            "deposited_volume": ("time", deposited, {
                "units": "m3", "long_name": f"bed volume deposited since t = {t0}",
                "comment": "sum over the cells of max(0, bed - bed0) cell_dx cell_dy"}),
        }
        return xr.Dataset(data_vars=data_vars, coords=coords, attrs=dict(self._attrs))

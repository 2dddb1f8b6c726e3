"""Bed and free-surface profiles along the flume, written to ``profiles.nc`` (CF-1.8)."""

from __future__ import annotations

import os
from typing import Any

import numpy as np
import xarray as xr

from scourhpc.io._netcdf import check_names, global_attrs, utc_now
from scourhpc.io.levelseries import LevelSeries


class ProfileWriter(LevelSeries):
    """Accumulate ``bed_level``/``free_surface`` profiles; ``flush()`` rewrites the whole file atomically."""

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        scene_name: str,
        version: str,
        section_names: list[str],
        section_y: np.ndarray,
        x: np.ndarray,
        attrs: dict[str, Any] | None = None,
        level_mode: str | None = None,
    ) -> None:
        """`level_mode`: how free_surface was read (scourhpc/levels.py), its `mode` attribute."""
        super().__init__(path)
        self.level_mode = level_mode
        # NaN section_y is legitimate in 2-D, where a section has no cross-stream position.
        self.section_y = np.asarray(section_y, dtype=np.float64).reshape(-1)
        self.section_names = check_names("ProfileWriter sections", section_names, self.section_y.size)
        if not self.section_names:
            raise ValueError("ProfileWriter: at least one section is needed")
        self.x = np.asarray(x, dtype=np.float64).reshape(-1)
        if self.x.size == 0 or not np.all(np.isfinite(self.x)):
            raise ValueError("ProfileWriter: x must be a non-empty array of finite positions")
        self._attrs = global_attrs("profiles", scene_name, version, utc_now(), attrs)

    @property
    def shape(self) -> tuple[int, int]:
        return (len(self.section_names), self.x.size)

    def dataset(self) -> xr.Dataset:
        """The dataset that ``flush()`` writes."""
        time, bed, surface = self.stacked()
        dims = ("time", "section", "x")
        coords = {
            "time": (
                "time",
                time,
                {"units": "s", "long_name": "simulated time", "axis": "T"},
            ),
            "section": (
                "section",
                np.asarray(self.section_names, dtype=str),
                {"long_name": "profile section name"},
            ),
            "section_y": (
                "section",
                self.section_y,
                {"units": "m", "long_name": "cross-stream position of the section (NaN in 2-D)"},
            ),
            "x": ("x", self.x, {"units": "m", "long_name": "distance along the flume", "axis": "X"}),
        }
        data_vars = {
            "bed_level": (dims, bed, {"units": "m", "long_name": "sediment-water interface height"}),
            "free_surface": (dims, surface, {"units": "m", "long_name": "free-surface height",
                                             **({"mode": self.level_mode, "mode_ref": "scourhpc/levels.py"}
                                                if self.level_mode else {})}),
        }
        return xr.Dataset(data_vars=data_vars, coords=coords, attrs=dict(self._attrs))

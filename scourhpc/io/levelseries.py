"""What profiles.nc and bed.nc share: bed-level and free-surface samples on a fixed 2-D grid, appended in time
order and rewritten whole (atomically) at every flush. A writer gives its grid's `shape` and its `dataset()`."""

from __future__ import annotations

import os

import numpy as np

from scourhpc.io._netcdf import write_dataset


class LevelSeries:
    """Accumulate (bed_level, free_surface) samples of shape `self.shape`; ``flush()`` rewrites the whole file."""

    shape: tuple[int, int]

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = os.fspath(path)
        self._time: list[float] = []
        self._bed: list[np.ndarray] = []
        self._surface: list[np.ndarray] = []

    @property
    def n_samples(self) -> int:
        return len(self._time)

    def append(self, time: float, bed_level: np.ndarray, free_surface: np.ndarray) -> None:
        time = float(time)
        who = type(self).__name__
        if self._time and not time > self._time[-1]:
            raise ValueError(f"{who}: time {time} s does not follow the last sample {self._time[-1]} s")
        bed = np.asarray(bed_level, np.float64)
        surface = np.asarray(free_surface, np.float64)
        for name, arr in (("bed_level", bed), ("free_surface", surface)):
            if arr.size != self.shape[0] * self.shape[1]:
                raise ValueError(f"{who}: {name} has shape {arr.shape}, expected {self.shape}")
        self._time.append(time)
        self._bed.append(bed.reshape(self.shape).copy())
        self._surface.append(surface.reshape(self.shape).copy())

    def stacked(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(time, bed (n, *shape), surface (n, *shape)) of the samples so far."""
        empty = np.empty((0, *self.shape))
        return (np.asarray(self._time, np.float64), np.stack(self._bed) if self._bed else empty,
                np.stack(self._surface) if self._surface else empty)

    def dataset(self):
        raise NotImplementedError

    def flush(self) -> None:
        write_dataset(self.dataset(), self.path)

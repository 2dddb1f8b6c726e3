"""Water-level gauges, pressure probes, wall-pressure sensors and the surge front, written to ``gauges.nc``
(CF-1.8). Wall sensors sample at rates of their own, so they have their own time axis ``wall_time``."""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np
import xarray as xr

from scourhpc.io._netcdf import check_names, global_attrs, utc_now, write_dataset
from scourhpc.io.filters import moving_average

_HORIZONTAL = ("gauge_x", "gauge_y")
_PROBE_AXES = ("probe_x", "probe_y", "probe_z")
_WALL_AXES = ("wall_probe_x", "wall_probe_y", "wall_probe_z")
_WALL_NORMAL = ("wall_normal_x", "wall_normal_y", "wall_normal_z")


class GaugeWriter:
    """Accumulate gauge samples in memory; ``flush()`` rewrites the whole file atomically.

    Rewriting (instead of appending in place) means a crash mid-write never leaves a truncated file: the last
    flushed ``gauges.nc`` stays valid. Vertical axis is last: 2-D is (x, y), 3-D is (x, y, z).
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        scene_name: str,
        version: str,
        dim: int,
        gauge_names: list[str],
        gauge_xy: np.ndarray,
        probe_names: list[str],
        probe_xyz: np.ndarray,
        has_front: bool,
        attrs: dict[str, Any] | None = None,
        front_of: str = "liquid",
        wall_probes: list | None = None,
        level_mode: str | None = None,
    ) -> None:
        """`wall_probes`: the scene's scene.WallProbe entries (name, position, normal, diameter, interval,
        filter_window, offset), written on dimension `wall_probe` against `wall_time`. `level_mode`: how the water
        levels were read (scourhpc/levels.py), the `mode` attribute of water_level."""
        if dim not in (2, 3):
            raise ValueError(f"GaugeWriter: dim must be 2 or 3, got {dim}")
        self.path = os.fspath(path)
        self.dim = dim
        self.has_front = bool(has_front)
        self.level_mode = level_mode
        self.front_of = front_of  # the phase kind whose front is recorded (sediment in a dry collapse)
        gauge_xy = np.asarray(gauge_xy, dtype=np.float64)
        if dim == 2 and gauge_xy.ndim == 1:
            gauge_xy = gauge_xy.reshape(-1, 1)
        gauge_xy = gauge_xy.reshape(-1, dim - 1) if gauge_xy.size == 0 else gauge_xy
        if gauge_xy.ndim != 2 or gauge_xy.shape[1] != dim - 1:
            raise ValueError(
                f"GaugeWriter: gauge_xy must have shape (n_gauge, {dim - 1}), got {gauge_xy.shape}"
            )
        probe_xyz = np.asarray(probe_xyz, dtype=np.float64)
        probe_xyz = probe_xyz.reshape(-1, dim) if probe_xyz.size == 0 else probe_xyz
        if probe_xyz.ndim != 2 or probe_xyz.shape[1] != dim:
            raise ValueError(
                f"GaugeWriter: probe_xyz must have shape (n_probe, {dim}), got {probe_xyz.shape}"
            )
        self.gauge_names = check_names("GaugeWriter gauges", gauge_names, gauge_xy.shape[0])
        self.probe_names = check_names("GaugeWriter probes", probe_names, probe_xyz.shape[0])
        self.gauge_xy = gauge_xy
        self.probe_xyz = probe_xyz
        self._attrs = global_attrs("gauges", scene_name, version, utc_now(), attrs)
        self._time: list[float] = []
        self._level: list[np.ndarray] = []
        self._pressure: list[np.ndarray] = []
        self._front: list[float] = []
        self.walls = list(wall_probes or [])
        check_names("GaugeWriter wall probes", [w.name for w in self.walls], len(self.walls))
        self._wall_time: list[float] = []
        self._wall_p: list[np.ndarray] = []

    @property
    def n_samples(self) -> int:
        return len(self._time)

    def append(
        self, time: float, water_level: np.ndarray, pressure: np.ndarray, front: float | None = None
    ) -> None:
        """Record one sample; ``front`` may be None (stored as NaN) and is ignored without a front."""
        time = float(time)
        if self._time and not time > self._time[-1]:
            raise ValueError(f"GaugeWriter: time {time} s does not follow the last sample {self._time[-1]} s")
        level = np.asarray(water_level, dtype=np.float64).reshape(-1)
        if level.shape != (len(self.gauge_names),):
            raise ValueError(
                f"GaugeWriter: water_level has {level.size} values for {len(self.gauge_names)} gauges"
            )
        press = np.asarray(pressure, dtype=np.float64).reshape(-1)
        if press.shape != (len(self.probe_names),):
            raise ValueError(
                f"GaugeWriter: pressure has {press.size} values for {len(self.probe_names)} probes"
            )
        self._time.append(time)
        self._level.append(level.copy())
        self._pressure.append(press.copy())
        self._front.append(math.nan if front is None else float(front))

    def append_wall(self, times: np.ndarray, pressure: np.ndarray) -> None:
        """Record wall-sensor samples: times (k,) after the last one, pressure (k, n_wall_probe) [Pa] (NaN where a
        sensor of a slower rate has no sample)."""
        times = np.asarray(times, np.float64).reshape(-1)
        press = np.asarray(pressure, np.float64).reshape(len(times), len(self.walls))
        last = self._wall_time[-1] if self._wall_time else -math.inf
        if len(times) and not (times[0] > last and np.all(np.diff(times) > 0)):
            raise ValueError(f"GaugeWriter: wall times {times[:3]}... do not follow the last sample {last} s")
        self._wall_time.extend(times.tolist())
        self._wall_p.extend(press.copy())

    def _wall_vars(self, coords: dict[str, Any], data_vars: dict[str, Any]) -> None:

        w = self.walls
        t = np.asarray(self._wall_time, np.float64)
        coords["wall_time"] = ("wall_time", t, {"units": "s", "long_name": "simulated time of wall-sensor samples"})
        coords["wall_probe"] = ("wall_probe", np.asarray([x.name for x in w], dtype=str),
                                {"long_name": "wall-pressure sensor name"})
        for k in range(self.dim):
            coords[_WALL_AXES[k]] = ("wall_probe", np.array([x.position[k] for x in w], np.float64),
                                     {"units": "m", "long_name": f"wall sensor centre (on the face) along {'xyz'[k]}"})
            coords[_WALL_NORMAL[k]] = ("wall_probe", np.array([x.normal[k] for x in w], np.float64),
                                       {"units": "1", "long_name": f"face normal into the fluid, {'xyz'[k]} component"})
        for name, attr, long in (("wall_probe_diameter", "diameter", "sensor diameter"),
                                 ("wall_probe_interval", "interval", "sample interval"),
                                 ("wall_probe_offset", "offset", "distance of the sample points from the face"),
                                 ("wall_filter_window", "filter_window", "moving-average window (0: none)")):
            coords[name] = ("wall_probe", np.array([getattr(x, attr) for x in w], np.float64),
                            {"units": "s" if attr in ("interval", "filter_window") else "m", "long_name": long})
        raw = np.stack(self._wall_p) if len(t) else np.empty((0, len(w)))
        data_vars["wall_pressure"] = (("wall_time", "wall_probe"), raw, {
            "units": "Pa", "long_name": "pressure on the wall face, mean over the sensor area (raw samples)",
            "comment": "Shepard fluid pressure at offset from the face + rho0 g.(x_face - x_sample) "
                       "(scourhpc/wallprobes.py); NaN where the sensor's own interval has no sample"})
        windows = np.array([x.filter_window for x in w], np.float64)
        if np.any(windows > 0):
            filt = np.full_like(raw, np.nan)
            for k, win in enumerate(windows):
                mine = np.isfinite(raw[:, k])
                if win > 0 and mine.any():
                    filt[mine, k] = moving_average(t[mine], raw[mine, k], win)
            data_vars["wall_pressure_filtered"] = (("wall_time", "wall_probe"), filt, {
                "units": "Pa", "long_name": "wall pressure, centred moving average of wall_pressure",
                "filter": "centred box moving average over filter_window of the sensor's raw samples "
                          "(truncated at the record's ends); NaN for sensors without a window",
                "filter_window": windows, "filter_window_units": "s"})

    def dataset(self) -> xr.Dataset:
        """The dataset that ``flush()`` writes (also handy for tests and in-memory analysis)."""
        nt = len(self._time)
        coords: dict[str, Any] = {
            "time": (
                "time",
                np.asarray(self._time, dtype=np.float64),
                {"units": "s", "long_name": "simulated time", "axis": "T"},
            ),
        }
        data_vars: dict[str, Any] = {}
        if self.gauge_names:
            coords["gauge"] = (
                "gauge",
                np.asarray(self.gauge_names, dtype=str),
                {"long_name": "water-level gauge name"},
            )
            for k in range(self.dim - 1):
                coords[_HORIZONTAL[k]] = (
                    "gauge",
                    self.gauge_xy[:, k],
                    {"units": "m", "long_name": f"gauge position along {'xy'[k]}"},
                )
            level = np.stack(self._level) if nt else np.empty((0, len(self.gauge_names)))
            data_vars["water_level"] = (
                ("time", "gauge"),
                level,
                {"units": "m", "long_name": "free-surface elevation at water-level gauge",
                 **({"mode": self.level_mode, "mode_ref": "scourhpc/levels.py"} if self.level_mode else {})},
            )
        if self.probe_names:
            coords["probe"] = (
                "probe",
                np.asarray(self.probe_names, dtype=str),
                {"long_name": "pressure probe name"},
            )
            for k in range(self.dim):
                coords[_PROBE_AXES[k]] = (
                    "probe",
                    self.probe_xyz[:, k],
                    {"units": "m", "long_name": f"probe position along {'xyz'[k]}"},
                )
            press = np.stack(self._pressure) if nt else np.empty((0, len(self.probe_names)))
            data_vars["pressure"] = (
                ("time", "probe"),
                press,
                {"units": "Pa", "long_name": "pressure at probe (Shepard-normalised SPH interpolation)"},
            )
        if self.walls:
            self._wall_vars(coords, data_vars)
        if self.has_front:
            data_vars["front_position"] = (
                "time",
                np.asarray(self._front, dtype=np.float64),
                {
                    "units": "m",
                    "long_name": f"surge front position along x ({self.front_of} particles with neighbours)",
                },
            )
        return xr.Dataset(data_vars=data_vars, coords=coords, attrs=dict(self._attrs))

    def flush(self) -> None:
        write_dataset(self.dataset(), self.path)

"""Recorders: water-level gauges, pressure probes, surge front, bed profiles, snapshots.

Sampling runs on the device (kernels/sampling.py) over the rank's particles; the host turns kernel sums into
levels. Water level / free surface (levels.py, scene key output.gauge_mode): from the SPH-interpolated fluid
fraction sum_j V_j W (liquid + sediment), divided by the share of the support the walls leave (1 - wall
fraction), on a vertical line sampled dx/2 apart: the top of the continuous column on the floor ("column"), the
highest 1/2 crossing ("highest") or the integrated depth ("depth"); a dry line reports the top of the floor (the
lowest wall layer it crosses). Bed level: the highest 1/2 crossing of the sediment fraction. Pressure:
Shepard-normalised sum_j p_j V_j W / sum_j V_j W over fluid particles (0 Pa where no fluid is near). Wall
sensors ([[wall_probes]], wallprobes.py): the same sums at points off a wall face, queued on the device at each
sensor's own rate and read once per buffer.
"""

from __future__ import annotations

import math
import os

import numpy as np
import warp as wp

from scourhpc import __version__
from scourhpc.io import GaugeWriter, ProfileWriter
from scourhpc.kernels.sampling import front_position, sample_points
from scourhpc.levels import column_levels, crossing_height, floor_top  # noqa: F401 (the last two: re-exported)
from scourhpc.model import Model


class Sampler:
    """Kernel sums at a fixed set of points (absolute coordinates), on the model's device."""

    def __init__(self, model: Model, points: np.ndarray):
        self.model = model
        p = np.zeros((len(points), 3))
        p[:, : model.scene.dim] = points
        self.n = len(points)
        self.points = wp.array((p - model.origin).astype(np.float32), dtype=wp.vec3, device=model.device)
        self.out = wp.zeros(max(self.n, 1), dtype=wp.vec4, device=model.device)

    def sums(self, state, starts) -> np.ndarray:
        m = self.model
        if self.n == 0:
            return np.zeros((0, 4))
        wp.launch(sample_points, self.n, inputs=[self.points, state.pos, state.vel, state.phase, starts, m.grid,
                                                 m.sim, m.rows, int(m.scene.dim == 3)],
                  outputs=[self.out], device=m.device)
        return self.out.numpy()[: self.n].astype(np.float64)


class Columns:
    """Vertical sample lines at horizontal positions (n_lines, dim-1): fluid, sediment and wall fractions; water
    levels under `mode` (levels.py: "highest", "column" or "depth"; default the scene's output.gauge_mode)."""

    def __init__(self, model: Model, horizontal: np.ndarray, mode: str | None = None):
        s = model.scene
        v = s.vertical
        dz = 0.5 * s.dx
        self.mode = mode or s.output.gauge_mode
        self.skin = 2.0 * s.h  # the kernel support: where it meets the floor the fluid fraction dips (levels.py)
        self.z = np.arange(s.domain_min[v], s.domain_max[v] + 0.5 * dz, dz)
        self.nl = len(horizontal)
        pts = np.zeros((self.nl, len(self.z), s.dim))
        for a in range(s.dim - 1):
            pts[:, :, a] = np.asarray(horizontal, float).reshape(self.nl, s.dim - 1)[:, a, None]
        pts[:, :, v] = self.z[None, :]
        self.sampler = Sampler(model, pts.reshape(-1, s.dim))

    def levels(self, state, starts) -> tuple[np.ndarray, np.ndarray]:
        """(free-surface height under self.mode, bed height) per line; dry lines give the wall top, NaN if nothing
        at all."""
        s = self.sampler.sums(state, starts).reshape(self.nl, len(self.z), 4)
        return column_levels(self.z, s, self.mode, skin=self.skin)


class Recorders:
    """Gauges (gauges.nc) and profiles (profiles.nc) of one run; rank 0 writes (`write` False elsewhere)."""

    def __init__(self, model: Model, run_dir, write: bool = True):
        s = model.scene
        self.model = model
        self.write = write
        self.run_dir = os.fspath(run_dir)
        self.gauge_cols = Columns(model, np.array([g.position for g in s.gauges]).reshape(-1, s.dim - 1))
        self.probes = Sampler(model, np.array([p.position for p in s.probes]).reshape(-1, s.dim))
        self.front_out = wp.zeros(1, dtype=float, device=model.device)
        # the surge front of the liquid; of the sediment where there is no liquid (a dry granular collapse: runout)
        self.front_kind = 0 if any(p.kind == "liquid" for p in s.phases) else 1
        self.gauges = GaugeWriter(
            f"{run_dir}/gauges.nc", scene_name=s.name, version=__version__, dim=s.dim,
            gauge_names=[g.name for g in s.gauges],
            gauge_xy=np.array([g.position for g in s.gauges]).reshape(-1, s.dim - 1),
            probe_names=[p.name for p in s.probes],
            probe_xyz=np.array([p.position for p in s.probes]).reshape(-1, s.dim),
            has_front=s.output.front, front_of="liquid" if self.front_kind == 0 else "sediment",
            attrs={"dx": s.dx, "h": s.h}, wall_probes=s.wall_probes, level_mode=s.output.gauge_mode) if write else None
        self.walls = None
        if s.wall_probes:
            from scourhpc.wallprobes import WallSensors

            self.walls = WallSensors(model)
        self.profiles = None
        self.profile_cols = None
        if s.output.profile_times:
            x0, x1 = s.output.profile_x or (s.domain_min[0], s.domain_max[0])
            step = s.output.profile_dx or s.dx
            self.profile_x = np.arange(x0, x1 + 0.5 * step, step)
            lines = []
            for sec in s.sections:
                for x in self.profile_x:
                    lines.append([x] if s.dim == 2 else [x, sec.y])
            self.profile_cols = Columns(model, np.array(lines))
            if write:
                self.profiles = ProfileWriter(
                    f"{run_dir}/profiles.nc", scene_name=s.name, version=__version__,
                    section_names=[sec.name for sec in s.sections],
                    section_y=np.array([sec.y for sec in s.sections], float), x=self.profile_x,
                    attrs={"dx": s.dx}, level_mode=s.output.gauge_mode)
        self.bedmap = None  # bed.nc (output.bed_map: 3-D scenes with sediment): scourhpc/bedmap.py
        if s.output.bed_map and s.output.profile_times:
            from scourhpc.bedmap import BedMap

            self.bedmap = BedMap(model, run_dir, write)

    def front(self, state, starts) -> float:
        m = self.model
        self.front_out.fill_(-1.0e30)
        if state.n:
            wp.launch(front_position, state.n, inputs=[state.pos, state.phase, starts, m.grid, m.sim, m.rows,
                                                       int(m.scene.dim == 3), 1, self.front_kind],
                      outputs=[self.front_out], device=m.device)
        x = self._largest(float(self.front_out.numpy()[0]))
        return x + float(m.origin[0]) if x > -1.0e29 else float("nan")

    def _largest(self, x: float) -> float:
        """This process's front -> the run's (identity: one process)."""
        return x

    def sample_gauges(self, t: float, state, starts) -> dict:
        level, _ = self.gauge_cols.levels(state, starts)
        ps = self.probes.sums(state, starts)
        fluid = ps[:, 0] + ps[:, 1]
        pressure = np.where(fluid > 1e-3, ps[:, 3] / np.maximum(fluid, 1e-30), 0.0)
        front = self.front(state, starts) if self.model.scene.output.front else None
        if self.gauges is not None:
            self.gauges.append(t, level, pressure, front)
        return {"water_level": level, "pressure": pressure, "front": front}

    def sample_walls(self, t: float, due: np.ndarray, state, starts) -> None:
        """Queue a wall-sensor sample at t on the device; a full buffer is written out (every rank drains at the
        same samples: the MPI reduction in drain is collective)."""
        out = self.walls.sample(t, due, state, starts)
        if out is not None and self.gauges is not None:
            self.gauges.append_wall(*out)

    def drain_walls(self) -> None:
        if self.walls is not None:
            out = self.walls.drain()
            if self.gauges is not None:
                self.gauges.append_wall(*out)

    def sample_profiles(self, t: float, state, starts) -> None:
        if self.bedmap is not None:
            self.bedmap.sample(t, state, starts)
        if self.profile_cols is None:
            return
        surf, bed = self.profile_cols.levels(state, starts)
        ns = len(self.model.scene.sections)
        if self.profiles is not None:
            self.profiles.append(t, bed.reshape(ns, -1), surf.reshape(ns, -1))

    def continue_from(self, t: float) -> tuple[float | None, float | None]:
        """A run continued in place: take back the samples its gauges.nc, profiles.nc and bed.nc hold up to time t
        (later ones belong to a history being replaced; bed.nc's times are profiles.nc's). Returns the last gauge
        and profile times kept (None: none); every rank reads them, so every rank books the same timetable (only
        rank 0 keeps the samples)."""
        import xarray as xr

        eps = 1e-9 * max(1.0, abs(t))
        if self.bedmap is not None:
            self.bedmap.continue_from(os.path.join(self.run_dir, "bed.nc"), t)
        last: list[float | None] = [None, None]
        for k, (name, w) in enumerate((("gauges.nc", self.gauges), ("profiles.nc", self.profiles))):
            path = os.path.join(self.run_dir, name)
            if not os.path.exists(path):
                continue
            with xr.open_dataset(path) as ds:
                keep = ds["time"].values <= t + eps
                times = ds["time"].values[keep].astype(np.float64)
                if w is not None and k == 0:
                    n_t = len(times)
                    lv = ds["water_level"].values[keep] if "water_level" in ds else np.zeros((n_t, 0))
                    pr = ds["pressure"].values[keep] if "pressure" in ds else np.zeros((n_t, 0))
                    fr = ds["front_position"].values[keep] if "front_position" in ds else np.full(n_t, np.nan)
                    for j, tj in enumerate(times):
                        w.append(float(tj), lv[j], pr[j], float(fr[j]))
                    if "wall_time" in ds.dims:
                        kw = ds["wall_time"].values <= t + eps
                        wt = ds["wall_time"].values[kw].astype(np.float64)
                        w.append_wall(wt, ds["wall_pressure"].values[kw])
                elif w is not None:
                    bed, surf = ds["bed_level"].values[keep], ds["free_surface"].values[keep]
                    for j, tj in enumerate(times):
                        w.append(float(tj), bed[j], surf[j])
                if k == 0 and "wall_time" in ds.dims:  # every rank books the wall sensors' timetable too
                    wt = ds["wall_time"].values
                    wt = wt[wt <= t + eps]
                    if len(wt):
                        self.last_wall = float(wt[-1])
            if len(times):
                last[k] = float(times[-1])
        return last[0], last[1]

    last_wall: float | None = None  # the last wall-sensor time a run continued in place keeps

    def flush(self) -> None:
        self.drain_walls()
        if self.gauges is not None:
            self.gauges.flush()
        if self.profiles is not None:
            self.profiles.flush()
        if self.bedmap is not None:
            self.bedmap.flush()


class OutputSchedule:
    """When gauges, profiles and snapshots are due: one timetable for the serial and the MPI loops (every rank
    takes the same decisions from the same simulated time)."""

    def __init__(self, out, end: float, start: float = 0.0, wall_intervals=()):
        self.end = end
        self.eps = 1e-9 * max(1.0, end)
        self.interval = {"gauge": out.gauge_interval, "snapshot": out.snapshot_interval}
        self.next = {"gauge": start, "snapshot": start}
        self.last = {"gauge": -math.inf, "snapshot": -math.inf}
        # a resumed run (start > 0) records from its start on: earlier profile times belong to the run it resumes
        self.profile_times = sorted(t for t in out.profile_times if t + self.eps >= start)
        # wall sensors: each on its own interval (one sample time serves every sensor due then)
        self.wall_interval = np.asarray(wall_intervals, np.float64)
        self.wall_next = np.full(len(self.wall_interval), float(start))
        self.wall_last = np.full(len(self.wall_interval), -math.inf)

    def book(self, kind: str, t: float) -> None:
        """Record that `kind` was written at t already (a run continued in place: by the run it continues)."""
        self.last[kind] = t
        self.next[kind] = (math.floor(t / self.interval[kind] + 1e-6) + 1) * self.interval[kind]

    def book_walls(self, t: float) -> None:
        """Wall samples up to t were written already (a run continued in place)."""
        self.wall_last[:] = t
        self.wall_next = (np.floor(t / self.wall_interval + 1e-6) + 1) * self.wall_interval

    def wall_due(self, t: float, final: bool = False) -> np.ndarray | None:
        """Which wall sensors record at t (None: none); books them and sets their next times."""
        if not len(self.wall_interval):
            return None
        due = ((t + self.eps >= self.wall_next) | final) & (t > self.wall_last + self.eps)
        if not due.any():
            return None
        self.wall_last[due] = t
        self.wall_next[due] = (np.floor(t / self.wall_interval[due] + 1e-6) + 1) * self.wall_interval[due]
        return due

    def drop_profiles_until(self, t: float) -> None:
        self.profile_times = [p for p in self.profile_times if p > t + self.eps]

    def next_time(self) -> float:
        """The next time the loop must land on (the step's dt is capped to reach it)."""
        walls = [float(self.wall_next.min())] if len(self.wall_next) else []
        return min([self.next["gauge"], self.next["snapshot"], self.end] + self.profile_times[:1] + walls)

    def reached(self, t: float) -> bool:
        return t + self.eps >= self.next_time()

    def due(self, kind: str, t: float, final: bool = False) -> bool:
        """Whether `kind` ("gauge" or "snapshot") is to be recorded at t; if so, books it and sets the next time."""
        if not ((t + self.eps >= self.next[kind] or final) and t > self.last[kind] + self.eps):
            return False
        self.last[kind] = t
        self.next[kind] = (math.floor(t / self.interval[kind] + 1e-6) + 1) * self.interval[kind]
        return True

    def profile_due(self, t: float) -> bool:
        """Whether a profile is to be recorded at t: t has reached one or more profile times (one record, now)."""
        due = False
        while self.profile_times and t + self.eps >= self.profile_times[0]:
            self.profile_times.pop(0)
            due = True
        return due

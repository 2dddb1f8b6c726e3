"""Wall-pressure sensors ([[wall_probes]]): the pressure the fluid exerts on a wall face, averaged over the
sensor's area, sampled at a rate of its own.

Extrapolation to the face. Each sensor point x_f on the face is read at x_s = x_f + d n, d (`offset`, default h)
into the fluid along the face's normal n: the Shepard-normalised fluid pressure p~(x_s) = sum_j p_j V_j W /
sum_j V_j W (the interpolation of the probes), carried to the face with the hydrostatic head,
    p(x_f) = p~(x_s) + rho0 g . (x_f - x_s) = p~(x_s) - rho0 d (g . n).
Why not the mirror-point fit that mDBC computes (effects/mirror_boundary.py): it exists only with that boundary,
sits on wall-particle positions (a sensor between them needs an interpolation of the wall particles' values) and
its linear extrapolation amplifies the particle noise that is the impact trace's main defect (issue 27); with DBC
the fluid stands ~1.4 dx off the face, so a point one smoothing length out still has a fluid support while one on
the face averages the few particles that reach into the gap. The head term is exact at rest (the test tank) and
the dynamic part of the pressure is taken as uniform over d (an O(d dp/dn) error, small against the impact
pressure's rise time, which spans many d).

Area. The face points are the centres of equal segments (2-D) or of a square grid clipped to the disc (3-D) of
the sensor's diameter, spacing <= dx/2, equal weights: the mean over the sensor's face. A dry point (fluid weight
sum <= 1e-3, as for probes) reads 0 Pa, so a sensor half in air reads the mean over its wet and dry parts.

Filter. The companion trace is a centred moving average over `filter_window` of the sensor's own raw samples (a
window truncated at the ends of the record), computed on the host when gauges.nc is written (io/filters.py)."""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from scourhpc.model import Model

WET = 1.0e-3  # fluid weight sum below which a point is dry (recorders.py probes use the same)


def tangents(normal: np.ndarray) -> np.ndarray:
    """Orthonormal tangent vectors of a face with unit normal n: (1, 2) in 2-D, (2, 3) in 3-D."""
    n = np.asarray(normal, np.float64)
    if len(n) == 2:
        return np.array([[-n[1], n[0]]])
    a = np.eye(3)[int(np.argmin(np.abs(n)))]
    t1 = np.cross(n, a)
    t1 /= np.linalg.norm(t1)
    return np.array([t1, np.cross(n, t1)])


def sensor_points(position, normal, diameter: float, offset: float, spacing: float) -> tuple[np.ndarray, np.ndarray,
                                                                                               np.ndarray]:
    """(face points (k, dim), sample points (k, dim), weights (k,), summing to 1) of one sensor (module docstring)."""
    x0 = np.asarray(position, np.float64)
    n = np.asarray(normal, np.float64)
    t = tangents(n)
    m = max(1, math.ceil(diameter / spacing - 1e-9)) if diameter > 0 else 1
    c = (np.arange(m) + 0.5) / m * diameter - 0.5 * diameter
    if len(x0) == 2:
        uv = c[:, None]
    else:
        u, v = np.meshgrid(c, c, indexing="ij")
        uv = np.stack([u.ravel(), v.ravel()], 1)
        keep = np.hypot(uv[:, 0], uv[:, 1]) <= 0.5 * diameter + 1e-12 * max(diameter, 1.0)
        uv = uv[keep] if keep.any() else np.zeros((1, 2))
    face = x0[None, :] + uv @ t
    return face, face + offset * n[None, :], np.full(len(face), 1.0 / len(face))


def face_pressure(sums: np.ndarray, rho0: float, gravity, normal, offset: float) -> np.ndarray:
    """p(x_f) of the module docstring from the point sums (..., 4) of kernels/sampling.py point_sums at x_s."""
    s = np.asarray(sums, np.float64)
    fluid = s[..., 0] + s[..., 1]
    head = -rho0 * offset * float(np.dot(np.asarray(gravity, np.float64), np.asarray(normal, np.float64)))
    return np.where(fluid > WET, s[..., 3] / np.maximum(fluid, 1e-30) + head, 0.0)


class WallSensors:
    """The scene's wall sensors on the model's device: `sample` launches one kernel into the next slot of a
    device buffer (no host read); `drain` reads the buffer once and turns it into sensor pressures."""

    CAPACITY = 256  # samples between host reads

    def __init__(self, model: Model, capacity: int | None = None):
        from scourhpc.kernels.wall_sampling import sample_wall_points  # compiled only for scenes with sensors

        self._kernel = sample_wall_points
        s = model.scene
        self.model = model
        self.capacity = capacity or self.CAPACITY
        liquids = [k for k, p in enumerate(s.phases) if p.kind == "liquid"] or [0]
        self.rho0 = float(model.table.rho0[liquids[0]])  # the head term's density: the (first) liquid's
        spacing = 0.5 * s.dx
        faces, samples, groups, weights = [], [], [], []
        for k, w in enumerate(s.wall_probes):
            f, x, wt = sensor_points(w.position, w.normal, w.diameter, w.offset, spacing)
            faces.append(f)
            samples.append(x)
            weights.append(wt)
            groups.append(np.full(len(f), k))
        self.n_sensors = len(s.wall_probes)
        self.samples = np.concatenate(samples)
        self.group = np.concatenate(groups)
        self.n_points = len(self.samples)
        # (points, sensors) matrix of the area weights: sensor mean = point pressures @ avg
        self.avg = np.zeros((self.n_points, self.n_sensors))
        self.avg[np.arange(self.n_points), self.group] = np.concatenate(weights)
        self.normals = np.array([w.normal for w in s.wall_probes], np.float64)
        self.offsets = np.array([w.offset for w in s.wall_probes], np.float64)
        p = np.zeros((self.n_points, 3))
        p[:, : s.dim] = self.samples
        self.points = wp.array((p - model.origin).astype(np.float32), dtype=wp.vec3, device=model.device)
        self.buf = wp.zeros((self.capacity, self.n_points), dtype=wp.vec4, device=model.device)
        self.slot = 0
        self.times: list[float] = []
        self.due: list[np.ndarray] = []
        self.owned: list[np.ndarray | None] = []

    def owners(self) -> np.ndarray | None:
        """Which points this process sums (None: all; the MPI recorders decide by slab at the sample time)."""
        return None

    def reduce(self, sums: np.ndarray) -> np.ndarray:
        """This process's sums (n_slots, n_points, 4) -> the run's (identity: one process)."""
        return sums

    def sample(self, t: float, due: np.ndarray, state, starts) -> tuple[np.ndarray, np.ndarray] | None:
        """Queue a sample of every sensor at t (`due`: which sensors record it); returns drain() when the buffer
        is full, else None."""
        m = self.model
        wp.launch(self._kernel, self.n_points, inputs=[self.points, state.pos, state.vel, state.phase, starts,
                                                        m.grid, m.sim, m.rows, self.slot],
                  outputs=[self.buf], device=m.device)
        self.times.append(float(t))
        self.due.append(np.asarray(due, bool).copy())
        self.owned.append(self.owners())
        self.slot += 1
        return self.drain() if self.slot == self.capacity else None

    def drain(self) -> tuple[np.ndarray, np.ndarray]:
        """(times (k,), pressures (k, n_sensors), NaN where a sensor was not due) of the queued samples."""
        k = self.slot
        if k == 0:
            return np.zeros(0), np.zeros((0, self.n_sensors))
        s = self.buf.numpy()[:k].astype(np.float64)
        for j, own in enumerate(self.owned):
            if own is not None:
                s[j] = np.where(own[:, None], s[j], 0.0)
        s = self.reduce(s)
        g = self.model.scene.gravity
        pts = np.empty((k, self.n_points))
        for c in range(self.n_sensors):
            sel = self.group == c
            pts[:, sel] = face_pressure(s[:, sel], self.rho0, g, self.normals[c], self.offsets[c])
        p = pts @ self.avg
        p = np.where(np.array(self.due), p, np.nan)
        t = np.array(self.times)
        self.slot = 0
        self.times, self.due, self.owned = [], [], []
        return t, p

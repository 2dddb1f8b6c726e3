"""Stability monitor: every `stability.check_every` steps one device reduction checks for non-finite values,
densities outside the band, particles outside the domain, a collapsing time step and energy growing without a
source. Particles beyond an open side are removed and counted. The state at the last passed check is kept on the
device, so a failed run leaves a snapshot that `scourhpc run --resume` starts from.

Spray. The density band is a check on the resolved flow. A detached blob of a few particles (spray thrown off a
lamella tip) has no resolved density: in droplet_impact2d run past its end time, six particles of a blob flying at
16 m/s passed through each other (the kernel gradient vanishes at r = 0), rose to +12 % and, flying apart, fell
to -24 %, which ended the run although the lamella was sound. So a particle outside the band with fewer than a
quarter of a full support's neighbours of its phase within 2h (7 in 2-D at h = 1.5 dx, 43 in 3-D at h = 1.73 dx;
a sheet two particles thick has 9 / 73, one particle thick 4 / 36) is counted as spray (run.json diagnostics:
`spray_out_of_band`, the most at any check) instead of failing the run. The count runs on the host, only when
the band is exceeded (a host copy of the state at each check while it is); the non-finite and time-step checks
still watch the spray.

The checks are written once for both solvers: every value a decision rests on goes through a combining hook
(`_combine`, `_total`, `_largest`, `_merge_worst`), the identity here; the MPI monitor (parallel/monitor.py)
makes them collectives, so every rank reaches the same decision at the same step."""

from __future__ import annotations

import copy
import math

import numpy as np
import warp as wp

from scourhpc.build import Particles
from scourhpc.kernels.reduce import REDUCE_THREADS, diagnostics
from scourhpc.scene import AXES


class Unstable(RuntimeError):
    """The stability monitor tripped; `diagnostic` says where and why."""

    def __init__(self, diagnostic: dict):
        super().__init__(diagnostic.get("message", "unstable"))
        self.diagnostic = diagnostic


REDUCE_OPS = ("sum", "max", "sum", "max", "sum", "sum", "sum")  # how each output of the `diagnostics` kernel combines
WORST = 10  # particles named in a diagnostic


def domain_exits(scene, table, h: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """(closed, open): masks of the moving particles in `h` (State.host() fields) beyond a closed side of the
    domain box, and beyond an open side (and no closed one). Walls at rest never count (a lattice node just past
    the box is not an exit); a moving wall (a lifted gate) past any side leaves the run as through an open one."""
    x = h["position"]
    mobile = table.mobile[h["phase"]] > 0.5
    moving_wall = ~mobile & np.any(h["velocity"] != 0.0, axis=1)
    gone = moving_wall & np.any((x < np.asarray(scene.domain_min)) | (x > np.asarray(scene.domain_max)), axis=1)
    out_any = np.zeros(len(x), bool)
    through_open = np.zeros(len(x), bool)
    for a in range(scene.dim):
        below, above = x[:, a] < scene.domain_min[a], x[:, a] > scene.domain_max[a]
        out_any |= below | above
        if f"{AXES[a]}-" in scene.open_sides:
            through_open |= below
        if f"{AXES[a]}+" in scene.open_sides:
            through_open |= above
    out_any &= mobile
    through_open &= mobile
    return out_any & ~through_open, through_open | gone


class Monitor:
    collective = False  # the MPI monitor: an Unstable raised here is raised by every rank at once

    def __init__(self, solver, particles: Particles | None = None):
        """`particles`: the whole initial set (the energy floor scales with the total mobile mass); by default
        the solver's own."""
        self.solver = solver
        sc = solver.scene
        self.cfg = sc.stability
        self.out = wp.zeros(len(REDUCE_OPS), dtype=wp.float64, device=solver.device)
        d = sc.dim
        lo = list(sc.domain_min) + [-1.0] * (3 - d)
        hi = list(sc.domain_max) + [1.0] * (3 - d)
        self.lo, self.hi = np.array(lo), np.array(hi)
        self.dt_floor = self.cfg.dt_floor
        self.e0: float | None = None
        # gravity along a periodic axis does work that -m g.x cannot book (x wraps): no energy budget then
        self.energy_check = not any(sc.gravity["xyz".index(a)] != 0.0 for a in sc.periodic)
        self.ke_scale = 0.0
        self.removed: dict[str, int] = {}
        self.removed_mass: dict[str, float] = {}
        self.spray_out_of_band = 0  # the most spray particles outside the density band at one check
        hd = sc.h / sc.dx
        full = math.pi * (2 * hd) ** 2 if sc.dim == 2 else 4.0 / 3.0 * math.pi * (2 * hd) ** 3
        self.spray_neighbours = int(0.25 * full)  # fewer neighbours of its phase within 2h: spray
        self.good: dict | None = None
        t = solver.model.table
        mob = t.kind < 2
        u_ref = float(np.max(t.c0)) / 10.0  # the speed scale of eq. 3.8
        ph = (solver.particles if particles is None else particles).phase
        m_tot = float(np.sum(t.mass[ph] * mob[ph]))
        self.ke_floor = 1e-4 * 0.5 * m_tot * u_ref**2

    # ---------------------------------------------------------------- combining hooks (identity: one process)
    def _combine(self, v: np.ndarray) -> np.ndarray:
        """The `diagnostics` kernel's outputs of this process -> over the whole run (REDUCE_OPS)."""
        return v

    def _total(self, a: np.ndarray) -> np.ndarray:
        """Per-process counts -> their sum over the run."""
        return a

    def _largest(self, x: float) -> float:
        return x

    def _merge_worst(self, cand: list[tuple[float, dict]]) -> list[dict]:
        """(speed, entry) candidates of this process, fastest first -> the WORST fastest of the run."""
        return [e for _, e in cand[:WORST]]

    # ------------------------------------------------------------------------------------------ reductions
    def reduce(self) -> dict[str, float]:
        s = self.solver
        st, m = s.state, s.model
        self.out.zero_()
        nt = max(1, min(st.n, REDUCE_THREADS))
        wp.launch(diagnostics, nt, inputs=[st.vel, st.pos, st.posd, st.phase, m.rows, m.sim.gravity,
                                           wp.vec3d(*self.lo), wp.vec3d(*self.hi), st.n, nt],
                  outputs=[self.out], device=s.device)
        ke, u2, bad, dev, pe, outside, ei = (float(v) for v in self._combine(self.out.numpy().astype(np.float64)))
        return {"kinetic_energy": ke, "max_speed": math.sqrt(max(u2, 0.0)), "non_finite": int(bad),
                "max_density_deviation": dev, "potential_energy": pe, "outside": int(outside),
                "internal_energy": ei, "spray_out_of_band": self.spray_out_of_band}

    # --------------------------------------------------------------------------------------------- checks
    def check(self, final: bool = False) -> dict[str, float]:
        """Raise Unstable on the first failed check; otherwise keep this state as the last good one."""
        d = self.reduce()
        if d["non_finite"]:
            self._fail("non_finite", f"non-finite values in {d['non_finite']} particle(s)",
                       lambda h: ~np.all(np.isfinite(np.c_[h["position"], h["velocity"], h["density"],
                                                           h["pressure"]]), axis=1))
        if d["outside"]:
            self._remove_outflow()
            d = self.reduce()
        if d["max_density_deviation"] > self.cfg.density_band:
            resolved, n_spray = self._outside_band()
            self.spray_out_of_band = max(self.spray_out_of_band, n_spray)
            worst = self._largest(float(np.max(np.abs(resolved), initial=0.0)))
            if worst > self.cfg.density_band:
                self._fail("density_band", f"density departs from rho0 by {100 * worst:.1f} % (band "
                           f"{100 * self.cfg.density_band:.0f} %, stability.density_band)",
                           lambda h: np.abs(resolved) > self.cfg.density_band)
        e = d["kinetic_energy"] + d["potential_energy"] + d["internal_energy"]
        if self.e0 is None:
            self.e0 = e
        self.ke_scale = max(self.ke_scale, d["kinetic_energy"], self.ke_floor)
        if self.energy_check and e - self.e0 > self.cfg.energy_growth * self.ke_scale:
            self._fail("energy_growth", f"kinetic + potential + internal energy grew by {e - self.e0:.4g} J (allowed "
                       f"{self.cfg.energy_growth:g} x {self.ke_scale:.4g} J, stability.energy_growth) without a source",
                       lambda h: np.linalg.norm(h["velocity"], axis=1) >= 0.5 * d["max_speed"])
        if not final:
            self.save_good()
        return d

    def _outside_band(self) -> tuple[np.ndarray, int]:
        """(rho / rho0 - 1 of every particle, 0 where it is in the band or spray; the spray count of the run)."""
        s = self.solver
        t = s.model.table
        h = s.state.host()
        x, ph = h["position"], h["phase"]
        dev = np.where(t.mobile[ph] > 0, h["density"] / t.rho0[ph] - 1.0, 0.0)
        resolved = np.abs(dev) > self.cfg.density_band
        r = 2.0 * s.scene.h
        n_spray = 0
        for k in np.nonzero(resolved)[0]:  # few: the band is rarely left
            near = np.all(np.abs(x - x[k]) < r, axis=1) & (ph == ph[k])
            if np.sum(np.sum((x[near] - x[k]) ** 2, axis=1) < r * r) - 1 < self.spray_neighbours:
                resolved[k] = False
                n_spray += 1
        return np.where(resolved, dev, 0.0), int(self._total(np.array([float(n_spray)]))[0])

    def check_dt(self, dt: float, limit: str) -> None:
        if self.dt_floor == 0.0 and math.isfinite(dt) and dt > 0:
            self.dt_floor = 1e-3 * dt  # relative to the first step
        if not dt >= self.dt_floor and limit != "output time":
            self.check(final=True)  # a NaN upstream collapses dt: report the non-finite particles, not the symptom
            def fast(h):
                u = np.linalg.norm(h["velocity"], axis=1)
                return u >= 0.5 * self._largest(float(np.max(u, initial=0.0)))
            self._fail("dt_floor", f"time step {dt:.3g} s fell below the floor {self.dt_floor:.3g} s "
                       f"(limited by the {limit} criterion; stability.dt_floor)", fast)

    def _fail(self, check: str, message: str, select) -> None:
        s = self.solver
        h = s.state.host()
        sel = np.nonzero(select(h))[0]
        speed = np.nan_to_num(np.linalg.norm(h["velocity"], axis=1), nan=np.inf)
        sel = sel[np.argsort(-speed[sel])][:WORST]
        cand = [(float(speed[k]), {"id": int(h["id"][k]), "phase": s.model.table.names[int(h["phase"][k])],
                                   "position": h["position"][k].tolist(), "velocity": h["velocity"][k].tolist(),
                                   "density": float(h["density"][k]), "pressure": float(h["pressure"][k])})
                for k in sel]
        good = None if self.good is None else {"step": self.good["step"], "time": self.good["time"]}
        e = Unstable({"message": message, "check": check, "step": s.step_count, "time": s.time,
                      "worst": self._merge_worst(cand), "last_good": good})
        e.collective = self.collective
        raise e

    # ------------------------------------------------------------------------------------ open-side outflow
    def _remove_outflow(self) -> None:
        """Particles beyond an open side leave the run (counted per phase); beyond a closed side is a failure."""
        s = self.solver
        h = s.state.host()
        table = s.model.table
        closed, through_open = domain_exits(s.scene, table, h)
        n_closed = int(self._total(np.array([float(closed.sum())]))[0])
        if n_closed:
            self._fail("left_domain", f"{n_closed} particle(s) left the domain through a closed side "
                       "(add the side to domain.open if it is an outlet)", lambda hh: closed)
        gone = self._total(np.bincount(h["phase"][through_open], minlength=table.n).astype(np.float64))
        names = table.names
        for k in np.nonzero(gone)[0]:
            c = int(gone[k])
            self.removed[names[k]] = self.removed.get(names[k], 0) + c
            self.removed_mass[names[k]] = self.removed_mass.get(names[k], 0.0) + c * float(table.mass[k])
        x = h["position"]
        keep = ~through_open
        st = s.state
        yielded = st.yielded.numpy()[: st.n][keep] if "yielded" in s.model.fields.full else None
        anchor = h["plug_anchor"][keep] if "plug_anchor" in h else None
        parts = Particles(position=x[keep], velocity=h["velocity"][keep], density=h["density"][keep],
                          phase=h["phase"][keep], id=h["id"][keep], mirror=h["wall_mirror"][keep],
                          yielded=yielded, anchor=anchor,
                          velocity_half=h["velocity_half"][keep] if "velocity_half" in h else None,
                          density_half=h["density_half"][keep] if "density_half" in h else None)
        st.load(parts)  # flags and path lengths go with the particles that stay
        s.neighbours()

    # ------------------------------------------------------------------------------------------ last good
    def _fields(self) -> tuple[str, ...]:
        return tuple(self.solver.state.fields)  # every array that travels with the particles (ghost flags too)

    def save_good(self) -> None:
        s = self.solver
        st = s.state
        if self.good is None or self.good["capacity"] != st.capacity:
            self.good = {"capacity": st.capacity,
                         "arrays": {f: wp.empty_like(getattr(st, f)) for f in self._fields()}}
        for f in self._fields():
            wp.copy(self.good["arrays"][f], getattr(st, f))
        self.good.update(n=st.n, step=s.step_count, time=s.time)

    def write_last_good(self, run_dir) -> str | None:
        """Snapshot of the last state that passed every check (resume from it with --resume): a shallow copy of
        the State holding the saved arrays, so the live state is left alone."""
        if self.good is None:
            return None
        s = self.solver
        view = copy.copy(s.state)
        for f in self._fields():
            setattr(view, f, self.good["arrays"][f])
        view.n = self.good["n"]
        return s.write_snapshot(run_dir, state=view, step=self.good["step"], t=self.good["time"])

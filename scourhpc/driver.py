"""The one run driver, for one process and for every rank of a slab decomposition alike: output schedule,
recorders, stability monitor (every stability.check_every steps), device steps, resume, stop signals, run.json
and snapshots. What differs under MPI goes through the solver's communication strategy (strategy.py): collective
decisions (the same t, the same global dt, the same stop on every rank), rank 0 alone writing files.

A stop signal ends the run after the current step with a snapshot and status 'interrupted' (lifecycle.py); under
MPI a signal that reached any rank stops every rank after the same step."""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

from scourhpc.io import Progress, RunInfo, latest_snapshot, prune_after, versions
from scourhpc.lifecycle import signal_name, stop_signals, utc_now
from scourhpc.monitor import Unstable
from scourhpc.plan import plan_flags
from scourhpc.recorders import OutputSchedule, Recorders
from scourhpc.scene import Scene


def run(solver, run_dir: Path, end_time: float | None, progress: bool, meta: dict, resume: dict | None) -> dict:
    """Run `solver` to `end_time` (default: the scene's), writing `run_dir`; returns the final run.json content.
    `meta`: extra run.json entries (provenance); `resume`: {"snapshot", "time", "step", "in_place"} of a resumed
    run (the caller has loaded its particles, time and step)."""
    with stop_signals() as flag:
        return _Run(solver, run_dir, end_time, progress, meta, resume).loop(flag)


class _Run:
    def __init__(self, solver, run_dir: Path, end_time: float | None, progress: bool, meta: dict,
                 resume: dict | None):
        s, com = solver.scene, solver.strategy
        self.solver, self.com, self.run_dir = solver, com, run_dir
        if com.root:
            run_dir.mkdir(parents=True, exist_ok=True)
        self.end = s.end_time if end_time is None else end_time
        m = solver.model
        self.info = RunInfo(run_dir, {
            "scene": s.raw, "scene_name": s.name, "versions": versions(), **com.run_info(solver),
            "effects": [{"name": e.name, "reason": e.reason} for e in m.effects],
            "plan": plan_flags(m.plan), "fast_math": bool(m.fast_math), "dx": s.dx, "h": s.h,
            "c0": dict(zip(m.table.names, m.table.c0.tolist())), "status": "running", "end_time": self.end, **meta,
            **_resume_meta(resume, solver), **com.decomposition_info()})
        self.write()
        self.rec = com.recorders(m, run_dir)
        self.sched = _schedule(s, self.end, solver.time, self.rec, resume, run_dir, root=com.root)
        self.shift_log: list[dict] = []
        self.bar = Progress(self.end, enabled=progress and com.root, log_interval_s=s.output.log_interval)
        self.wall0 = time.perf_counter()

    def write(self) -> None:
        if self.com.root:
            self.info.write()

    def wall(self) -> float:
        return time.perf_counter() - self.wall0

    def record(self, final: bool = False) -> None:
        sv, sched, rec, com = self.solver, self.sched, self.rec, self.com
        t = sv.time
        if sched.due("gauge", t, final):
            with com.timed("record"):
                rec.sample_gauges(t, sv.state, sv.cells.starts)
        walls = sched.wall_due(t, final)
        if walls is not None:
            with com.timed("record"):
                rec.sample_walls(t, walls, sv.state, sv.cells.starts)
        if sched.profile_due(t):
            with com.timed("record"):
                rec.sample_profiles(t, sv.state, sv.cells.starts)
        if sched.due("snapshot", t, final):
            sv.write_snapshot(self.run_dir)
            rec.flush()
            if sv.shifter is not None:  # issue 4: free-surface fraction and largest shift per output (collective)
                self.shift_log.append({"time": t, "step": sv.step_count, **com.shift_stats(sv.shifter)})
            self.info.update(steps=sv.step_count, simulated_time=t, wall_time=self.wall(),
                             time_per_pass=dict(sv.timer.total), shifting=self.shift_log or None)
            self.write()

    def fail(self, e: BaseException) -> None:
        """run.json `failed` with the message (and, under MPI, the rank that failed)."""
        sv = self.solver
        self.info.update(status="failed", steps=sv.step_count, simulated_time=sv.time, wall_time=self.wall(),
                         finished_utc=utc_now(), **self.com.failure_info(e))
        self.write()
        self.bar.close("failed")

    def loop(self, flag) -> dict:  # noqa: C901 - the run's one loop, read top to bottom
        sv, sched, com, info = self.solver, self.sched, self.com, self.info
        status, diag, stop = "completed", None, 0
        mass0 = sv._mass_by_phase()
        try:
            sv.neighbours()  # sample the initial state on sorted arrays
            self.record()
            sv.monitor.save_good()  # the initial state is the first good one
            every = sv.scene.stability.check_every
            next_check = (sv.step_count // every + 1) * every  # a resumed run checks at the same steps
            while sv.time < self.end * (1 - 1e-12):
                nxt = sched.next_time()
                pairs = sv.device_pairs(nxt, next_check - sv.step_count)
                if pairs:
                    sv.advance_on_device(pairs, nxt)
                else:
                    sv.step(t_cap=max(nxt - sv.time, 0.0) if nxt > sv.time else math.inf)
                if sv.step_count >= next_check:
                    sv.check_stable()
                    next_check = (sv.step_count // every + 1) * every
                if sched.reached(sv.time):
                    sv.neighbours()  # recorders search cells of the current positions
                    self.record()
                self.bar.update(sv.time, sv.dt, sv.step_count)
                stop = com.stop_requested(flag)
                if stop:
                    status = "interrupted"
                    break
            else:
                sv.check_stable(final=True)  # not at an interrupt: the final check may remove outflow
        except Unstable as e:
            if com.size > 1 and not getattr(e, "collective", False):
                # raised by one rank alone (a check inside the step): the others are blocked in MPI, so it ends
                # the job like any failure (exit 1, run.json failed with the diagnostic's message)
                self.info.update(status="failed", steps=sv.step_count, simulated_time=sv.time,
                                 wall_time=self.wall(), error=f"Unstable: {e}", failed_rank=0,
                                 diagnostic=e.diagnostic)
                self.write()
                raise RuntimeError(f"unstable on rank {com.rank}: {e}") from e
            status, diag = "unstable", e.diagnostic
            com.compact()  # no halos in a collective gather
            snap = sv.monitor.write_last_good(self.run_dir)
            if com.root:
                diag["last_good_snapshot"] = snap
        except BaseException as e:
            self.fail(e)
            raise
        finally:
            sv.timer.resolve()
        if status == "completed":
            sv.neighbours()
            self.record(final=True)
        elif status == "interrupted":
            # the state as the uninterrupted run has it after this step (same order too: the next step's sort
            # starts from it), so a resume continues bit for bit; no gauge sample, the schedule has none here
            snap = sv.write_snapshot(self.run_dir) if sched.last["snapshot"] != sv.time else None
            if com.root:
                info.update(interrupted={"signal": signal_name(stop), "utc": flag.utc or utc_now(),
                                         "step": sv.step_count, "simulated_time": sv.time,
                                         "snapshot": snap or latest_snapshot(self.run_dir)})
        self.rec.flush()
        mass1 = sv._mass_by_phase()
        wall = self.wall()
        final_diag = sv.diagnostics() if diag is None else None
        n_total = info.data["n_particles"]
        info.update(status=status, steps=sv.step_count, simulated_time=sv.time, wall_time=wall,
                    mass_initial=mass0, mass_final=mass1, outflow=dict(sv.monitor.removed),
                    outflow_mass=dict(sv.monitor.removed_mass), diagnostics=final_diag,
                    particle_steps_per_second=n_total * (sv.step_count - info.data.get("start_step", 0))
                    / max(wall, 1e-9), finished_utc=utc_now())
        com.final_info(sv, info)
        if diag is not None:
            info.update(diagnostic=diag)
        self.write()
        self.bar.close(status)
        return dict(info.data)


def _resume_meta(resume: dict | None, solver) -> dict:
    """run.json entries of the run's start: its first step and time, and the snapshot it continues."""
    out = {"start_step": int(solver.step_count), "start_time": float(solver.time)}
    if resume:
        out["resumed_from"] = {"snapshot": str(resume["snapshot"]), "time": float(resume["time"]),
                               "step": int(resume["step"]), "in_place": bool(resume.get("in_place"))}
    return out


def _schedule(scene: Scene, end: float, start: float, rec: Recorders, resume: dict | None, run_dir: Path,
              root: bool = True) -> OutputSchedule:
    """The output timetable; a run continued in place takes back its gauges and profiles up to the snapshot and
    records nothing twice (no gauge sample or snapshot at its start: the run it continues wrote them), so its
    files equal those of the run that was never stopped."""
    sched = OutputSchedule(scene.output, end, start=start, wall_intervals=[w.interval for w in scene.wall_probes])
    if resume and resume.get("in_place"):
        gone = prune_after(run_dir, start) if root else []
        if gone:
            print(f"scourhpc: {len(gone)} snapshot(s) after t = {start:.6g} s removed: the run continues from "
                  f"{resume['snapshot']}", file=sys.stderr)
        tg, tp = rec.continue_from(start)
        if tg is not None:
            sched.book("gauge", tg)
        if rec.last_wall is not None:
            sched.book_walls(rec.last_wall)
        if tp is not None:
            sched.drop_profiles_until(tp)
        sched.book("snapshot", start)
    return sched

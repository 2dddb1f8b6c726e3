"""Run sweep members: locally (one after another or N at a time), or as Slurm / PBS job arrays.

Every executor leaves the same member folders behind, so `collect` and the restart logic do not care how
members were run. A member is skipped when members.run_status() says 'completed'.
"""

from __future__ import annotations

import contextlib
import json
import os
import shlex
import shutil
import signal
import string
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

from scourhpc.sweep.members import Prepared, atomic_write, run_status
from scourhpc.sweep.spec import SweepError, SweepSpec

PACKAGE_ROOT = Path(__file__).resolve().parents[2]   # folder holding the scourhpc package
# how long a member may take to end its step and write its snapshot after a stop signal before SIGKILL
STOP_GRACE_S = float(os.environ.get("SCOURHPC_STOP_GRACE_S", "60"))
# batch templates: the stop signal comes this long before the walltime (time for a step and a snapshot), and an
# interrupted task resubmits itself at most this often
WARN_S = 300
MAX_RESUBMIT = 20


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")


def find_mpiexec(explicit: str | None = None) -> str | None:
    """mpiexec to launch multi-rank members: the given one, the one next to this Python (mpich wheel,
    venv), or the first on PATH."""
    if explicit:
        found = shutil.which(explicit)
        if not found:
            raise SweepError(f"mpiexec {explicit!r} not found")
        return found
    beside = Path(sys.executable).parent / "mpiexec"
    if beside.exists() and os.access(beside, os.X_OK):
        return str(beside)
    return shutil.which("mpiexec") or shutil.which("mpirun")


def resumable(member_dir: Path, status: str | None = None) -> bool:
    """Whether a member continues from its snapshot: a run stopped by a signal (walltime, the sweep's own
    interrupt) that wrote one. Any other rerun starts clean (its outputs may be partial or stale)."""
    from scourhpc.io import latest_snapshot

    status = run_status(member_dir) if status is None else status
    return status == "interrupted" and latest_snapshot(member_dir) is not None


def run_command(member_dir: Path, device: str, python: str, resume: bool = False) -> list[str]:
    """The `scourhpc run` command of one member (without the MPI launcher): it continues an interrupted run in
    place (--resume) or replaces what an earlier attempt left (--overwrite; the sweep's own files stay)."""
    d = Path(member_dir).resolve()
    how = ["--resume", str(d)] if resume else ["--overwrite"]
    return [python, "-m", "scourhpc", "run", str(d / "scene.toml"), "--out", str(d), "--device", device, *how]


def local_command(p: Prepared, python: str, mpiexec: str | None) -> list[str]:
    cmd = run_command(p.dir, p.member.device, python, resume=resumable(p.dir, p.previous))
    if p.member.ranks == 1:
        return cmd      # a singleton MPI process needs no launcher
    if mpiexec is None:
        raise SweepError(f"{p.member.name}: {p.member.ranks} ranks need mpiexec, none found "
                         f"(pass --mpiexec PATH)")
    return [mpiexec, "-n", str(p.member.ranks), *cmd]


def child_env() -> dict[str, str]:
    # members must import this scourhpc even when it is used from a source checkout
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(x for x in (str(PACKAGE_ROOT), env.get("PYTHONPATH")) if x)
    return env


@dataclass
class Outcome:
    name: str
    status: str           # run_status() after the attempt, or "timeout" / "interrupted"
    exit_code: int | None
    elapsed_s: float
    message: str = ""


def _last_line(path: Path) -> str:
    try:
        lines = [ln.strip() for ln in path.read_text(errors="replace").splitlines() if ln.strip()]
    except OSError:
        return ""
    return lines[-1][:300] if lines else ""


def _kill_group(proc: subprocess.Popen, grace_s: float = 10.0) -> None:
    # members run in their own session so mpiexec and all ranks go together
    for sig in (signal.SIGTERM, signal.SIGKILL):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return
        try:
            proc.wait(timeout=grace_s)
            return
        except subprocess.TimeoutExpired:
            continue


def run_local(prepared: list[Prepared], *, parallel: int = 1, walltime_s: float | None = None,
              python: str | None = None, mpiexec: str | None = None,
              log: Callable[[str], None] = print, poll_s: float = 0.2) -> list[Outcome]:
    """Run the members that need it, `parallel` at a time; failures are recorded, never raised.

    Each attempt writes <member>/attempt.json (command, times, exit code) and stdout.log / stderr.log.
    On KeyboardInterrupt or SIGTERM the running members are stopped (recorded as 'interrupted') and it
    raises KeyboardInterrupt;
    completed members stay completed, so rerunning the sweep continues where it stopped.
    """
    python = python or sys.executable
    todo = [p for p in prepared if p.to_run]
    if any(p.member.ranks > 1 for p in todo):
        mpiexec = find_mpiexec(mpiexec)
    commands = {p.member.name: local_command(p, python, mpiexec) for p in todo}
    env = child_env()
    queue = list(todo)
    running: dict[str, tuple[Prepared, subprocess.Popen, float, dict, list]] = {}
    outcomes: list[Outcome] = []
    total = len(todo)

    def finish(p: Prepared, proc: subprocess.Popen, t0: float, attempt: dict, status: str | None) -> None:
        elapsed = time.monotonic() - t0
        rc = proc.returncode
        status = status or run_status(p.dir)
        if status in ("completed", "missing", "running") and rc != 0 or status == "missing":
            # exit non-zero despite run.json, no run.json at all (input refused before the run began), or
            # a run.json left at 'running' by a crash: the member failed
            status = "failed"
        attempt.update(finished=_now(), exit_code=rc, elapsed_s=round(elapsed, 3), status=status)
        atomic_write(p.dir / "attempt.json", json.dumps(attempt, indent=1) + "\n")
        msg = "" if status == "completed" else _last_line(p.dir / "stderr.log")
        outcomes.append(Outcome(p.member.name, status, rc, elapsed, msg))
        tail = f": {msg}" if msg else ""
        log(f"[{len(outcomes)}/{total}] {p.member.name}: {status} (exit {rc}, {elapsed:.1f} s){tail}")

    # members run in their own sessions, so a stop signal to the sweep (scheduler, walltime warning USR1,
    # `timeout`, kill) must reach them explicitly: treat it like Ctrl-C, and pass it on (each member then ends
    # its step, writes a snapshot and is resumed by the next sweep)
    def _term(signum, frame):
        raise KeyboardInterrupt

    try:
        old_term = signal.signal(signal.SIGTERM, _term)
        old_usr1 = signal.signal(signal.SIGUSR1, _term)
        # also Ctrl-C explicitly: a sweep started from a background job inherits SIGINT ignored
        old_int = signal.signal(signal.SIGINT, _term)
    except ValueError:   # not the main thread: leave signals alone
        old_term = old_int = old_usr1 = None
    try:
        while queue or running:
            while queue and len(running) < parallel:
                p = queue.pop(0)
                cmd = commands[p.member.name]
                attempt = {"member": p.member.name, "command": cmd, "started": _now(), "status": "running",
                           "previous_status": p.previous}
                atomic_write(p.dir / "attempt.json", json.dumps(attempt, indent=1) + "\n")
                with open(p.dir / "stdout.log", "wb") as out, open(p.dir / "stderr.log", "wb") as err:
                    proc = subprocess.Popen(cmd, stdout=out, stderr=err, stdin=subprocess.DEVNULL, env=env,
                                            start_new_session=True)
                    # registered at once: a Ctrl-C from here on stops this member too
                    running[p.member.name] = (p, proc, time.monotonic(), attempt, cmd)
                attempt["pid"] = proc.pid
                atomic_write(p.dir / "attempt.json", json.dumps(attempt, indent=1) + "\n")
                log(f"start {p.member.name}: {shlex.join(cmd)}")
            time.sleep(poll_s)
            for name in list(running):
                p, proc, t0, attempt, _ = running[name]
                if proc.poll() is not None:
                    del running[name]
                    finish(p, proc, t0, attempt, None)
                elif walltime_s is not None and time.monotonic() - t0 > walltime_s:
                    _kill_group(proc)
                    del running[name]
                    (p.dir / "stderr.log").open("a").write(f"\nscourhpc sweep: walltime {walltime_s} s "
                                                           f"exceeded, member stopped\n")
                    finish(p, proc, t0, attempt, "timeout")
    except KeyboardInterrupt:
        for s in (signal.SIGTERM, signal.SIGINT, signal.SIGUSR1):  # a second signal must not cut the clean-up
            signal.signal(s, signal.SIG_IGN)
        for _, proc, _, _, _ in running.values():  # all at once: they write their snapshots side by side
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGTERM)
        for p, proc, t0, attempt, _ in running.values():
            _kill_group(proc, grace_s=STOP_GRACE_S)
            finish(p, proc, t0, attempt, "interrupted")
        raise
    finally:
        if old_term is not None:
            signal.signal(signal.SIGTERM, old_term)
            signal.signal(signal.SIGINT, old_int)
            signal.signal(signal.SIGUSR1, old_usr1)
    return outcomes


def local_script(prepared: list[Prepared], python: str | None = None, mpiexec: str | None = None) -> str:
    """A plain bash script with the commands the local executor would run (written by --dry-run)."""
    python = python or sys.executable
    todo = [p for p in prepared if p.to_run]
    if any(p.member.ranks > 1 for p in todo):
        mpiexec = find_mpiexec(mpiexec) or "mpiexec"
    lines = ["#!/bin/bash", "# Commands of the members still to run (scourhpc sweep --dry-run).",
             "# Each writes its run directory; rerunning `scourhpc sweep` skips completed ones.",
             f"export PYTHONPATH={shlex.quote(str(PACKAGE_ROOT))}${{PYTHONPATH:+:$PYTHONPATH}}", ""]
    for p in todo:
        cmd = shlex.join(local_command(p, python, mpiexec))
        d = shlex.quote(str(p.dir.resolve()))
        lines.append(f"{cmd} >{d}/stdout.log 2>{d}/stderr.log")
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------- batch job arrays (Slurm, PBS)

class JobTemplate(string.Template):
    """`{{name}}` placeholders, so the bash in the templates keeps its own `$VAR`s untouched."""

    delimiter = "{{"
    pattern = r"""
    \{\{(?:
      (?P<escaped>(?!))
      | \s*(?P<named>[a-z_][a-z0-9_]*)\s*\}\}
      | (?P<braced>(?!))
      | (?P<invalid>)
    )
    """


SCHEDULERS = {
    "slurm": {"template": "slurm_array.sh.tmpl", "submit": "sbatch", "launcher": "srun",
              "directive": "#SBATCH"},
    "pbs": {"template": "pbs_array.sh.tmpl", "submit": "qsub", "launcher": "mpirun -n {ranks}",
            "directive": "#PBS"},
}


def template_path(scheduler: str) -> Path:
    """The job template: $SCOURHPC_JOBS_DIR, else the repository's jobs/, else the packaged copy."""
    name = SCHEDULERS[scheduler]["template"]
    dirs = [os.environ.get("SCOURHPC_JOBS_DIR"), PACKAGE_ROOT / "jobs", Path(__file__).parent / "templates"]
    for d in dirs:
        if d and (Path(d) / name).is_file():
            return Path(d) / name
    raise SweepError(f"job template {name} not found (looked in {', '.join(str(d) for d in dirs if d)})")


def render(template: str, values: dict[str, str]) -> str:
    try:
        return JobTemplate(template).substitute(values)
    except (KeyError, ValueError) as e:
        raise SweepError(f"job template: bad or unknown placeholder {e}") from None


@dataclass
class BatchScript:
    path: Path
    members_file: Path
    members: list[str]
    ranks: int
    device: str
    submit: list[str]     # the command that submits it


def _array_groups(todo: list[Prepared]) -> dict[tuple[int, str], list[Prepared]]:
    # one array holds tasks of one shape; sweeps over ranks or device get one array per value
    groups: dict[tuple[int, str], list[Prepared]] = {}
    for p in todo:
        groups.setdefault((p.member.ranks, p.member.device), []).append(p)
    return groups


def render_batch(spec: SweepSpec, prepared: list[Prepared], out: Path, scheduler: str,
                 python: str | None = None) -> list[BatchScript]:
    """Write job-array script(s) and their members list(s) into the sweep folder; submit nothing."""
    if scheduler not in SCHEDULERS:
        raise SweepError(f"unknown scheduler {scheduler!r}")
    info = SCHEDULERS[scheduler]
    jobs = spec.jobs.for_scheduler(scheduler)
    template = template_path(scheduler).read_text()
    out = Path(out).resolve()
    log_dir = out / "logs"
    log_dir.mkdir(parents=True, exist_ok=True)
    python = jobs.python or python or sys.executable
    todo = [p for p in prepared if p.to_run]
    groups = _array_groups(todo)
    scripts: list[BatchScript] = []
    walltime = spec.walltime or "01:00:00"
    for (ranks, device), members in groups.items():
        suffix = "" if len(groups) == 1 else f"_r{ranks}_{device.replace(':', '')}"
        members_file = out / f"members{suffix}.txt"
        atomic_write(members_file, "".join(f"{p.dir.resolve()}\n" for p in members))
        n = len(members)
        array = f"0-{n - 1}" + (f"%{jobs.max_concurrent}" if jobs.max_concurrent else "")
        if scheduler == "pbs":
            # PBS Pro refuses one-element arrays; a single member runs as a plain job with index 0
            array_directive = f"#PBS -J 0-{n - 1}" if n > 1 else "# one member: a plain job, not an array"
        else:
            array_directive = f"#SBATCH --array={array}"
        # replace, not str.format: a launcher may hold shell ${VARS}
        launcher = (jobs.launcher or info["launcher"]).replace("{ranks}", str(ranks))
        values = {
            "job_name": f"{spec.name}{suffix}",
            "array_directive": array_directive,
            "array_size": str(n),
            "ntasks": str(ranks),
            "walltime": walltime,
            "log_dir": shlex.quote(str(log_dir)),
            "members_file": shlex.quote(str(members_file)),
            "python": shlex.quote(python),
            "device": shlex.quote(device),
            "launcher": launcher,
            "pythonpath": shlex.quote(str(PACKAGE_ROOT)),
            "directives": "\n".join(f"{info['directive']} {d}" for d in jobs.directives),
            "gpu_directive": (f"#SBATCH --gpus-per-task={jobs.gpus_per_task}" if jobs.gpus_per_task
                              else "# no GPUs requested ([jobs] gpus_per_task)"),
            "ngpus": f":ngpus={ranks * jobs.gpus_per_task}" if jobs.gpus_per_task else "",
            "setup": "\n".join(jobs.setup) if jobs.setup else "# (no setup lines: [jobs] setup = [...])",
            "sweep_dir": shlex.quote(str(out)),
        }
        path = out / f"{scheduler}_array{suffix}.sh"
        values.update(script=shlex.quote(str(path)), warn_s=str(WARN_S), max_resubmit=str(MAX_RESUBMIT))
        text = render(template, values)
        atomic_write(path, text)
        path.chmod(0o755)
        scripts.append(BatchScript(path=path, members_file=members_file,
                                   members=[p.member.name for p in members], ranks=ranks, device=device,
                                   submit=[info["submit"], str(path)]))
    return scripts


def submit_batch(scripts: list[BatchScript], scheduler: str, *, dry_run: bool = False,
                 log: Callable[[str], None] = print) -> int:
    """Submit with sbatch/qsub when found on PATH, else print the exact command. Returns an exit code."""
    tool = SCHEDULERS[scheduler]["submit"]
    found = shutil.which(tool)
    rc = 0
    for s in scripts:
        cmd = shlex.join(s.submit)
        if dry_run or not found:
            why = "dry run" if dry_run else f"{tool} not found on PATH"
            log(f"{why}; submit {len(s.members)} member(s) with:\n  {cmd}")
            continue
        res = subprocess.run([found, *s.submit[1:]], capture_output=True, text=True, cwd=s.path.parent)
        if res.returncode != 0:
            log(f"{tool} failed (exit {res.returncode}): {res.stderr.strip() or res.stdout.strip()}")
            rc = 1
        else:
            log(f"submitted {s.path.name} ({len(s.members)} member(s)): {res.stdout.strip()}")
    return rc

"""How a run starts and ends on a batch system: stop signals, the run directory's ownership, provenance.

Stop signals. SIGTERM (walltime, scancel, pre-emption), SIGUSR1 (the warning a job template asks for before the
walltime: `#SBATCH --signal=B:USR1@300`) and SIGINT (Ctrl-C) only raise a flag; the time loop finishes the step
it is in, writes a snapshot, flushes gauges and profiles, marks run.json `interrupted` and the CLI exits with
EXIT_INTERRUPTED. `scourhpc run SCENE --resume RUN` continues it, in place. A second Ctrl-C stops at once.

Run directories. A run writes only into an empty `--out` (the scene file it runs may sit there), or into one it
may clear (`--overwrite`: the outputs a run owns, OWNED, are removed; anything else is left) or continue
(`--resume RUN` with RUN as the output: gauges, profiles and snapshots continue where the snapshot is).
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import sys
import threading
from collections.abc import Iterator
from datetime import UTC, datetime
from pathlib import Path
from typing import TextIO

EXIT_INTERRUPTED = 4
STOP_SIGNALS = tuple(getattr(signal, n) for n in ("SIGTERM", "SIGUSR1", "SIGINT") if hasattr(signal, n))
# what a run writes into its directory (and --overwrite removes); a sweep's member.json, attempt.json,
# stdout.log and stderr.log are the sweep's
OWNED_FILES = ("run.json", "run.log", "scene.toml", "gauges.nc", "profiles.nc", "bed.nc")
OWNED_DIRS = ("particles",)


def utc_now() -> str:
    """ISO 8601 UTC time to the second, e.g. 2026-12-21T19:05:00Z."""
    return datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ")


class StopFlag:
    """Set by a stop signal; read by the time loop after each step (the MPI loop shares it collectively)."""

    def __init__(self) -> None:
        self.signum = 0
        self.utc: str | None = None

    def __bool__(self) -> bool:
        return self.signum != 0

    @property
    def name(self) -> str:
        return signal.Signals(self.signum).name if self.signum else ""

    def request(self, signum: int, frame=None) -> None:
        if self.signum:
            if signum == signal.SIGINT:  # a second Ctrl-C: the user does not want to wait for the snapshot
                raise KeyboardInterrupt
            return  # e.g. the walltime's SIGTERM after the USR1 warning: already stopping
        self.signum, self.utc = int(signum), utc_now()

    def clear(self) -> None:
        self.signum, self.utc = 0, None


STOP = StopFlag()


@contextlib.contextmanager
def stop_signals(flag: StopFlag = STOP) -> Iterator[StopFlag]:
    """Turn the stop signals into `flag` for the duration (main thread only; elsewhere nothing changes)."""
    flag.clear()
    if threading.current_thread() is not threading.main_thread():
        yield flag
        return
    old = {s: signal.signal(s, flag.request) for s in STOP_SIGNALS}
    try:
        yield flag
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def signal_name(signum: int) -> str:
    try:
        return signal.Signals(int(signum)).name
    except ValueError:
        return f"signal {signum}"


# ------------------------------------------------------------------------------------- run directories
def foreign_entries(out: Path, scene_file: Path | None) -> list[str]:
    """What makes `out` non-empty for a new run: every entry except the scene file being run."""
    if not out.is_dir():
        return []
    keep = scene_file.resolve() if scene_file is not None and scene_file.is_file() else None
    return sorted(e.name for e in out.iterdir() if keep is None or e.resolve() != keep)


def clear_owned(out: Path, scene_file: Path | None) -> list[str]:
    """--overwrite: remove the outputs a run owns (never the scene file being run); returns what went."""
    keep = scene_file.resolve() if scene_file is not None and scene_file.is_file() else None
    gone = []
    for name in OWNED_FILES:
        p = out / name
        if p.is_file() and p.resolve() != keep:
            p.unlink()
            gone.append(name)
    for name in OWNED_DIRS:
        p = out / name
        if p.is_dir():
            shutil.rmtree(p)
            gone.append(name + "/")
    for p in out.glob(".*.tmp-*"):  # temporaries a killed run left behind (io/atomic.py)
        with contextlib.suppress(OSError):
            p.unlink()
    return gone


# ------------------------------------------------------------------------------------------- provenance
def git_commit(path: Path | None = None) -> str | None:
    """The commit of the checkout holding the package (with '-dirty' for local changes); None if unknown."""
    where = Path(path or Path(__file__).resolve().parent)
    try:
        sha = subprocess.run(["git", "-C", str(where), "rev-parse", "--show-toplevel", "HEAD"], capture_output=True,
                             text=True, timeout=5)
        if sha.returncode != 0:
            return None
        top, head = sha.stdout.strip().splitlines()[:2]
        if path is None and Path(top).resolve() != where.parent:  # installed inside some other repository
            return None
        sha.stdout = head
        dirty = subprocess.run(["git", "-C", str(where), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=5)
        return sha.stdout.strip() + ("-dirty" if dirty.returncode == 0 and dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):  # no git, or a hung file system: not worth failing a run
        return None


def provenance(argv: list[str]) -> dict:
    """run.json's record of how the run was started."""
    import shlex

    from scourhpc import __version__

    return {"command": shlex.join(["scourhpc", *argv]), "argv": list(getattr(sys, "orig_argv", sys.argv)),
            "cwd": os.getcwd(), "started_utc": utc_now(), "scourhpc_version": __version__,
            "git_commit": git_commit()}


class Tee:
    """A text stream that also writes to a log file (run.log holds what the console showed). A redrawn
    progress bar ('\\r...') is left out of the log: its final line is printed plainly at the end."""

    def __init__(self, stream: TextIO, log: TextIO):
        self.stream, self.log = stream, log

    def write(self, s: str) -> int:
        n = self.stream.write(s)
        if not s.startswith("\r"):
            with contextlib.suppress(OSError, ValueError):
                self.log.write(s)
                self.log.flush()
        return n

    def flush(self) -> None:
        self.stream.flush()

    def isatty(self) -> bool:
        return self.stream.isatty()

    def fileno(self) -> int:
        return self.stream.fileno()

    def __getattr__(self, name: str):
        return getattr(self.stream, name)


@contextlib.contextmanager
def console_log(path: Path | None) -> Iterator[None]:
    """Copy stdout and stderr into `path` (appended: a resumed run adds to its log) while the block runs."""
    if path is None:
        yield
        return
    try:
        log = open(path, "a", encoding="utf-8")
    except OSError:  # a read-only run directory fails later with a clear message; no log is no reason to stop
        yield
        return
    old = sys.stdout, sys.stderr
    sys.stdout, sys.stderr = Tee(old[0], log), Tee(old[1], log)
    try:
        yield
    finally:
        sys.stdout, sys.stderr = old
        log.close()


def prepare_run_dir(out: Path, scene_raw: dict, scene_file: Path | None, *, overwrite: bool,
                    in_place: bool) -> None:
    """Make `out` ready for a run, or refuse (SceneError: exit 2) where its outputs would mix with another
    run's; then write the resolved scene as out/scene.toml (`scourhpc run out/scene.toml` reruns it)."""
    import tomli_w

    from scourhpc.io.atomic import atomic_write
    from scourhpc.scene import SceneError

    if in_place and overwrite:
        raise SceneError(f"--overwrite and --resume {out} exclude each other: --resume continues the run in "
                         f"{out}, --overwrite would delete it first")
    if not in_place:
        found = foreign_entries(out, scene_file)
        if found and not overwrite:
            shown = ", ".join(found[:4]) + (", ..." if len(found) > 4 else "")
            raise SceneError(f"--out {out} is not empty ({shown}): add --overwrite to replace its outputs, or "
                             f"--resume {out} to continue the run in it")
        if found:
            clear_owned(out, scene_file)
    try:
        out.mkdir(parents=True, exist_ok=True)
        target = out / "scene.toml"
        # the scene file being run stays as the user wrote it (a sweep member's scene.toml, for one)
        if scene_file is None or not scene_file.is_file() or target.resolve() != scene_file.resolve():
            text = "# the resolved scene of this run: `scourhpc run <this file>` runs it again\n"
            with atomic_write(target, "w") as tmp:
                Path(tmp).write_text(text + tomli_w.dumps(scene_raw), encoding="utf-8")
    except OSError as e:
        raise SceneError(f"--out {out}: cannot write there ({e.strerror or e})") from None


def resolved_raw(scene) -> dict:
    """The scene as it runs (end time included; profile times past it dropped: the run skips them)."""
    import copy

    raw = copy.deepcopy(scene.raw)
    raw.setdefault("scene", {})["end_time"] = scene.end_time
    out = raw.get("output")
    if isinstance(out, dict) and isinstance(out.get("profile_times"), list):
        out["profile_times"] = [t for t in out["profile_times"] if t <= scene.end_time * (1 + 1e-12)]
    return raw


def prepare_out(out: Path, scene, scene_arg: str | Path | None, resume: dict | None, overwrite: bool) -> None:
    """prepare_run_dir for a run of `scene` (loaded from `scene_arg`, a built-in name or a file)."""
    scene_file = Path(scene_arg) if scene_arg is not None and Path(scene_arg).is_file() else None
    prepare_run_dir(out, resolved_raw(scene), scene_file, overwrite=overwrite,
                    in_place=bool(resume and resume["in_place"]))

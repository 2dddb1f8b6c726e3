"""A run's last word when its process cannot say it: `python -m scourhpc.watch RUN_DIR PID`.

A process killed with SIGKILL (the out-of-memory killer, `kill -9`, or mpiexec taking the job down after one rank
died) runs no handler, so its run.json would say "running" for ever. The CLI starts this small watcher beside
the run (serial: the run's process; under MPI: rank 0's), in a session of its own so that the job's kill does
not reach it. It polls the process; once it is gone and run.json still says "running", it marks the run
`failed`, with the time and what is known. A run that ends by itself has written its final status already,
and the watcher leaves it alone.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

POLL_S = 0.2
_STARTED: list[subprocess.Popen] = []


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    # a zombie (exited, not yet reaped by its parent) is gone for our purpose
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return True


def mark_failed(run_dir: Path) -> bool:
    """run.json 'running' -> 'failed' (atomically); False where there is none or it already has an end."""
    from scourhpc.io.atomic import write_json_atomic
    from scourhpc.lifecycle import utc_now

    path = run_dir / "run.json"
    try:
        info = json.loads(path.read_text())
    except (OSError, ValueError):
        return False
    if info.get("status") != "running":
        return False
    ranks = int(info.get("ranks") or 1)
    who = "rank 0's process" if ranks > 1 else "the run's process"
    info.update(status="failed", finished_utc=utc_now(),
                error=f"{who} ended without a final status: killed (SIGKILL, out of memory)"
                      + (", or the job was taken down after a rank was lost or stopped answering" if ranks > 1 else "")
                      + "; the last snapshot in particles/ is the state to resume from",
                failed_by="watcher")
    write_json_atomic(path, info)
    return True


def start(run_dir: Path, pid: int | None = None) -> subprocess.Popen | None:
    """Start the watcher of process `pid` (default: this one) for `run_dir`; None where it cannot start."""
    try:
        p = subprocess.Popen([sys.executable, "-m", "scourhpc.watch", str(run_dir), str(pid or os.getpid())],
                             stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                             start_new_session=True, close_fds=True)
        _STARTED.append(p)  # kept: it outlives its Popen's owner on purpose
        return p
    except OSError:
        return None  # a run without a watcher still runs; only a SIGKILL would leave it "running"


def status(run_dir: Path) -> tuple[str | None, float]:
    """run.json's status and modification time (None, 0 where there is none yet)."""
    path = run_dir / "run.json"
    try:
        return json.loads(path.read_text()).get("status"), path.stat().st_mtime
    except (OSError, ValueError):
        return None, 0.0


def main(argv: list[str]) -> int:
    run_dir, pid = Path(argv[0]), int(argv[1])
    t0 = time.time()
    # a run.json left by an earlier run (a resume in place) says nothing about this one: a final status counts
    # once this run has said "running", or was written after the watcher started (a run shorter than a poll)
    seen_running = False
    n = 0
    while alive(pid):
        time.sleep(POLL_S)
        n += 1
        if n % 5 == 0:  # once a second: a run that has ended by itself needs no watcher
            st, mtime = status(run_dir)
            if st == "running":
                seen_running = True
            elif st is not None and (seen_running or mtime > t0):
                return 0
    time.sleep(POLL_S)  # a final write in flight (the atomic rename) lands first
    mark_failed(run_dir)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))

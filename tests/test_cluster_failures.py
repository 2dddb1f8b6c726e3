"""How a job ends when a process is killed outright or stops answering (issue 24, item 5).

Under `mpiexec -n 2`: kill -9 of one rank ends the job non-zero within 30 s with run.json `failed` (the watcher,
scourhpc/watch.py, writes it: nothing in a SIGKILLed process can); a rank that stops answering (injected with
SCOURHPC_FAULT=hang:STEP:RANK) is found by the watchdog of parallel/comm.py, which names it in run.json. Serial:
a SIGKILLed run is marked failed too.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from scourhpc import watch

sys.path.insert(0, str(Path(__file__).resolve().parent / "stability"))
from stab_common import mpi_ready, mpiexec  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
LONG = ["dambreak2d", "--end-time", "5.0", "--device", "cpu", "--no-progress"]


mpi = pytest.mark.skipif(not mpi_ready(), reason="needs mpi4py and an mpiexec (pip install mpich)")


def _env(extra: dict[str, str] | None = None) -> dict[str, str]:
    e = {k: v for k, v in os.environ.items() if not k.startswith("SCOURHPC_")}
    e.update(PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""), PYTHONUNBUFFERED="1")
    e.update(extra or {})
    return e


def _launch(out: Path, n: int | None, args: list[str], env: dict[str, str] | None = None) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "scourhpc", "run", *args, "--out", str(out)]
    if n is not None:
        cmd = [mpiexec(), "-n", str(n), *cmd]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
                            env=_env(env))


def _status(out: Path) -> dict:
    try:
        return json.loads((out / "run.json").read_text())
    except (OSError, ValueError):
        return {}


def _wait_for(pred, timeout: float, what: str) -> None:
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        if pred():
            return
        time.sleep(0.1)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def _rank_pid(out: Path, rank: int) -> int:
    """The pid of the scourhpc process of MPI rank `rank` writing to `out` (from /proc: PMI_RANK)."""
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            cmd = (d / "cmdline").read_bytes().split(b"\0")
            env = (d / "environ").read_bytes().split(b"\0")
        except OSError:
            continue
        if str(out).encode() in cmd and b"scourhpc" in cmd and f"PMI_RANK={rank}".encode() in env:
            return int(d.name)
    raise AssertionError(f"no process of rank {rank} for {out}")


def _started(out: Path) -> bool:
    return _status(out).get("status") == "running" and (out / "particles").is_dir()


@mpi
@pytest.mark.mpi
@pytest.mark.skipif(not Path("/proc/self/environ").exists(), reason="finds the rank's process through /proc")
def test_kill_9_of_one_rank_ends_the_job_with_run_json_failed(tmp_path):
    out = tmp_path / "killed"
    p = _launch(out, 2, LONG)
    try:
        _wait_for(lambda: _started(out), 90, "the run to start")
        time.sleep(1.0)  # mid-run
        os.kill(_rank_pid(out, 1), signal.SIGKILL)
        t0 = time.monotonic()
        p.wait(timeout=30)
        assert time.monotonic() - t0 < 30
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode != 0
    _wait_for(lambda: _status(out).get("status") == "failed", 10, "run.json failed")
    info = _status(out)
    assert info["failed_by"] == "watcher" and "without a final status" in info["error"] and info["finished_utc"]


@mpi
@pytest.mark.mpi
def test_a_rank_that_stops_answering_is_named_and_the_job_ends(tmp_path):
    out = tmp_path / "hung"
    t0 = time.monotonic()
    p = _launch(out, 2, LONG, {"SCOURHPC_FAULT": "hang:5:1", "SCOURHPC_WATCHDOG_S": "3"})
    _, err = p.communicate(timeout=90)
    assert p.returncode != 0
    assert time.monotonic() - t0 < 60  # start-up included; the watchdog itself takes 3 s + 3 s of grace
    info = _status(out)
    assert info["status"] == "failed" and info["failed_rank"] == 1
    assert "rank(s) [1] stopped answering" in info["error"] and "SCOURHPC_WATCHDOG_S" in info["error"]
    assert "rank(s) [1] stopped answering" in err and "Traceback" not in err


@mpi
@pytest.mark.mpi
def test_rank_0_that_stops_answering_ends_the_job(tmp_path):
    out = tmp_path / "hung0"
    t0 = time.monotonic()
    p = _launch(out, 2, LONG, {"SCOURHPC_FAULT": "hang:5:0", "SCOURHPC_WATCHDOG_S": "3"})
    _, err = p.communicate(timeout=90)
    assert p.returncode != 0 and time.monotonic() - t0 < 60
    assert "rank 0 stopped answering" in err
    _wait_for(lambda: _status(out).get("status") == "failed", 10, "run.json failed")


def test_a_serial_run_killed_outright_is_marked_failed(tmp_path):
    out = tmp_path / "oom"
    p = _launch(out, None, LONG)
    try:
        _wait_for(lambda: _started(out), 90, "the run to start")
        p.send_signal(signal.SIGKILL)
        p.wait(timeout=30)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    _wait_for(lambda: _status(out).get("status") == "failed", 10, "run.json failed")
    assert _status(out)["failed_by"] == "watcher"


def test_the_watcher_leaves_a_finished_run_alone_and_goes(tmp_path):
    """A run that ends by itself keeps its status, and its watcher exits without waiting for the process."""
    (tmp_path / "run.json").write_text(json.dumps({"status": "running", "ranks": 1}))
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        w = watch.start(tmp_path, sleeper.pid)
        assert w is not None
        time.sleep(1.5)  # it has seen "running"
        (tmp_path / "run.json").write_text(json.dumps({"status": "completed", "ranks": 1}))
        w.wait(timeout=10)
        assert _status(tmp_path)["status"] == "completed"
    finally:
        sleeper.kill()
        sleeper.wait()
    # and a stale final status from an earlier run is no reason to leave: only "running" -> gone marks failed
    assert not watch.mark_failed(tmp_path)
    (tmp_path / "run.json").write_text(json.dumps({"status": "running", "ranks": 2}))
    assert watch.mark_failed(tmp_path)
    info = _status(tmp_path)
    assert info["status"] == "failed" and "rank 0's process" in info["error"]


def test_the_watcher_of_a_run_shorter_than_its_poll_goes_too(tmp_path):
    """A run that starts and ends between two polls (never seen "running") wrote a final run.json after the watcher
    started: the watcher goes; a final run.json older than the watcher (a resume in place) does not send it away."""
    (tmp_path / "run.json").write_text(json.dumps({"status": "interrupted", "ranks": 1}))  # the earlier run's
    time.sleep(0.05)
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        w = watch.start(tmp_path, sleeper.pid)
        time.sleep(2.5)
        assert w.poll() is None  # the stale status is not this run's end
        (tmp_path / "run.json").write_text(json.dumps({"status": "completed", "ranks": 1}))
        w.wait(timeout=10)
    finally:
        sleeper.kill()
        sleeper.wait()

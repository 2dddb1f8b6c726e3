"""Where a run computes and how it ends: device selection (one per process; under MPI a rank takes
cuda:<local rank mod GPUs>) and the exit report, for the serial CLI, MPI rank 0 and the Python API alike.

Exit codes: 0 ok, 1 failure, 2 bad input, 3 unstable, 4 interrupted by a stop signal (lifecycle.py), 130 a
Ctrl-C before a run started."""

from __future__ import annotations

import os
import sys
from pathlib import Path

from scourhpc.lifecycle import EXIT_INTERRUPTED
from scourhpc.scene import SceneError

EXIT_OK, EXIT_FAIL, EXIT_INPUT, EXIT_UNSTABLE = 0, 1, 2, 3
EXIT_SIGINT = 130  # 128 + SIGINT, what shells report for a Ctrl-C
STATUS_EXIT = {"completed": EXIT_OK, "unstable": EXIT_UNSTABLE, "interrupted": EXIT_INTERRUPTED}


def init_warp(cpu_only: bool) -> None:
    """wp.init(); with cpu_only, without the native "could not find the CUDA driver" warning.

    Warp always probes CUDA at init and its C library prints that warning itself (no setting turns it off), so for
    a run that asked for the CPU the native stderr is muted while Warp starts. Errors still raise in Python.
    """
    import warp as wp

    if not cpu_only:
        wp.init()
        return
    sys.stderr.flush()
    try:
        saved = os.dup(2)
    except OSError:  # no descriptor 2 to mute
        wp.init()
        return
    null = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(null, 2)
        wp.init()
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(null)


def pick_device(spec: str, local_rank: int = 0) -> str:
    """auto | cpu | cuda | cuda:N -> the Warp device this process runs on; bad input: SceneError."""
    import warp as wp

    init_warp(cpu_only=spec == "cpu")
    n = wp.get_cuda_device_count()
    if spec == "auto":
        return f"cuda:{local_rank % n}" if n else "cpu"
    if spec == "cpu":
        return "cpu"
    if spec.startswith("cuda"):
        if n == 0:
            raise SceneError(f"--device {spec}: no CUDA device here; use --device cpu or auto")
        if spec == "cuda":
            return f"cuda:{local_rank % n}"
        try:
            k = int(spec.split(":", 1)[1])
        except ValueError:
            raise SceneError(f"--device {spec}: expected cuda:N with N an integer") from None
        if not 0 <= k < n:
            raise SceneError(f"--device {spec}: only {n} CUDA device(s) here (cuda:0..cuda:{n - 1})")
        return spec
    raise SceneError(f"--device {spec}: use auto, cpu, cuda or cuda:N")


def one_line(msg: str) -> str:
    """The message with control characters escaped: a `--set $'\\r'` must not split the one error line."""
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in msg)


def exit_code(info: dict) -> int:
    """The exit code of a run that ended with run.json `info` (failures raise before they get here)."""
    return STATUS_EXIT.get(info["status"], EXIT_FAIL)


def report(info: dict, out: Path, no_progress: bool, ranks: str = "") -> int:
    """The closing lines of a run and its exit code (serial and MPI rank 0)."""
    if info["status"] == "unstable":
        d = info.get("diagnostic", {})
        print(f"scourhpc: unstable at step {d.get('step')} t = {d.get('time')}: {d.get('message')}", file=sys.stderr)
        for w in d.get("worst", [])[:5]:
            print(f"  particle {w}", file=sys.stderr)
        print(f"outputs in {out} (last good state in particles/)", file=sys.stderr)
    elif info["status"] == "interrupted":
        i = info["interrupted"]
        print(f"scourhpc: interrupted by {i['signal']} at step {i['step']}, t = {i['simulated_time']:.6g} s: "
              f"snapshot {i['snapshot']}; continue with: scourhpc run {out / 'scene.toml'} --resume {out}",
              file=sys.stderr)
    else:
        # the progress bar's last line already says "completed: ..."; this one says where the outputs are
        line = (f"outputs in {out}/ (gauges.nc, particles/, run.json): {info['steps']} steps, "
                f"t = {info['simulated_time']:.4g} s, wall {info['wall_time']:.1f} s{ranks}")
        print(f"completed: {line}" if no_progress else line)
    return exit_code(info)

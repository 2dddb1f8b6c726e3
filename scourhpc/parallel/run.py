"""`scourhpc run` under mpiexec: one rank per slab, one GPU per rank, one run directory written by rank 0.

Exit codes as in the serial CLI (0 ok, 2 bad input, 3 unstable, 4 interrupted, 1 failure), the same on every
rank. A failure on any rank ends the whole job promptly: the failing rank tells the others through the error channel
(comm.py), rank 0 marks run.json failed with the message and calls MPI_Abort; should rank 0 not answer
within ACK_TIMEOUT_S, the failing rank aborts the job itself.
"""

from __future__ import annotations

import argparse
import sys
import time
import traceback
from pathlib import Path

from scourhpc import __version__
from scourhpc.device import EXIT_FAIL, EXIT_INPUT, EXIT_OK, exit_code, pick_device, report
from scourhpc.scene import Scene, SceneError

ACK_TIMEOUT_S = 10.0
ABORT_WAIT_S = 20.0
STDIO_DRAIN_S = 0.5  # mpiexec forwards a rank's last stderr lines only if the abort does not overtake them


def _err(msg: str) -> None:
    print(f"scourhpc: error: {msg}", file=sys.stderr, flush=True)


def run_parallel(scene: Scene, args: argparse.Namespace, out: Path, resume: dict | None = None,
                 meta: dict | None = None) -> int:
    try:
        from mpi4py import MPI  # noqa: F401
    except ImportError:
        _err("launched under MPI but mpi4py is not installed; pip install mpi4py (and an MPI, e.g. mpich)")
        return EXIT_FAIL
    from scourhpc.parallel.comm import Comm

    comm = Comm()
    solver = None
    code, msg = EXIT_OK, ""
    # setup is communication-free (each rank builds its slab from the whole set), so every rank gets to the vote
    try:
        from scourhpc.parallel.config import ParallelConfig
        from scourhpc.parallel.slab import parallel_solver
        from scourhpc.restart import start_solver

        cfg = ParallelConfig.from_env()
        device = pick_device(args.device, comm.local_rank)
        if comm.rank == 0:  # the run directory is rank 0's: refuse, clear or continue it before any rank writes
            from scourhpc import watch
            from scourhpc.lifecycle import prepare_out

            prepare_out(out, scene, args.scene, resume, args.overwrite)
            watch.start(out)  # rank 0's process killed outright (mpiexec after a lost rank): run.json failed
        solver = parallel_solver(scene, device, comm, particles=resume["particles"] if resume else None, config=cfg)
        resume = start_solver(solver, resume)
    except SceneError as e:
        code, msg = EXIT_INPUT, str(e)
    except Exception as e:
        code, msg = EXIT_FAIL, f"{type(e).__name__}: {e}"
    votes = comm.allgather_obj((code, msg))
    if any(c for c, _ in votes):
        if comm.rank == 0:
            seen = set()
            for r, (c, m) in enumerate(votes):
                if c and m not in seen:
                    seen.add(m)
                    _err(m if len(votes) == 1 or all(v == votes[0] for v in votes) else f"rank {r}: {m}")
        return max(c for c, _ in votes)

    from scourhpc.lifecycle import console_log

    with console_log(out / "run.log" if comm.rank == 0 else None):
        return _run(solver, comm, scene, args, out, resume, meta)


def _run(solver, comm, scene: Scene, args: argparse.Namespace, out: Path, resume: dict | None,
         meta: dict | None) -> int:
    from scourhpc.parallel.comm import RemoteFailure, Unresponsive

    if comm.rank == 0:
        print(f"scourhpc {__version__}: {scene.name} on {comm.size} ranks ({solver.device} on rank 0), "
              f"{solver.strategy.n_global} particles -> {out}", file=sys.stderr, flush=True)
    try:
        info = solver.run(out, progress=not args.no_progress, meta=dict(meta or {}, ranks=comm.size), resume=resume)
    except RemoteFailure as e:
        if comm.rank == 0:
            _err(f"rank {e.rank}: {e.message} (run.json marked failed)")
            comm.send_ack(e.rank)
            time.sleep(0.05)  # let the acknowledgement leave before the abort takes the job down
            comm.abort(EXIT_FAIL)
        # rank 0 aborts the job once run.json is marked; if it cannot, the failing rank does
        time.sleep(ABORT_WAIT_S)
        comm.abort(EXIT_FAIL)
        return EXIT_FAIL
    except BaseException as e:  # noqa: BLE001 - any failure must take the whole job down
        msg = f"{type(e).__name__}: {e}"
        _err(f"rank {comm.rank}: {msg}" + (" (run.json marked failed)" if comm.rank == 0 else ""))
        if not isinstance(e, Unresponsive):  # the watchdog's message is the whole diagnosis
            traceback.print_exc(file=sys.stderr)
        comm.notify_failure(msg)
        if comm.rank != 0:
            comm.wait_ack(ACK_TIMEOUT_S)
        sys.stderr.flush()
        time.sleep(STDIO_DRAIN_S)
        comm.abort(EXIT_FAIL)
        return EXIT_FAIL
    if comm.rank == 0:
        return report(info, out, args.no_progress, ranks=f" on {comm.size} ranks")
    return exit_code(info)

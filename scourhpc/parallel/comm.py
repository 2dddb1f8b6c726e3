"""MPI wrapper whose every wait can be interrupted by a failure on another rank.

A rank that raises mid-step leaves its neighbours blocked on messages that never come. So no call here blocks
inside MPI: requests are polled (MPI_Testall) and, between polls, a separate error communicator is probed. A
failing rank posts its message there to every rank; the others raise `RemoteFailure` from whatever wait they
are in, rank 0 marks run.json failed and aborts the job. That gives a prompt non-zero exit without timeouts on
the normal path.

A rank that stops answering without failing (a hung device call, a stalled file system, a rank stopped by a
debugger) raises nothing. The watchdog: a wait that lasts SCOURHPC_WATCHDOG_S seconds (default 300; 0 turns it
off) tells rank 0 so (TAG_WAITING) and goes on waiting. Rank 0, when its own wait times out, collects those notes
for WATCHDOG_GRACE_S and raises `Unresponsive` naming the ranks that sent none: it marks run.json failed with that
diagnosis and aborts the job. Should rank 0 itself be the one that stopped, the others abort the job after twice
the watchdog time (and the run's watcher, scourhpc/watch.py, marks run.json failed once rank 0's process is gone).
"""

from __future__ import annotations

import os
import pickle
import sys
import time
from typing import Any

import numpy as np

TAG_ERROR = 1
TAG_ACK = 2
TAG_WAITING = 3
WATCHDOG_S = 300.0
WATCHDOG_GRACE_S = 3.0


class RemoteFailure(RuntimeError):
    """Another rank failed; `rank` is the failing rank and `message` its error."""

    def __init__(self, rank: int, message: str):
        super().__init__(f"rank {rank} failed: {message}")
        self.rank = rank
        self.message = message


class Unresponsive(RuntimeError):
    """A wait outlasted the watchdog; `ranks` are those that did not say they were waiting too (rank 0's view)."""

    def __init__(self, ranks: list[int], message: str):
        super().__init__(message)
        self.ranks = ranks


def watchdog_seconds(env: dict[str, str] | None = None) -> float:
    e = os.environ if env is None else env
    raw = e.get("SCOURHPC_WATCHDOG_S", "")
    try:
        v = float(raw) if raw else WATCHDOG_S
    except ValueError:
        v = WATCHDOG_S
    return v if v > 0 else float("inf")


class Comm:
    """COMM_WORLD plus an error channel; all collectives are non-blocking and polled."""

    def __init__(self, comm=None):
        from mpi4py import MPI

        self.MPI = MPI
        self.comm = comm if comm is not None else MPI.COMM_WORLD
        self.rank = self.comm.Get_rank()
        self.size = self.comm.Get_size()
        self.err = self.comm.Dup()
        self.shared = self.comm.Split_type(MPI.COMM_TYPE_SHARED)
        self.local_rank = self.shared.Get_rank()
        self.wait_time = 0.0  # seconds spent waiting in MPI (halo/migration/collectives), for run.json
        self.watchdog_s = watchdog_seconds()

    # ----------------------------------------------------------------------------------------- failures
    def check_remote(self) -> None:
        st = self.MPI.Status()
        if self.err.Iprobe(source=self.MPI.ANY_SOURCE, tag=TAG_ERROR, status=st):
            msg = self.err.recv(source=st.Get_source(), tag=TAG_ERROR)
            raise RemoteFailure(int(msg["rank"]), str(msg["message"]))

    def wait(self, reqs: list) -> None:
        """Wait for `reqs`, raising RemoteFailure as soon as another rank reports one. Spins briefly, then
        sleeps with backoff so that oversubscribed ranks (CI: 3 ranks on 2 cores) leave the CPU to others."""
        if not reqs:
            return
        t0 = time.perf_counter()
        spins = 0
        said = False  # this wait's watchdog note to rank 0 is out
        Req = self.MPI.Request
        while not Req.Testall(reqs):
            spins += 1
            if spins % 16 == 0:
                self.check_remote()
                waited = time.perf_counter() - t0
                if waited > self.watchdog_s:
                    said = self._watchdog(waited, said)
                # yield rather than sleep: a sleeping rank answers late, a spinning one starves oversubscribed
                # neighbours; long waits (rank 0 writing files, say) fall back to short naps
                if time.perf_counter() - t0 < 0.002:
                    os.sched_yield()
                else:
                    time.sleep(1e-4)
        self.wait_time += time.perf_counter() - t0

    def _watchdog(self, waited: float, said: bool) -> bool:
        """A wait past the watchdog: tell rank 0 (once); rank 0 names the silent ranks and raises Unresponsive;
        the others give up after twice the watchdog (rank 0 may be the one that stopped)."""
        if self.rank != 0:
            if not said:
                self._wait_req = self.err.isend({"rank": self.rank, "waited": waited}, dest=0, tag=TAG_WAITING)
            if waited > 2.0 * self.watchdog_s:
                raise Unresponsive([0], f"rank {self.rank} waited {waited:.0f} s in an exchange and rank 0 did not "
                                        f"take the job down: rank 0 stopped answering (watchdog, "
                                        f"SCOURHPC_WATCHDOG_S = {self.watchdog_s:g} s)")
            return True
        waiting = set()
        t_end = time.monotonic() + WATCHDOG_GRACE_S
        st = self.MPI.Status()
        while time.monotonic() < t_end and len(waiting) < self.size - 1:
            if self.err.Iprobe(source=self.MPI.ANY_SOURCE, tag=TAG_WAITING, status=st):
                waiting.add(int(self.err.recv(source=st.Get_source(), tag=TAG_WAITING)["rank"]))
            else:
                time.sleep(0.01)
        silent = [r for r in range(1, self.size) if r not in waiting]
        where = f"ranks {sorted(waiting | {0})} were waiting in an exchange"
        if silent:
            msg = (f"rank(s) {silent} stopped answering: no progress for {waited:.0f} s ({where}; watchdog, "
                   f"SCOURHPC_WATCHDOG_S = {self.watchdog_s:g} s)")
        else:
            msg = (f"every rank has waited {waited:.0f} s in an exchange: a deadlock or a stalled network "
                   f"(watchdog, SCOURHPC_WATCHDOG_S = {self.watchdog_s:g} s)")
        raise Unresponsive(silent, msg)

    def notify_failure(self, message: str) -> None:
        """Tell every other rank that this one failed (non-blocking sends; they are eager for short text)."""
        payload = {"rank": self.rank, "message": message}
        self._err_reqs = [self.err.isend(payload, dest=r, tag=TAG_ERROR) for r in range(self.size) if r != self.rank]

    def wait_ack(self, timeout: float) -> bool:
        """Failing rank: wait until rank 0 confirms run.json is marked (or `timeout` s pass)."""
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            if self.err.Iprobe(source=0, tag=TAG_ACK):
                self.err.recv(source=0, tag=TAG_ACK)
                return True
            time.sleep(1e-3)
        return False

    def send_ack(self, rank: int) -> None:
        if rank != self.rank:
            self._ack_req = self.err.isend(True, dest=rank, tag=TAG_ACK)

    def abort(self, code: int = 1) -> None:
        sys.stdout.flush()
        sys.stderr.flush()
        self.comm.Abort(code)

    # -------------------------------------------------------------------------------------- collectives
    def allreduce(self, value: np.ndarray | float, op: str = "sum") -> np.ndarray:
        a = np.ascontiguousarray(np.atleast_1d(np.asarray(value, dtype=np.float64)))
        out = np.empty_like(a)
        mpi_op = {"sum": self.MPI.SUM, "max": self.MPI.MAX, "min": self.MPI.MIN}[op]
        self.wait([self.comm.Iallreduce(a, out, op=mpi_op)])
        return out

    def alltoall(self, counts: np.ndarray) -> np.ndarray:
        """counts[d] sent to rank d -> counts[s] received from rank s."""
        a = np.ascontiguousarray(counts, dtype=np.int64)
        out = np.empty_like(a)
        self.wait([self.comm.Ialltoall(a, out)])
        return out

    def allgather(self, value: np.ndarray | float) -> np.ndarray:
        a = np.ascontiguousarray(np.atleast_1d(np.asarray(value, dtype=np.float64)))
        out = np.empty((self.size, a.size), dtype=np.float64)
        self.wait([self.comm.Iallgather(a, out)])
        return out

    def _bytes_gather(self, data: bytes, root: int | None) -> list[bytes] | None:
        send = np.frombuffer(data, dtype=np.uint8) if data else np.zeros(0, np.uint8)
        sizes = self.allgather(float(send.size)).astype(np.int64).ravel()
        displs = np.r_[0, np.cumsum(sizes)[:-1]]
        if root is None or self.rank == root:
            recv = np.empty(int(sizes.sum()), dtype=np.uint8)
            spec = [recv, sizes.tolist(), displs.tolist(), self.MPI.BYTE]
        else:
            recv, spec = None, None
        if root is None:
            self.wait([self.comm.Iallgatherv(send, spec)])
        else:
            self.wait([self.comm.Igatherv(send, spec, root=root)])
        if recv is None:
            return None
        return [recv[d : d + s].tobytes() for d, s in zip(displs, sizes)]

    def allgather_obj(self, obj: Any) -> list[Any]:
        parts = self._bytes_gather(pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL), None)
        return [pickle.loads(p) for p in parts]

    def gather_obj(self, obj: Any, root: int = 0) -> list[Any] | None:
        parts = self._bytes_gather(pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL), root)
        return None if parts is None else [pickle.loads(p) for p in parts]

    # ----------------------------------------------------------------------------------- point to point
    def exchange(self, sends: list[tuple[int, int, np.ndarray]], recvs: list[tuple[int, int, np.ndarray]]) -> None:
        """Post all receives (source, tag, buffer), then all sends (dest, tag, buffer), then wait for both."""
        reqs = [self.comm.Irecv(buf, source=src, tag=tag) for src, tag, buf in recvs if buf.size]
        reqs += [self.comm.Isend(buf, dest=dst, tag=tag) for dst, tag, buf in sends if buf.size]
        self.wait(reqs)

    def post(self, sends: list[tuple[int, int, np.ndarray]], recvs: list[tuple[int, int, np.ndarray]]) -> list:
        """Like `exchange` without the wait, so the caller can work while the messages move."""
        reqs = [self.comm.Irecv(buf, source=src, tag=tag) for src, tag, buf in recvs if buf.size]
        reqs += [self.comm.Isend(buf, dest=dst, tag=tag) for dst, tag, buf in sends if buf.size]
        return reqs

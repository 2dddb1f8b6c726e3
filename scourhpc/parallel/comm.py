"""MPI wrapper whose every wait can be interrupted by a failure on another rank.

A rank that raises mid-step leaves its neighbours blocked on messages that never come. So no call here blocks
inside MPI: requests are polled (MPI_Testall) and, between polls, a separate error communicator is probed. A
failing rank posts its message there to every rank; the others raise `RemoteFailure` from whatever wait they
are in, rank 0 marks run.json failed and aborts the job. That gives a prompt non-zero exit without timeouts on
the normal path.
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


class RemoteFailure(RuntimeError):
    """Another rank failed; `rank` is the failing rank and `message` its error."""

    def __init__(self, rank: int, message: str):
        super().__init__(f"rank {rank} failed: {message}")
        self.rank = rank
        self.message = message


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
        Req = self.MPI.Request
        while not Req.Testall(reqs):
            spins += 1
            if spins % 16 == 0:
                self.check_remote()
                # yield rather than sleep: a sleeping rank answers late, a spinning one starves oversubscribed
                # neighbours; long waits (rank 0 writing files, say) fall back to short naps
                if time.perf_counter() - t0 < 0.002:
                    os.sched_yield()
                else:
                    time.sleep(1e-4)
        self.wait_time += time.perf_counter() - t0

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

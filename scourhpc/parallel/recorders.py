"""Recorders over a slab decomposition: every rank samples, rank 0 writes.

A sample point is summed by the rank owning its slab coordinate alone: its halos cover the 2h support, so that
rank's sum holds every contribution, in the (cell, id) order of the 1-rank run; the other ranks contribute
zeros, and the allreduce SUM adds exact zeros. Gauges and probes therefore equal the 1-rank values bit for bit,
and nothing is counted twice. The surge front is an allreduce MAX (a halo copy may lack neighbours on this
rank, which can only lower it; its owner sees them all).
"""

from __future__ import annotations

import numpy as np

from scourhpc.model import Model
from scourhpc.parallel import decomp
from scourhpc.recorders import Recorders, Sampler


class OwnedSampler:
    """A Sampler whose sums are complete on the owning rank and shared with every rank."""

    def __init__(self, inner: Sampler, solver):
        self.inner = inner
        self.n = inner.n
        self.solver = solver
        m = inner.model
        self.x = (inner.points.numpy()[: inner.n, solver.axis].astype(np.float64) + float(m.origin[solver.axis])
                  if inner.n else np.zeros(0))

    def sums(self, state, starts) -> np.ndarray:
        if self.n == 0:
            return np.zeros((0, 4))
        s = self.inner.sums(state, starts)
        mine = decomp.owners(self.x, self.solver.cuts) == self.solver.comm.rank
        s = np.where(mine[:, None], s, 0.0)
        return self.solver.comm.allreduce(s.ravel(), "sum").reshape(self.n, 4)


class ParallelRecorders(Recorders):
    def __init__(self, model: Model, run_dir, solver):
        super().__init__(model, run_dir, write=solver.comm.rank == 0)
        self.solver = solver
        self.gauge_cols.sampler = OwnedSampler(self.gauge_cols.sampler, solver)
        self.probes = OwnedSampler(self.probes, solver)
        if self.profile_cols is not None:
            self.profile_cols.sampler = OwnedSampler(self.profile_cols.sampler, solver)
        if self.walls is not None:
            self._own_walls(solver)
        if self.bedmap is not None:
            self._own_bedmap(solver)

    def _own_walls(self, solver) -> None:
        """Wall-sensor points the same way: ownership taken at each sample (the cuts move with rebalancing),
        the queued sums of a buffer allreduced at once when it is drained (every rank drains together)."""
        w = self.walls
        x = w.samples[:, solver.axis].astype(np.float64)
        w.owners = lambda: decomp.owners(x, solver.cuts) == solver.comm.rank
        w.reduce = lambda s: solver.comm.allreduce(s.ravel(), "sum").reshape(s.shape)

    def _own_bedmap(self, solver) -> None:
        """The bed map by lines: a vertical line lies in one slab (a horizontal slab axis), so the rank owning it
        samples all its points and computes its levels; the others leave zeros, and the sum across ranks is the
        1-rank map. Ownership from the float32 sample coordinate, as OwnedSampler's. A vertical slab axis
        (SCOURHPC_SLAB_AXIS=z) splits lines: every rank samples every line, each sum taken from its owner."""
        b = self.bedmap
        m = self.model
        a = solver.axis
        if a == m.scene.vertical:
            b.sampler = lambda model, pts: OwnedSampler(Sampler(model, pts), solver)
            return
        x = (b.lines[:, a] - float(m.origin[a])).astype(np.float32).astype(np.float64) + float(m.origin[a])
        b.owned = lambda: decomp.owners(x, solver.cuts) == solver.comm.rank
        b.reduce = lambda v: solver.comm.allreduce(v, "sum")

    def _largest(self, x: float) -> float:
        return float(self.solver.comm.allreduce(x, "max")[0])

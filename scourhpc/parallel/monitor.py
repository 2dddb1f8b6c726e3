"""The stability monitor over a slab decomposition: the serial checks (monitor.py), with every value a decision
rests on combined over the ranks, so each rank takes the same decision at the same step and an Unstable is raised
by all of them together (it carries `collective = True`; run() then ends the run in order, rank 0 writing
run.json).

  reductions     the `diagnostics` kernel's outputs of every rank, gathered and combined on the host in rank
                 order (sums, maxima): the same numbers on every rank, whatever the MPI library's reduction order
  counts         particles beyond a closed side, particles leaving through an open side (per phase): sums
  diagnostics    each rank names its worst particles, the fastest WORST of all ranks are kept (with their rank)

Only owned particles are checked: halos would count twice, so a reduction on an expanded state first drops them
(migrate(); the state is then compact, as the checks between steps find it anyway). Outflow is removed on every
rank at the same check (a rank with nothing to remove reloads its state too, as the serial monitor reloads all
particles), so N ranks stay in step with 1 rank.
"""

from __future__ import annotations

import numpy as np

from scourhpc.build import Particles
from scourhpc.monitor import REDUCE_OPS, WORST, Monitor


class ParallelMonitor(Monitor):
    collective = True

    def __init__(self, solver, slab, particles: Particles):
        """`slab`: the solver's strategy (parallel/slab.py); `particles`: the whole initial set (every rank builds
        it), for the energy floor."""
        super().__init__(solver, particles)
        self.comm = slab.comm
        self.slab = slab

    def reduce(self) -> dict[str, float]:
        self.slab.compact()
        return super().reduce()

    def _combine(self, v: np.ndarray) -> np.ndarray:
        every = self.comm.allgather(v)  # (ranks, outputs), in rank order
        out = np.empty(v.shape, np.float64)
        for k, op in enumerate(REDUCE_OPS):
            col = every[:, k]
            if op == "sum":
                acc = 0.0
                for x in col:  # a fixed order: bitwise the same total on every rank
                    acc += float(x)
                out[k] = acc
            else:
                out[k] = float(np.max(col))
        return out

    def _total(self, a: np.ndarray) -> np.ndarray:
        return self.comm.allgather(np.asarray(a, np.float64).ravel()).sum(axis=0)

    def _largest(self, x: float) -> float:
        return float(np.max(self.comm.allgather(float(x))))

    def _merge_worst(self, cand: list[tuple[float, dict]]) -> list[dict]:
        me = self.comm.rank
        mine = [(u, {**e, "rank": me}) for u, e in cand[:WORST]]
        every = [c for part in self.comm.allgather_obj(mine) for c in part]
        every.sort(key=lambda c: -c[0])  # stable: ties stay in rank order
        return [e for _, e in every[:WORST]]

"""A rank's particle arrays and cell sort in a slab decomposition: the State with a `ghost` flag (0 owned,
1 halo) that travels with every permutation and arrays that grow as halos and migrants append; the cell sort on
(cell, id) keys, so owned + halo particles sum in the order of the 1-rank run."""

from __future__ import annotations

import dataclasses

import numpy as np
import warp as wp

from scourhpc.build import Particles
from scourhpc.kernels.neighbours import CellList, fill_starts
from scourhpc.model import State
from scourhpc.parallel.kernels import sort_keys


class ParallelState(State):
    """State plus a `ghost` flag (0 owned, 1 halo) that travels with every permutation."""

    FIELDS = (*State.FIELDS, "ghost")
    skip_halos = True  # the rates pass skips the halo copies (kernels/evaluate.py)
    SORT_KEY = wp.int64  # SlabCellList's (cell, id) keys

    def _alloc(self, cap: int) -> None:
        self.ghost = wp.zeros(cap, dtype=wp.int32, device=self.device)  # before super(): the scratch's width
        super()._alloc(cap)

    def load(self, p: Particles) -> None:
        super().load(p)
        self.ghost.zero_()

    def reserve(self, need: int) -> None:
        """Grow the arrays keeping the first n particles (halos and incoming migrants append)."""
        if need <= self.capacity:
            return
        keep = {f: getattr(self, f) for f in self.fields}
        self.capacity = int(need * 1.25) + 64
        self._alloc(self.capacity)
        for f, old in keep.items():
            if self.n:
                wp.copy(getattr(self, f), old, count=self.n)

    def owned_host(self) -> dict[str, np.ndarray]:
        h = self.host()
        keep = self.ghost.numpy()[: self.n] == 0
        return {k: v[keep] for k, v in h.items()}


class SlabCellList(CellList):
    """Cell sort on 64-bit keys (cell << id_bits | id): cell order with the particle id as tie-break."""

    KEY = wp.int64

    def __init__(self, capacity: int, grid_shape: tuple[int, int, int], device, id_bits: int, arena=None):
        self.id_bits = id_bits
        super().__init__(capacity, grid_shape, device, arena)
        self.key_bits = id_bits + max(1, int(self.ncells).bit_length())
        if self.key_bits > 63:
            raise RuntimeError(f"sort keys need {self.key_bits} bits (> 63): too many cells or particle ids")

    def sort(self, pos: wp.array, ids: wp.array, n: int, grid) -> wp.array:  # type: ignore[override]
        self.reserve(n)
        if n:
            wp.launch(sort_keys, n, inputs=[pos, ids, grid, self.id_bits], outputs=[self.keys, self.order],
                      device=self.device)
            wp.utils.radix_sort_pairs(self.keys, self.order, n, 0, self.key_bits)
        fill_starts(self.keys, n, self.id_bits, self.starts, self.device)
        return self.order



def subset(p: Particles, mask: np.ndarray) -> Particles:
    """The particles where `mask` holds, every per-particle field of the dataclass kept (wall mirrors, ...)."""
    return dataclasses.replace(p, **{f.name: getattr(p, f.name)[mask] for f in dataclasses.fields(p)
                                     if isinstance(getattr(p, f.name), np.ndarray)})


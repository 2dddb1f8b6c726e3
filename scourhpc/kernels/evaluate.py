"""One evaluation of the rates: the passes of the plan in order (kernels/passes.py), each launched with its
arguments bound by name to the State, the Model and the cell list."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import warp as wp

from scourhpc.kernels.passes import launch

_NO_GHOST: dict[str, wp.array] = {}


def _no_ghost(device: Any) -> wp.array:
    """The rates pass's `ghost` argument where no particle is a halo copy (never read: halos = 0)."""
    key = str(device)
    if key not in _NO_GHOST:
        _NO_GHOST[key] = wp.zeros(1, dtype=wp.int32, device=device)
    return _NO_GHOST[key]


def evaluate(model: Any, state: Any, cells: Any, timer: Any, decide_yield: bool,
             after: Callable[[str], None] | None = None) -> None:
    """wall_ghosts, stress (then the yield flags' buffer swap), rates, plug_anchor (then the path lengths' swap),
    plug_velocity; `after(name)` after each pass that ran (the MPI exchange mode copies the stress outputs to the
    halos in after("stress")). The plug passes are timed with the rates pass, in one block: their after() calls
    follow that block."""
    p, st, dev = model.passes, state, model.device
    src = (st, model, cells)
    if p.wall_ghosts is not None:
        with timer("wall_ghosts"):
            launch(p.wall_ghosts, st.n, *src, device=dev)
        if after is not None:
            after("wall_ghosts")
    if p.stress is not None:
        with timer("stress"):
            launch(p.stress, st.n, *src, device=dev, decide=int(decide_yield))
        st.yielded, st.yield_next = st.yield_next, st.yielded
        if after is not None:
            after("stress")
    ran = ["rates"]
    with timer("rates"):  # one timed block, the plug passes in it (a timer entered once per evaluation)
        skip = getattr(st, "skip_halos", False)  # an MPI rank's state: halo rates are skipped (kernels/rates.py)
        launch(p.rates, st.n, *src, device=dev, halos=int(skip), ghost=st.ghost if skip else _no_ghost(dev))
        if p.plug_velocity is not None:
            launch(p.plug_anchor, st.n, *src, device=dev)
            st.anchor, st.anchor_next = st.anchor_next, st.anchor
            launch(p.plug_velocity, st.n, *src, device=dev)
            ran += ["plug_anchor", "plug_velocity"]
    if after is not None:
        for name in ran:
            after(name)

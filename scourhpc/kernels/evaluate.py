"""One evaluation of the rates on explicit state: wall ghosts, stress, the yield-flag buffer swap, rates, plug
anchor and plug velocity. The caller passes its own state and cells (the overlap band passes a sub-problem's) and
its timer; `after(name)` runs after each pass (the MPI exchange mode copies the stress outputs from their owners
in after("stress"))."""

from __future__ import annotations

from collections.abc import Callable

import warp as wp


def evaluate(model, state, cells, timer, decide_yield: bool,
             after: Callable[[str], None] | None = None) -> None:
    m, st, c = model, state, cells
    dev = m.device
    if m.passes.wall_ghosts is not None:
        with timer("wall_ghosts"):
            wp.launch(m.passes.wall_ghosts, st.n, inputs=[st.pos, st.vel, st.phase, st.mirror, c.starts, m.grid,
                                                         m.sim, m.rows], outputs=[st.uvisc, st.rhod], device=dev)
        if after is not None:
            after("wall_ghosts")
    if m.passes.stress is not None:
        with timer("stress"):
            wp.launch(m.passes.stress, st.n, inputs=[st.pos, st.vel, st.uvisc, st.phase, c.starts, m.grid, m.sim,
                                                    m.rows, m.jtab, st.yielded],
                      outputs=[st.tau_a, st.tau_b, st.nu_dt, st.yield_next, st.conc, st.mu_eff, st.acc,
                               st.tau_if, int(decide_yield)], device=dev)
        st.yielded, st.yield_next = st.yield_next, st.yielded
        if after is not None:
            after("stress")
    with timer("rates"):
        wp.launch(m.passes.rates, st.n, inputs=[st.pos, st.vel, st.phase, c.starts, m.grid, m.sim, m.rows,
                                               m.jtab, st.tau_a, st.tau_b, st.yielded, st.uvisc, st.mu_eff],
                  outputs=[st.acc, st.drho, st.tau_if], device=dev)
        if m.passes.plug_velocity is not None:
            wp.launch(m.passes.plug_anchor, st.n, inputs=[st.pos, st.phase, c.starts, m.grid, m.sim, m.rows,
                                                         st.yielded, st.anchor], outputs=[st.anchor_next],
                      device=dev)
            st.anchor, st.anchor_next = st.anchor_next, st.anchor
            wp.launch(m.passes.plug_velocity, st.n, inputs=[st.pos, st.vel, st.phase, c.starts, m.grid, m.sim,
                                                           m.rows, st.yielded, st.anchor], outputs=[st.uvisc],
                      device=dev)
    if after is not None:
        after("rates")

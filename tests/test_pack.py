"""Rows of every field in one buffer (parallel/pack.py) against numpy fancy indexing, and the rates pass's halo skip
(kernels/rates.py) against the same evaluation without it."""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp

from scourhpc.parallel.pack import Layout, pack, unpack

DEV = "cpu"


def _fields(n: int, rng) -> list[wp.array]:
    return [wp.array(rng.random((n, 3)), dtype=wp.vec3d, device=DEV),
            wp.array(rng.random(n), dtype=wp.float64, device=DEV),
            wp.array(rng.random((n, 4)).astype(np.float32), dtype=wp.vec4, device=DEV),
            wp.array(rng.integers(-5, 9, n).astype(np.int32), dtype=wp.int32, device=DEV),
            wp.array(rng.random(n).astype(np.float32), dtype=float, device=DEV),
            wp.array(rng.random((n, 3)).astype(np.float32), dtype=wp.vec3, device=DEV)]


def test_pack_and_unpack_match_numpy_indexing():
    rng = np.random.default_rng(3)
    n, m = 500, 137
    src = _fields(n, rng)
    dst = [wp.zeros(n + 50, dtype=a.dtype, device=DEV) for a in src]
    idx = rng.permutation(n)[:m].astype(np.int32)
    lay = Layout(DEV).bind(src)
    assert lay.width == 6 + 2 + 4 + 1 + 1 + 3
    rows = wp.zeros(m * lay.width, dtype=wp.int32, device=DEV)
    pack(lay, wp.array(idx, dtype=wp.int32, device=DEV), m, rows, DEV)
    # the rows hold each particle's raw words, field after field
    r = rows.numpy().reshape(m, lay.width)
    np.testing.assert_array_equal(r[:, 6:8].copy().view(np.float64)[:, 0], src[1].numpy()[idx])
    slot = rng.permutation(n + 50)[:m].astype(np.int32)
    dl = Layout(DEV).bind(dst)
    unpack(dl, rows, m, DEV, slot=wp.array(slot, dtype=wp.int32, device=DEV))
    for a, b in zip(src, dst, strict=True):
        np.testing.assert_array_equal(b.numpy()[slot], a.numpy()[idx])
    for b in dst:  # appended after the first 40 slots
        b.zero_()
    unpack(dl, rows, m, DEV, first=40)
    for a, b in zip(src, dst, strict=True):
        np.testing.assert_array_equal(b.numpy()[40:40 + m], a.numpy()[idx])
        assert not np.any(b.numpy()[:40])


def test_layout_follows_reallocated_arrays_and_refuses_odd_sizes():
    rng = np.random.default_rng(4)
    a, b = _fields(10, rng)[:2]
    lay = Layout(DEV).bind([a, b])
    p0 = lay.ptrs.numpy().copy()
    c = wp.array(rng.random(10), dtype=wp.float64, device=DEV)
    lay.bind([a, c])
    assert lay.ptrs.numpy()[1] != p0[1] and lay.ptrs.numpy()[1] == c.ptr
    with pytest.raises(TypeError, match="32-bit rows"):
        Layout(DEV).bind([wp.zeros(4, dtype=wp.float16, device=DEV)])


def test_rates_skip_halo_copies_only():
    """Owned particles' rates are bit-identical with and without halo flags; flagged copies get zero rates."""
    from scourhpc import api
    from scourhpc.kernels.evaluate import evaluate
    from scourhpc.solver import Solver

    s = Solver(api.load("dambreak2d", {"scene.dx": 0.005}), DEV)
    s.step()
    s.neighbours()
    st = s.state
    evaluate(s.model, st, s.cells, s.timer, False)
    acc0, drho0 = st.acc.numpy()[: st.n].copy(), st.drho.numpy()[: st.n].copy()
    flag = np.zeros(st.capacity, np.int32)
    flag[: st.n : 3] = 1
    st.ghost = wp.array(flag, dtype=wp.int32, device=DEV)
    st.skip_halos = True
    evaluate(s.model, st, s.cells, s.timer, False)
    acc1, drho1 = st.acc.numpy()[: st.n], st.drho.numpy()[: st.n]
    own = flag[: st.n] == 0
    np.testing.assert_array_equal(acc1[own], acc0[own])
    np.testing.assert_array_equal(drho1[own], drho0[own])
    assert not np.any(acc1[~own]) and not np.any(drho1[~own])
    assert np.any(acc0[~own])  # the skipped copies had rates to skip


@pytest.mark.parametrize("shift", [0, 7])
@pytest.mark.parametrize("cells", [[], [0], [5], [0, 0, 3, 3, 3, 9, 20, 20, 39], [2, 2, 2], [39]])
def test_cell_starts_are_the_lower_bounds(cells, shift):
    """fill_starts (two passes: the ends, then the gaps between sorted particles) against searchsorted, for the
    serial keys (the cell) and the slab's (cell << id bits | id)."""
    from scourhpc.kernels.neighbours import fill_starts

    ncells = 40
    c = np.asarray(cells, np.int64)
    ids = np.arange(c.size, dtype=np.int64)
    keys = (c << shift) | (ids if shift else 0)
    dtype = wp.int64 if shift else wp.int32
    k = wp.array(np.r_[keys, np.zeros(3, np.int64)].astype(np.int64 if shift else np.int32), dtype=dtype, device=DEV)
    starts = wp.full(ncells + 1, -7, dtype=wp.int32, device=DEV)
    fill_starts(k, c.size, shift, starts, DEV)
    np.testing.assert_array_equal(starts.numpy(), np.searchsorted(c, np.arange(ncells + 1), side="left"))

"""Device memory per particle (issue 25, BENCHMARKS.md): the figure `scourhpc check` prints comes from the arrays a
built State allocates (model.device_memory); the water-only plans stay within their budget, a sediment plan still
allocates every field it reads, and the step arena's regions (step fields; the sort's scratch, keys and
permutation) never overlap where they live at the same time."""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp

from scourhpc.build import build_particles
from scourhpc.cli import summary
from scourhpc.device import init_warp
from scourhpc.kernels.neighbours import CellList
from scourhpc.model import Model, State, device_memory
from scourhpc.scene import load_scene

WATER_BUDGET = 160  # bytes per particle of the water-only plans (was 300 laminar, 256 artificial)


def _built(name: str, sets: list[str]):
    init_warp(cpu_only=True)
    scene = load_scene(name, sets)
    model = Model(scene, "cpu")
    st = State(model, build_particles(scene, model.table))
    return scene, st, CellList(st.capacity, model.grid_shape, "cpu", arena=st)


def _span(a: wp.array) -> tuple[int, int]:
    return a.ptr, a.ptr + a.shape[0] * wp.types.type_size_in_bytes(a.dtype)


@pytest.mark.parametrize("sets", [[], ['physics.viscosity="artificial"']], ids=["laminar", "artificial"])
def test_water_plan_bytes_per_particle(sets):
    scene, st, cells = _built("dambreak2d", sets)
    m = device_memory(st, cells)
    assert m["per_particle"] <= WATER_BUDGET
    own = sum(r[2] for r in m["rows"] if r[3] == "own")
    assert own == pytest.approx(m["per_particle"])
    # the step arena holds the step fields and the sort's buffers: none of them has memory of its own
    where = {r[0]: r[3] for r in m["rows"]}
    for f in ("vel0", "acc", "drho", "cells.keys", "cells.order"):
        assert where[f] == "arena"
    assert where["yielded"] == where["yield_next"] == where["rhod0"] == "placeholder"
    # the check line reports the same figure
    line = next(ln for ln in summary(scene) if ln.startswith("memory"))
    assert f"({round(m['per_particle'])} B/particle" in line


def test_sediment_plan_allocates_its_fields():
    _, st, cells = _built("erodible_dambreak2d", ["scene.dx=0.02"])
    for f in ("yielded", "yield_next", "anchor", "anchor_next", "conc", "tau_if", "tau_a", "tau_b", "uvisc"):
        assert getattr(st, f).shape[0] == st.capacity, f
    assert "yielded" in st.fields and "anchor" in st.fields


def test_mirror_walls_keep_the_step_start_density():
    _, st, _ = _built("wallimpact2d", [])
    assert st.model.plan.mirror_boundary
    assert st.rhod0.shape[0] == st.capacity  # the wall pass overwrites rhod within the step


def test_arena_regions_disjoint():
    _, st, cells = _built("dambreak2d", [])
    step = [getattr(st, f.name) for f in st.model.fields.step]
    spans = sorted(_span(a) for a in step)
    for (_, a1), (b0, _) in zip(spans, spans[1:]):
        assert a1 <= b0
    lo, hi = st.arena.ptr, st.arena.ptr + st.arena.capacity
    assert all(lo <= a0 and a1 <= hi for a0, a1 in spans)
    # at the sort: the scratch (as wide as the widest travelling field), the keys, the permutation
    scratch = _span(st.scratch(wp.vec3d))
    keys, order = _span(cells.keys), _span(cells.order)
    assert scratch[1] <= keys[0] and keys[1] <= order[0] and order[1] <= hi


def test_permute_through_one_scratch():
    _, st, _ = _built("dambreak2d", [])
    n = st.n
    before = {f: getattr(st, f).numpy()[:n].copy() for f in st.fields}
    perm = np.random.default_rng(3).permutation(n).astype(np.int32)
    st.permute(wp.array(perm, dtype=wp.int32, device="cpu"))
    for f, v in before.items():
        assert np.array_equal(getattr(st, f).numpy()[:n], v[perm]), f

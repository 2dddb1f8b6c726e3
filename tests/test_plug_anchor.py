"""Anchored plugs (effects/plug_anchor.py): un-yielded sediment joined to a wall through other plugs rests on the
wall; a block cut off by yielded sediment floats and is carried by the mean of everything around it."""

import numpy as np

from scourhpc.build import Particles
from scourhpc.effects.plug_anchor import FLOATING, anchor_sweep_np
from scourhpc.kernels.passes import launch
from scourhpc.scene import validate
from scourhpc.solver import Solver

DX = 0.01
BAND = (0.03, 0.04)  # one row of yielded sediment (centres at 0.035 m) cuts the bed in two


def _bed(u_top: float = 0.0) -> tuple[Solver, dict]:
    """A sediment bed on a floor (no side walls); the band and everything above it move at u_top along x."""
    d = {
        "scene": {"name": "anchor", "dim": 2, "dx": DX, "end_time": 1.0, "gravity": [0.0, -9.81]},
        "domain": {"min": [-0.1, -0.1], "max": [0.3, 0.2]},
        "phases": {"sand": {"kind": "sediment", "rho0": 1800.0, "viscosity": 1.0, "c0": 20.0, "cohesion": 0.0,
                            "friction_angle": 30.0, "hbp_m": 10.0, "hbp_n": 1.0}},
        "fluid": [{"phase": "sand", "min": [0.0, 0.0], "max": [0.15, 0.07]}],
        "walls": [{"type": "tank", "name": "floor", "min": [-0.05, 0.0], "max": [0.2, 0.1], "sides": ["y-"]}],
        "physics": {"pore_pressure": False, "seepage": False, "suspension": False},
    }
    scene = validate(d)
    p = Solver(scene, "cpu").particles
    sand = p.phase == 0
    u = np.where((sand & (p.position[:, 1] > BAND[0]))[:, None], [u_top, 0.0], 0.0)
    s = Solver(scene, "cpu", particles=Particles(position=p.position, velocity=u, density=p.density, phase=p.phase,
                                                 id=p.id, mirror=p.mirror))
    st = s.state
    s.neighbours()
    n = st.n
    x = st.posd.numpy()[:n, :2].astype(np.float64)
    sed = st.phase.numpy()[:n] == 0
    band = sed & (x[:, 1] > BAND[0]) & (x[:, 1] < BAND[1])
    st.yielded.assign(np.concatenate([np.where(band, 1.0, 0.0), np.ones(st.capacity - n)]).astype(np.float32))
    return s, {"x": x, "sed": sed, "band": band, "wall": ~sed, "plug": sed & ~band, "n": n}


def _sweeps(s: Solver, k: int) -> np.ndarray:
    m, st = s.model, s.state
    for _ in range(k):
        launch(m.passes.plug_anchor, st.n, st, m, s.cells, device="cpu")
        st.anchor, st.anchor_next = st.anchor_next, st.anchor
    return st.anchor.numpy()[: st.n].astype(np.float64)


def test_sweeps_match_the_float64_reference():
    s, b = _bed()
    d_ref = np.full(b["n"], FLOATING)
    done = 0
    for total in (1, 3, 10):
        d = _sweeps(s, total - done)
        for _ in range(total - done):
            d_ref = anchor_sweep_np(b["x"], d_ref, b["wall"], b["plug"], s.scene.h)
        done = total
        fin = d_ref < 1.0e29
        assert fin.sum() > 0 and np.array_equal(fin, d < 1.0e29), total
        assert np.allclose(d[fin], d_ref[fin], rtol=1e-5, atol=1e-7), total


def test_the_bed_under_a_yielded_row_is_anchored_and_the_block_above_floats():
    s, b = _bed()
    reach = s.model.sim.anchor_reach
    d = _sweeps(s, 20)
    lower = b["plug"] & (b["x"][:, 1] < BAND[0])
    upper = b["plug"] & (b["x"][:, 1] > BAND[1])
    # the lower bed's path runs straight down to the floor's top wall layer (centres at -dx/2)
    assert np.allclose(d[lower], b["x"][lower, 1] + 0.5 * DX, rtol=1e-4)
    assert np.all(d[b["band"]] >= FLOATING) and np.all(d[b["wall"]] >= FLOATING)
    # the block above had no path at the start: it counts up and never anchors
    assert np.all(d[upper] >= reach)
    d = _sweeps(s, int(1.2 * reach / DX))
    assert np.all(d[upper] >= reach) and np.all(d[lower] < 0.1)


def test_a_block_that_is_cut_off_floats_within_reach_over_dx_sweeps():
    """Count to infinity: plugs anchored through a path that yields lose their anchor within reach / dx sweeps."""
    s, b = _bed()
    st = s.state
    n = b["n"]
    y_all = np.concatenate([np.zeros(n), np.ones(st.capacity - n)]).astype(np.float32)
    st.yielded.assign(y_all)  # everything un-yielded: the whole bed anchors
    d = _sweeps(s, 12)
    upper = b["plug"] & (b["x"][:, 1] > BAND[1])
    assert np.all(d[upper] < 0.1)
    st.yielded.assign(np.concatenate([np.where(b["band"], 1.0, 0.0), np.ones(st.capacity - n)]).astype(np.float32))
    reach = s.model.sim.anchor_reach
    d = _sweeps(s, int(1.2 * reach / DX))
    assert np.all(d[upper] >= reach)


def test_anchored_plugs_rest_under_a_sliding_layer_and_a_floating_block_is_carried():
    u = 0.1
    s, b = _bed(u_top=u)
    m, st = s.model, s.state
    _sweeps(s, int(1.2 * m.sim.anchor_reach / DX))
    launch(m.passes.plug_velocity, st.n, st, m, s.cells, device="cpu")
    uv = st.uvisc.numpy()[: st.n, :2].astype(np.float64)
    below = b["plug"] & (b["x"][:, 1] < BAND[0]) & (b["x"][:, 1] > BAND[0] - 1.5 * DX)  # the row under the band
    assert below.any() and np.abs(uv[below]).max() < 1e-7  # anchored: the sliding row does not drag it
    above = b["plug"] & (b["x"][:, 1] > BAND[1] + DX)  # the floating block, away from the band
    assert above.any() and np.allclose(uv[above], [u, 0.0], atol=1e-6)


def test_an_anchored_plug_is_at_rest_whatever_velocity_it_carried():
    """Walls never move, so an anchored plug is part of a solid at rest: velocity 0, also for one that stopped
    yielding while it moved (its own velocity) among neighbours that did too. The Shepard mean of walls and
    anchored plugs that it took until session 16 kept such velocities and spread them down through the bed: the
    0.6 m bed of erodible_dambreak2d rose by ~1 mm under the surge (BENCHMARKS.md, "Erosion on a GPU")."""
    s, b = _bed()
    m, st = s.model, s.state
    _sweeps(s, int(1.2 * m.sim.anchor_reach / DX))
    rng = np.random.default_rng(7)
    v = st.vel.numpy()
    seeded = b["plug"] & (b["x"][:, 1] < BAND[0])  # the anchored part of the bed
    v[: b["n"]][seeded, :2] = rng.normal(0.0, 0.01, (int(seeded.sum()), 2)) + [0.0, 0.005]  # creeping upward
    st.vel.assign(v)
    launch(m.passes.plug_velocity, st.n, st, m, s.cells, device="cpu")
    uv = st.uvisc.numpy()[: st.n, :2].astype(np.float64)
    assert seeded.sum() > 20 and np.all(uv[seeded] == 0.0)

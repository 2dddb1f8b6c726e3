"""Particle shifting in the running solver (kernels/shifting_pass.py, eqs. 3.18-3.19, section 3.3.3).

Scenes are small periodic-x strips on the lattice dx = 2^-7 m (positions k dx / 2 are exact in float32, so a
perfect lattice has x_ij without round-off). Shifts are measured on `posd` (float64) around one
`solver.shifter.apply` on the solver's own state and cells, or over solver steps."""

from __future__ import annotations

import numpy as np
import pytest

from scourhpc.build import build_particles
from scourhpc.effects import free_surface as fsn
from scourhpc.effects import shifting as shn
from scourhpc.phases import build_table
from scourhpc.scene import validate
from scourhpc.solver import Solver

DX = 2.0**-7
H = 1.5 * DX
U = 1.0  # m/s, uniform velocity (D' = A h |u| dt > 0)
NX = 24  # strip length in dx (periodic, >= 5h)


def scene(blocks: list[dict], walls: list[dict], ny_top: int, *, sediment: bool = False, ylo: int = -4,
          **physics) -> object:
    """A periodic-x strip NX dx long from y = ylo dx to ny_top dx; blocks/walls in dx units."""
    phases = {"water": {"kind": "liquid", "rho0": 1000.0, "viscosity": 1e-3, "c0": 10.0}}
    if sediment:
        phases["sand"] = {"kind": "sediment", "rho0": 1800.0, "viscosity": 1.0, "c0": 10.0,
                          "yield_stress": 0.0}
    d = {"scene": {"name": "shift", "dim": 2, "dx": DX, "h_over_dx": 1.5, "end_time": 1.0, "gravity": [0.0, 0.0]},
         "domain": {"min": [0.0, ylo * DX], "max": [NX * DX, ny_top * DX], "periodic": ["x"]},
         "phases": phases,
         "fluid": [{"phase": b.get("phase", "water"), "min": [b["x"][0] * DX, b["y"][0] * DX],
                    "max": [b["x"][1] * DX, b["y"][1] * DX], "velocity": [U, 0.0]} for b in blocks],
         "walls": [{"type": "tank", "min": [0.0, w[0] * DX], "max": [NX * DX, w[1] * DX], "sides": w[2]}
                   for w in walls],
         "physics": {"viscosity": "none", "delta_sph": 0.0, "shifting": True}}
    if sediment:
        d["physics"].update({k: False for k in ("yield", "pore_pressure", "rheology", "seepage", "suspension")})
    d["physics"].update(physics)
    return validate(d)


def solver(sc, jitter: float = 0.0, seed: int = 0, jitter_walls: bool = False) -> Solver:
    """Solver on the scene's lattice, fluid (and optionally wall) positions jittered by +-jitter dx."""
    table = build_table(sc)
    p = build_particles(sc, table)
    move = np.ones(p.n, bool) if jitter_walls else p.phase != table.wall_index
    rng = np.random.default_rng(seed)
    p.position[move] += rng.uniform(-jitter, jitter, (int(move.sum()), 2)) * DX
    return Solver(sc, "cpu", particles=p)


def sound_dt(s: Solver) -> float:
    """The sound-speed step of eq. 3.9, what the running solver takes here."""
    return s.scene.courant * s.scene.h / s.model.c_max


def shift_once(s: Solver, dt: float | None = None) -> tuple[np.ndarray, dict, dict]:
    """One apply on sorted arrays: (posd after - before [n, dim], host fields before, stats)."""
    s.neighbours()
    st = s.state
    dim = s.scene.dim
    before = {k: v.copy() for k, v in st.host().items()}  # CPU .numpy() views the device memory
    x0 = st.posd.numpy()[: st.n, :dim].copy()
    s.shifter.apply(st, s.cells, sound_dt(s) if dt is None else dt)
    d = st.posd.numpy()[: st.n, :dim] - x0
    d[:, 0] -= NX * DX * np.round(d[:, 0] / (NX * DX))  # periodic wrap
    return d, before, s.shifter.pop_stats()


def nn_distance(x: np.ndarray, period: float) -> np.ndarray:
    """Nearest-neighbour distance of every point (periodic in x), all pairs."""
    d = x[:, None, :] - x[None, :, :]
    d[..., 0] -= period * np.round(d[..., 0] / period)
    r = np.hypot(d[..., 0], d[..., 1])
    np.fill_diagonal(r, np.inf)
    return r.min(axis=1)


def disorder(s: Solver) -> float:
    """std of the liquid's nearest-neighbour distance / dx (walls count as neighbours)."""
    h = s.state.host()
    nn = nn_distance(h["position"], NX * DX)
    return float(np.std(nn[h["phase"] == 0]) / DX)


CHANNEL = dict(blocks=[{"x": (0, NX), "y": (0, 12)}], walls=[(0, 12, ["y-", "y+"])], ny_top=16)


# --- disorder ------------------------------------------------------------------------------------------------------

def test_shifting_evens_out_a_perturbed_lattice():
    """Repeated applies (velocity held, re-sorted each time) cut the nearest-neighbour scatter of a +-0.25 dx
    jittered channel; the shift points down the concentration gradient (-D' grad C, eq. 3.18)."""
    s = solver(scene(**CHANNEL), jitter=0.25)
    d0 = disorder(s)
    for _ in range(30):
        shift_once(s)
    d1 = disorder(s)
    assert d0 > 0.08
    assert d1 < 0.5 * d0, (d0, d1)


def test_shifting_in_running_solver_reduces_disorder_against_no_shifting():
    """Same jittered channel, 40 solver steps with and without physics.shifting."""
    out = {}
    for on in (True, False):
        sc = scene(**CHANNEL, shifting=on)
        s = solver(sc, jitter=0.25)
        for _ in range(40):
            s.step()
        out[on] = disorder(s)
        assert s.state.n == s.particles.n
    assert out[True] < 0.6 * out[False], out


# --- perfect lattice, flat free surface ----------------------------------------------------------------------------

def test_no_shift_in_a_perfect_lattice_in_uniform_motion():
    """grad C = 0 on a perfect lattice with walls continuing it: |delta r| < 1e-7 dx although D' > 0."""
    s = solver(scene(**CHANNEL))
    d, before, st = shift_once(s)
    assert np.abs(before["velocity"][before["phase"] == 0, 0] - U).max() == 0.0  # D' = A h U dt > 0
    assert np.abs(d).max() < 1e-7 * DX
    assert st["max_shift"] < 1e-7 * DX


def test_flat_free_surface_keeps_tangential_and_drops_normal_shift():
    """Free top surface of a liquid (x-jittered rows: the surface stays flat at y = 12 dx). The free-surface row
    is not shifted (it would otherwise move up by -D' dC/dy); the band below it keeps the tangential (x) part of
    its shift and loses most of the normal (y) part."""
    sc = scene([{"x": (0, NX), "y": (0, 12)}], [(0, 20, ["y-"])], 20)
    table = build_table(sc)
    p = build_particles(sc, table)
    liq = p.phase == 0
    p.position[liq, 0] += np.random.default_rng(3).uniform(-0.2, 0.2, int(liq.sum())) * DX
    s = Solver(sc, "cpu", particles=p)
    dt = sound_dt(s)
    d, before, _ = shift_once(s, dt)
    x, ph = before["position"], before["phase"]
    top = (ph == 0) & (x[:, 1] > 11 * DX)
    # float64 raw shift -D' grad C (eq. 3.18 without the surface treatment), periodic images by tiling
    tiles = np.concatenate([x + [k * NX * DX, 0.0] for k in (-1, 0, 1)])
    vol = np.tile(table.mass[ph] / before["density"], 3)
    gc = shn.grad_c_np(np.c_[tiles, np.zeros(len(tiles))], vol, H, 2)[len(x):2 * len(x), :2]
    raw = -shn.shift_coef_np(2.0, H, before["velocity"], dt)[:, None] * gc
    assert top.sum() == NX and raw[top, 1].min() > 0.01 * DX  # untreated, the surface row would leave the liquid
    assert np.all(d[top] == 0.0)
    # the band row below: tangential part kept, its x shifts follow the raw ones (measured: correlation 0.99, mean
    # magnitude 0.87 of raw), normal part mostly removed (measured: mean |dy| 0.06 of the raw dy; the averaged
    # normal tilts with the jitter)
    below = (ph == 0) & (np.abs(x[:, 1] - 10.5 * DX) < 0.3 * DX)
    assert below.sum() == NX and raw[below, 1].min() > 0.002 * DX
    assert np.corrcoef(d[below, 0], raw[below, 0])[0, 1] > 0.9
    assert 0.5 < np.abs(d[below, 0]).mean() / np.abs(raw[below, 0]).mean() < 1.2
    assert np.abs(d[below, 1]).mean() < 0.25 * raw[below, 1].mean()
    # below the band (rows 0-8: no free-surface particle within 2h) the shift is the raw one
    deep = (ph == 0) & (x[:, 1] < 8.9 * DX)
    assert np.abs(d[deep] - raw[deep]).max() < 1e-4 * np.abs(raw[deep]).max()


def test_repeated_shifting_does_not_spread_a_liquid_block():
    """A jittered 12 x 8 liquid block on a wall, free on three sides, uniform velocity U: 300 shifts (no flow).
    Shifting rearranges the liquid inside its surface; it must not carry surface particles out of it. Measured
    before the free-surface row was exempted (tangential shift on it): the block grew by 0.22-0.24 dx at each
    side and 0.17 dx on top, two particles came loose (nearest neighbour 1.47 dx), the same drift that broke
    up dambreak2d's surge front. Now: no growth, nearest neighbours <= 1.03 dx, the interior still shifted."""
    sc = scene([{"x": (6, 18), "y": (0, 8)}], [(0, 20, ["y-"])], 20)
    s = solver(sc, jitter=0.1, seed=1)
    h0 = s.state.host()
    liq0 = h0["phase"] == 0
    order0 = np.argsort(h0["id"])
    x0 = h0["position"][order0]
    for _ in range(300):
        shift_once(s)
    h = s.state.host()
    liq = h["phase"] == 0
    x = h["position"][np.argsort(h["id"])]
    lq = liq0[order0]
    lo0, hi0 = x0[lq].min(axis=0), x0[lq].max(axis=0)
    lo, hi = x[lq].min(axis=0), x[lq].max(axis=0)
    assert np.all(lo > lo0 - 0.02 * DX) and np.all(hi < hi0 + 0.02 * DX), ((lo0 - lo) / DX, (hi - hi0) / DX)
    assert nn_distance(h["position"], NX * DX)[liq].max() < 1.2 * DX
    assert np.linalg.norm(x[lq] - x0[lq], axis=1).max() > 0.05 * DX  # the interior was shifted


def test_sediment_at_a_free_surface_shifts_freely():
    """Section 3.3.3: the surface treatment is for the liquid only. Liquid (left) and yielded sediment (right)
    side by side, flat free top: the sediment's top row moves up (normal shift), the liquid's does not."""
    sc = scene([{"x": (0, 12), "y": (0, 10)}, {"x": (12, NX), "y": (0, 10), "phase": "sand"}],
               [(0, 20, ["y-"])], 20, sediment=True)
    s = solver(sc)
    d, before, _ = shift_once(s)
    x, ph = before["position"], before["phase"]
    top = x[:, 1] > 9 * DX
    mid_liq = top & (ph == 0) & (np.abs(x[:, 0] - 6 * DX) < 2 * DX)
    mid_sed = top & (ph == 1) & (np.abs(x[:, 0] - 18 * DX) < 2 * DX)
    assert mid_liq.sum() == 4 and mid_sed.sum() == 4
    assert np.abs(d[mid_liq, 1]).max() < 1e-6 * DX
    assert d[mid_sed, 1].min() > 0.01 * DX


# --- who moves ------------------------------------------------------------------------------------------------------

def test_walls_and_unyielded_sediment_never_move():
    """Everything jittered and moving at U; half the sediment flagged unyielded: walls and unyielded sediment
    keep their float64 positions bit for bit; liquid (below its free-surface row) and yielded sediment move."""
    # the yield criterion on (and the stress form it needs): without it the flags are a constant placeholder
    sc = scene([{"x": (0, NX), "y": (0, 6), "phase": "sand"}, {"x": (0, NX), "y": (6, 12)}],
               [(0, 16, ["y-"])], 16, sediment=True, **{"yield": True, "viscosity": "laminar"})
    s = solver(sc, jitter=0.2, jitter_walls=True)
    s.neighbours()
    st = s.state
    ph = st.phase.numpy()[: st.n]
    ids = st.id.numpy()[: st.n]
    vel = st.vel.numpy()
    vel[: st.n, 0] = U  # walls too: their D' would be > 0
    st.vel.assign(vel)
    y = np.ones(st.capacity, np.float32)
    y[: st.n] = np.where((ph == 1) & (ids % 2 == 0), 0.0, 1.0)
    st.yielded.assign(y)
    x0 = st.posd.numpy()[: st.n].copy()
    s.shifter.apply(st, s.cells, sound_dt(s))
    moved = np.any(st.posd.numpy()[: st.n] != x0, axis=1)
    wall = ph == s.model.table.wall_index
    unyielded = (ph == 1) & (ids % 2 == 0)
    assert not moved[wall].any()
    assert not moved[unyielded].any()
    assert moved[(ph == 1) & ~unyielded].mean() > 0.95
    below_top = (ph == 0) & (x0[:, 1] < 10.9 * DX)  # the top row (y = 11.5 dx) is free surface
    assert moved[below_top].mean() > 0.95


def test_counts_mass_density_and_velocity_conserved():
    """An apply changes positions only (rho, u, p, phase, id untouched); 30 solver steps keep every particle
    (same ids, same count per phase, hence the mass m N of each phase) inside the domain, finite."""
    sc = scene([{"x": (0, NX), "y": (0, 10)}], [(0, 16, ["y-"])], 16)
    s = solver(sc, jitter=0.2)
    s.neighbours()
    st = s.state
    keep = {f: getattr(st, f).numpy()[: st.n].copy() for f in ("vel", "phase", "id")}
    rho = st.pos.numpy()[: st.n, 3].copy()
    s.shifter.apply(st, s.cells, sound_dt(s))
    for f, v in keep.items():
        assert np.array_equal(getattr(st, f).numpy()[: st.n], v), f
    assert np.array_equal(st.pos.numpy()[: st.n, 3], rho)
    mass0 = s._mass_by_phase()
    for _ in range(30):
        s.step()
    h = st.host()
    assert st.n == s.particles.n
    assert np.array_equal(np.sort(h["id"]), np.arange(s.particles.n))
    assert s._mass_by_phase() == mass0
    assert np.all(np.isfinite(h["position"]))
    assert h["position"][:, 0].min() >= 0.0 and h["position"][:, 0].max() < NX * DX
    # float32 working copy follows the float64 master
    rel = st.pos.numpy()[: st.n, :2].astype(np.float64) + s.model.origin[:2]
    assert np.abs(rel - h["position"]).max() < 1e-6 * DX * NX


# --- against the float64 reference, stats, cap ----------------------------------------------------------------------

def reference_shift(b: dict, table, dt: float, dim: int) -> np.ndarray:
    """Float64 delta r from the effects' numpy functions: grad C and div r over all particles, free-surface flags
    and the averaged normal over non-wall particles, band within 2h, D' of eq. 3.19, cap; walls and the liquid's
    free-surface row 0."""
    n = len(b["id"])
    x = np.c_[b["position"], np.zeros((n, 3 - dim))]
    u = np.c_[b["velocity"], np.zeros((n, 3 - dim))]
    ph = b["phase"]
    vol = table.mass[ph] / b["density"]
    wall = ph == table.wall_index
    gc = shn.grad_c_np(x, vol, H, dim)
    fs = fsn.is_free_surface_np(fsn.div_r_np(x, vol, H, dim), fsn.free_surface_threshold(dim)) * ~wall
    g_avg = np.zeros_like(gc)
    g_avg[~wall] = fsn.smoothed_grad_c_np(x[~wall], vol[~wall], gc[~wall], H, dim)
    band = fsn.near_surface_np(x, fs, 2 * H) * (ph == 0)
    ref = shn.cap_shift_np(shn.shift_vector_np(gc, fsn.surface_normal_np(g_avg), band, fs * (ph == 0),
                                               shn.shift_coef_np(2.0, H, u, dt)), shn.MAX_SHIFT_FRAC * DX)
    ref[wall] = 0.0
    assert fs.sum() > 10 and band.sum() > fs.sum()
    return ref[:, :dim]


def test_pass_matches_float64_reference():
    """A jittered liquid block on a wall, clear of the periodic seam (the reference needs no images), random
    velocities: the pass equals the float64 reference."""
    sc = scene([{"x": (4, 20), "y": (0, 8)}], [(0, 16, ["y-"])], 16)
    table = build_table(sc)
    p = build_particles(sc, table)
    rng = np.random.default_rng(11)
    p.position[p.phase == 0] += rng.uniform(-0.2, 0.2, (int((p.phase == 0).sum()), 2)) * DX
    p.velocity[:] = rng.normal(0.0, 1.0, p.velocity.shape)
    s = Solver(sc, "cpu", particles=p)
    dt = 0.5 * sound_dt(s)
    d, b, _ = shift_once(s, dt)
    ref = reference_shift(b, table, dt, 2)
    scale = np.abs(ref).max()
    assert scale > 0.01 * DX
    assert np.abs(d - ref).max() < 2e-3 * scale, np.abs(d - ref).max() / scale


def test_pass_matches_float64_reference_3d():
    """The 3-D variant (free-surface threshold 2.4, z components kept): a jittered 8 x 6 x 5 liquid block on a
    floor, periodic x, clear of the seam."""
    d = {"scene": {"name": "shift3d", "dim": 3, "dx": DX, "h_over_dx": 1.5, "end_time": 1.0,
                   "gravity": [0.0, 0.0, 0.0]},
         "domain": {"min": [0.0, 0.0, -4 * DX], "max": [16 * DX, 10 * DX, 10 * DX], "periodic": ["x"]},
         "phases": {"water": {"kind": "liquid", "rho0": 1000.0, "viscosity": 1e-3, "c0": 10.0}},
         "fluid": [{"phase": "water", "min": [4 * DX, 2 * DX, 0.0], "max": [12 * DX, 8 * DX, 5 * DX]}],
         "walls": [{"type": "tank", "min": [0.0, 0.0, 0.0], "max": [16 * DX, 10 * DX, 10 * DX], "sides": ["z-"]}],
         "physics": {"viscosity": "none", "delta_sph": 0.0, "shifting": True}}
    sc = validate(d)
    table = build_table(sc)
    p = build_particles(sc, table)
    rng = np.random.default_rng(12)
    liq = p.phase == 0
    p.position[liq] += rng.uniform(-0.2, 0.2, (int(liq.sum()), 3)) * DX
    p.velocity[:] = rng.normal(0.0, 1.0, p.velocity.shape)
    s = Solver(sc, "cpu", particles=p)
    dt = 0.5 * sound_dt(s)
    dr, b, st = shift_once(s, dt)
    ref = reference_shift(b, table, dt, 3)
    scale = np.abs(ref).max()
    assert scale > 0.01 * DX and np.abs(ref[:, 2]).max() > 0.1 * scale
    assert np.abs(dr - ref).max() < 2e-3 * scale, np.abs(dr - ref).max() / scale
    fs = fsn.div_r_np(b["position"], table.mass[b["phase"]] / b["density"], H, 3) < fsn.free_surface_threshold(3)
    n_liq = int(liq.sum())
    assert st["free_surface_fraction"] == pytest.approx(float(np.mean(fs[b["phase"] == 0])), abs=1.5 / n_liq)


def test_stats_free_surface_fraction_max_shift_and_cap():
    """stats(): free-surface fraction of the liquid (the top row of an 8-row block = 1/8), the largest shift since
    pop_stats(); a huge D' (dt 1000x the step) is capped at 0.2 dx (MAX_SHIFT_FRAC)."""
    sc = scene([{"x": (0, NX), "y": (0, 8)}], [(0, 16, ["y-"])], 16)
    s = solver(sc, jitter=0.2)
    _, before, st = shift_once(s)
    x = before["position"]
    liq = before["phase"] == 0
    tiles = np.concatenate([x + [k * NX * DX, 0.0] for k in (-1, 0, 1)])
    vol = np.tile(s.model.table.mass[before["phase"]] / before["density"], 3)
    div_r = fsn.div_r_np(np.c_[tiles, np.zeros(len(tiles))], vol, H, 2)[len(x):2 * len(x)]
    frac = float(np.mean(div_r[liq] < fsn.free_surface_threshold(2)))
    assert 0.08 < frac < 0.3
    assert st["free_surface_fraction"] == pytest.approx(frac, abs=1.5 / liq.sum())
    assert 0.0 < st["max_shift"] < 0.2 * DX and st["max_shift_dx"] == pytest.approx(st["max_shift"] / DX)
    assert s.shifter.stats()["max_shift"] == 0.0  # popped
    d, _, st = shift_once(s, 1000.0 * sound_dt(s))
    ln = np.hypot(d[:, 0], d[:, 1])
    assert ln.max() == pytest.approx(0.2 * DX, rel=1e-5)
    assert st["max_shift"] == pytest.approx(0.2 * DX, rel=1e-5)
    assert np.mean(ln[liq] > 0.19 * DX) > 0.5


def test_shift_wraps_across_the_periodic_seam():
    """Capped 0.2 dx shifts of a +-0.45 dx jittered channel carry particles across x = 0 / x = L: posd stays in
    [0, L) (float64) and pos.xyz = float32(posd - origin), as integrate.store keeps them."""
    s = solver(scene(**CHANNEL), jitter=0.45, seed=5)
    s.neighbours()
    st = s.state
    x0 = st.posd.numpy()[: st.n].copy()
    s.shifter.apply(st, s.cells, 1000.0 * sound_dt(s))
    x1 = st.posd.numpy()[: st.n]
    crossed = np.abs(x1[:, 0] - x0[:, 0]) > 0.5 * NX * DX
    assert crossed.sum() >= 1
    assert x1[:, 0].min() >= 0.0 and x1[:, 0].max() < NX * DX
    rel = (x1 - s.model.origin).astype(np.float32)
    assert np.array_equal(st.pos.numpy()[: st.n, :3], rel)


def test_solver_calls_the_pass_once_per_step(monkeypatch):
    """The plan without shifting builds no shifter; with it the solver step calls apply once per step."""
    sc = scene(**CHANNEL, shifting=False)
    assert Solver(sc, "cpu").shifter is None
    s = solver(scene(**CHANNEL), jitter=0.1)
    calls = []
    orig = s.shifter.apply
    monkeypatch.setattr(s.shifter, "apply", lambda *a: (calls.append(a[2]), orig(*a)))
    dts = [s.step() for _ in range(3)]
    assert calls == dts and s.shifter.applies == 3  # with the step's own dt (D' of eq. 3.19)


def test_run_json_reports_shifting_per_output(tmp_path):
    import json

    from scourhpc.scene import load_scene
    from scourhpc.solver import Solver

    scene = load_scene("dambreak2d", ["physics.shifting=true", "scene.end_time=0.004",
                                      "output.snapshot_interval=0.002"])
    Solver(scene, "cpu").run(tmp_path / "run", progress=False)
    info = json.loads((tmp_path / "run" / "run.json").read_text())
    log = info["shifting"]
    assert len(log) >= 2
    applied = [e for e in log if e["applies"] > 0]
    assert applied and all(0.0 < e["free_surface_fraction"] < 0.6 for e in applied)
    assert log[-1]["max_shift"] > 0 and log[-1]["max_shift_dx"] <= 0.2 + 1e-6

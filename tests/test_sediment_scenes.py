"""Sediment scenes (paper section 3.4): Bingham Poiseuille against FORMULAS.md section 2, the erodible dam break
stays finite with exact mass per phase, and a water-only scene compiles none of the sediment code."""


import numpy as np
import pytest
import xarray as xr
from bench import BENCH, bench_module, postproc_module
from references import assert_scene_mass

from scourhpc.build import Particles
from scourhpc.scene import load_scene, load_scene_dict, validate
from scourhpc.solver import Solver


def _bingham(y, G=200.0, mu=1.0, tau0=0.6, H=0.01):
    y0 = tau0 / G
    up = G / (2 * mu) * (H - y0) ** 2
    return np.where(np.abs(y) > y0, G / (2 * mu) * ((H - y0) ** 2 - (np.abs(y) - y0) ** 2), up)


@pytest.mark.slow
def test_poiseuille_bingham_profile(tmp_path):
    """Coarse CI resolution H/6, t = 0.3 s (issue 3: within 3 % L2 of Bingham). Measured on the dev VM with the
    linear-fit mirror ghosts of the walls (kernels/walls.py wall_ghosts): L2 = 2.3 %, plug 1.026 u_p at
    0.3 s; steady (0.5-1.2 s) 2.5-2.6 %, plug 1.028 u_p (the Shepard ghosts gave 5.2 %, plug 0.97). Most of what is
    left is the model, not the discretisation: eq. 3.35 with m = 30 s (exp(-m sqrt(II_D)), i.e. Papanastasiou
    m = 15 s per shear rate) has an exact steady profile 2.3 % (L2) from Bingham, plug 4 % faster."""
    scene = load_scene("poiseuille_bingham2d", [f"scene.dx={0.01 / 6}", "scene.end_time=0.3"])
    s = Solver(scene, "cpu")
    info = s.run(tmp_path / "run", progress=False)
    assert info["status"] == "completed"
    h = s.state.host()
    fl = h["phase"] == 0
    y, u = h["position"][fl, 1], h["velocity"][fl, 0]
    ua = _bingham(y)
    l2 = np.sqrt(np.mean((u - ua) ** 2)) / np.sqrt(np.mean(ua**2))
    assert l2 < 0.03, l2
    plug = np.abs(y) < 0.002
    assert abs(u[plug].mean() / 4.9e-3 - 1) < 0.04
    assert np.all(np.abs(h["velocity"][fl, 1]) < 0.05 * 4.9e-3)  # no cross-channel drift


def test_poiseuille_sheared_layers_stay_stable(tmp_path):
    """The tensile instability of the stress form (eq. 3.5) under the channel's shear stress at p ~ 0
    (effects/pressure.py): at H/16 in an 8-column periodic cut, started on the Bingham profile with a 2 dx
    cross-channel mode of 1e-3 u_p, that mode must not grow. Measured on the dev VM: with the scene's
    background_pressure = 5 Pa it decays to 0.5 of its start by 0.12 s; with physics.background_pressure = 0 it
    grows 7x by 0.12 s (19x by 0.15 s: growth rate ~ 33 /s, the H/24 runs blew up from round-off by 0.3 s)."""
    H, n, cols = 0.01, 16, 8
    dx = H / n
    d = load_scene_dict("poiseuille_bingham2d")
    d["scene"].update(dx=dx, end_time=0.12)
    for block in (d["domain"], d["fluid"][0], d["walls"][0]):
        block["max"][0] = cols * dx
    d["probes"][0]["position"][0] = 0.5 * cols * dx
    scene = validate(d)
    p = Solver(scene, "cpu").particles
    fl = p.phase == 0
    up = float(_bingham(np.zeros(1))[0])
    u = p.velocity.copy()
    u[fl, 0] = _bingham(p.position[fl, 1])
    col = np.round(p.position[fl, 0] / dx - 0.5).astype(int)
    u[fl, 1] = 1e-3 * up * np.where(col % 2 == 0, 1.0, -1.0)
    s = Solver(scene, "cpu", particles=Particles(position=p.position, velocity=u, density=p.density, phase=p.phase,
                                                 id=p.id, mirror=p.mirror))
    info = s.run(tmp_path / "run", progress=False)
    assert info["status"] == "completed"
    h = s.state.host()
    vy = np.abs(h["velocity"][h["phase"] == 0, 1]).max()
    assert vy < 1e-3 * up, vy / (1e-3 * up)


def test_erodible_dambreak_short_run(tmp_path):
    scene = load_scene("erodible_dambreak2d", ["scene.dx=0.02", "scene.end_time=0.05",
                                               "output.profile_times=[0.0, 0.05]"])
    s = Solver(scene, "cpu")
    info = s.run(tmp_path / "run", progress=False)
    assert info["status"] == "completed"
    assert_scene_mass(info, scene)
    h = s.state.host()
    for k in ("position", "velocity", "density", "pressure", "concentration"):
        assert np.all(np.isfinite(h[k])), k
    sed = h["phase"] == 1
    # c_v of eq. 3.40 recomputed in float64 from the final state: yielded saturated-sediment volume over all the
    # volume within 2h (i included, walls too). The run's value is from the last evaluation, with the yielded flags
    # before it: measured, 99.3 % of the 3250 mobile particles agree within 6e-7, the rest (next to a particle
    # that yielded in the last step) by up to 0.06, about one neighbour's volume share
    t = s.model.table
    x, ph = h["position"], h["phase"]
    vol = t.mass[ph] / h["density"].astype(np.float64)
    near = np.sum((x[:, None, :] - x[None, :, :]) ** 2, axis=2) < (2 * scene.h) ** 2
    ref = (near @ (vol * (t.sed[ph] > 0.5) * h["yielded"])) / (near @ vol)
    err = np.abs(h["concentration"] - ref)[t.mobile[ph] > 0]
    assert np.mean(err < 1e-5) >= 0.98 and err.max() < 0.15, (np.mean(err < 1e-5), err.max())
    assert h["concentration"][sed].max() > 0.1  # some of the bed's surface did yield
    assert h["yielded"][sed].mean() < 0.5  # most of the bed stays unyielded early on
    # the un-yielded bed below the top rows rests on the floor (effects/plug_anchor.py): before plugs were
    # anchored it was dragged along by the yielded top rows, 1.5-1.9 mm/s on average at 0.05 s
    deep = sed & (h["position"][:, 1] < 0.6 - 3 * scene.dx)
    assert np.linalg.norm(h["velocity"][deep], axis=1).mean() < 5e-4
    ds = xr.open_dataset(tmp_path / "run" / "profiles.nc")
    assert ds.bed_level.dims == ("time", "section", "x") and ds.sizes["time"] == 2
    bed0 = ds.bed_level.isel(time=0, section=0).values
    assert np.nanmax(np.abs(bed0 - 0.6)) < 0.005  # the bed surface starts at 0.6 m, up to the end walls
    fs0 = ds.free_surface.isel(time=0, section=0).values
    up = ds.x.values < -0.1  # up to the back wall
    assert np.nanmax(np.abs(fs0[up] - 0.7)) < 0.005


def test_water_scene_has_no_sediment_code():
    from scourhpc.cli import summary
    from scourhpc.kernels.passes import make_passes
    from scourhpc.plan import resolve

    scene = load_scene("dambreak2d")
    text = "\n".join(summary(scene))
    for name in ("yield", "pore_pressure", "rheology", "seepage", "suspension", "interface_viscosity"):
        assert f"  {name} " not in text
    plan, _ = resolve(scene)
    src = _generated_source(make_passes(plan))
    assert "continuity_pair" in src and "pressure_pair" in src
    for fn in ("hbp_viscosity", "yield_strength", "is_yielded", "pore_pressure", "seepage_pair", "vand_viscosity",
               "concentration", "smagorinsky_nu", "artificial_pair", "interface_viscosity"):
        assert fn not in src, fn
    sed_plan, _ = resolve(load_scene("erodible_dambreak2d"))
    src = _generated_source(make_passes(sed_plan))
    for fn in ("hbp_viscosity", "yield_strength", "is_yielded", "pore_pressure", "seepage_pair", "vand_viscosity",
               "interface_viscosity"):
        assert fn in src, fn


def test_kernels_compile_without_adjoint_code():
    """No module of the solver carries backward (adjoint) kernels: they would double its compile time."""
    from warp._src.context import ModuleBuilder

    from scourhpc.kernels import integrate, neighbours, reduce, sampling
    from scourhpc.kernels.passes import make_passes
    from scourhpc.kernels.shifting_pass import make_shift_kernels
    from scourhpc.parallel import kernels as pk
    from scourhpc.plan import resolve

    plan, _ = resolve(load_scene("erodible_dambreak2d"))
    kernels = [make_passes(plan).rates, make_shift_kernels(False, False).shift, integrate.predictor,
               neighbours.gather, reduce.select_dt, sampling.sample_points, pk.sort_keys]
    for k in kernels:
        assert "_backward" not in ModuleBuilder(k.module, k.module.options).codegen("cpu"), k.key


def test_resume_keeps_the_yielded_flags(tmp_path):
    """A resumed sediment run starts from the snapshot's yielded flags (until session 9 every particle restarted
    yielded, so the first step after --resume integrated the plugs as yielded sediment)."""
    from scourhpc.io.snapshots import read_snapshot
    from scourhpc.restart import particles_from_snapshot

    scene = load_scene("sediment_collapse2d", ["scene.dx=0.01", "scene.end_time=0.1", "output.snapshot_interval=0.1",
                                               "output.profile_times=[0.0]"])
    Solver(scene, "cpu").run(tmp_path / "run", progress=False)
    snap, _ = read_snapshot(sorted((tmp_path / "run" / "particles").glob("snap_*.h5"))[-1])
    assert 0.05 < 1.0 - snap["yielded"].mean() < 0.95  # a mix of plugs and yielded sediment
    parts, t, _ = particles_from_snapshot(tmp_path / "run", scene)
    assert t == pytest.approx(0.1)
    h = Solver(scene, "cpu", particles=parts).state.host()
    order = np.argsort(h["id"])
    assert np.array_equal(h["yielded"][order], snap["yielded"][np.argsort(snap["id"])])


def test_mirror_pressure_walls_are_compiled_only_when_asked():
    """physics.boundary = "mdbc" adds the mirror pressure to the wall-ghost pass; a DBC scene carries none of it."""
    from scourhpc.kernels.passes import make_passes
    from scourhpc.plan import resolve

    dbc = make_passes(resolve(load_scene("dambreak2d"))[0])
    assert dbc.wall_ghosts is not None  # the stress form's ghost velocity
    src = _generated_source(dbc)
    assert "tait_density" not in src and "wall_pressure_value" not in src
    mdbc = make_passes(resolve(load_scene("sediment_collapse2d"))[0])
    assert mdbc.wall_ghosts is not None and mdbc.mirror_passes
    src = _generated_source(mdbc)
    assert "tait_density" in src and "wall_pressure_value" in src


def _generated_source(passes) -> str:
    """C++ that Warp generates for the passes' modules (what gets compiled)."""
    from warp._src.context import ModuleBuilder

    out = []
    for k in (passes.stress, passes.rates, passes.wall_ghosts, passes.plug_velocity):
        if k is None:
            continue
        b = ModuleBuilder(k.module, k.module.options)
        out.append(b.codegen("cpu"))
    return "\n".join(out)


@pytest.mark.slow
def test_collapse_onset_does_not_depend_on_dt(tmp_path):
    """The column's failure at 0.04 s is the same with the viscous number halved (every step half as long).
    Measured on the dev VM: max speed 0.192 / 0.192 m/s, yielded 43 / 44 %, runout 0.2017 / 0.2018 m. Before
    the holding test applied to yielded particles too (effects/yield_dp.py), the run at dt / 2 did not fail at
    all within 0.12 s (4 mm/s, 5-8 % yielded) while the one at dt did."""
    deposit_metrics = bench_module("collapse").deposit_metrics

    dx, out = 0.005, []
    for vn in (0.125, 0.0625):
        scene = load_scene("sediment_collapse2d", [f"scene.dx={dx}", "scene.end_time=0.04",
                                                   "output.profile_times=[0.0]", f"scene.viscous_number={vn}"])
        s = Solver(scene, "cpu")
        info = s.run(tmp_path / f"vn{vn}", progress=False)
        assert info["status"] == "completed"
        out.append((info["steps"], deposit_metrics(s.state.host(), s.model.table.names.index("sand"), dx)))
    (n1, a), (n2, b) = out
    print(f"\nonset at dt: {n1} steps, {a}\nonset at dt/2: {n2} steps, {b}")
    assert n2 > 1.8 * n1  # the second run did take half-length steps
    assert a["max_speed"] > 0.1 and b["max_speed"] > 0.1  # both have failed
    assert abs(a["max_speed"] / b["max_speed"] - 1) < 0.1
    assert abs(a["yielded_fraction"] - b["yielded_fraction"]) < 0.05
    assert abs(a["runout_m"] - b["runout_m"]) < 0.1 * dx


@pytest.mark.slow
def test_sediment_collapse_comes_to_rest(tmp_path):
    """sediment_collapse2d at the coarse dx = 0.01 m (200 particles) to 0.96 s: the column fails, spreads and
    stops. Measured on the dev VM (session 9): at rest from 0.56 s (max speed 2.3 mm/s, 5.5 % of the particles
    flagged yielded by the residual acoustic noise), runout 0.3277 m, slope 16.8 deg. With the paper's DBC walls
    (before physics.boundary = "mdbc") this deposit did not stop before it reached the end wall at x = 0.5 m, at
    8 deg; on mirror walls with plugs that ignored the floor beside yielded sediment, its toe crept at 1 cm/s."""
    from scourhpc.io.snapshots import read_snapshot

    deposit_metrics = bench_module("collapse").deposit_metrics

    dx = 0.01
    scene = load_scene("sediment_collapse2d", [f"scene.dx={dx}", "scene.end_time=0.96",
                                               "output.snapshot_interval=0.16", "output.profile_times=[0.0]"])
    s = Solver(scene, "cpu")
    out = tmp_path / "run"
    info = s.run(out, progress=False)
    assert info["status"] == "completed"
    assert_scene_mass(info, scene)
    sand = s.model.table.names.index("sand")
    hist = {}
    for f in sorted((out / "particles").glob("snap_*.h5")):
        h, at = read_snapshot(f)
        for k in ("position", "velocity", "density", "pressure"):
            assert np.all(np.isfinite(h[k])), k
        hist[round(at["time"], 2)] = deposit_metrics(h, sand, dx)
    print("\ncollapse at rest: " + "; ".join(f"t={t}: runout {m['runout_m']:.4f} m, slope {m['slope_deg']:.1f} deg, "
                                            f"max speed {m['max_speed']:.4f} m/s, p / lithostatic "
                                            f"{m['pressure_over_lithostatic']:.2f}" for t, m in hist.items()))
    ratio = [m["pressure_over_lithostatic"] for m in hist.values()]
    # no pressure locked into the plugs: 0.88-1.04 here; 1.19 at 0.48 s while plug pairs entered eq. 3.4 (that
    # excess grew with resolution: 1.9 at dx = 0.005, 3.9 at dx = 0.0025, BENCHMARKS.md)
    assert 0.8 < min(ratio) and max(ratio) < 1.12
    a, b = hist[0.8], hist[0.96]
    assert b["max_speed"] < 5.0e-3 and b["yielded_fraction"] < 0.15  # at rest
    assert abs(b["runout_m"] - a["runout_m"]) < 0.1 * dx  # and it has stopped spreading
    assert 0.25 < b["runout_m"] < 0.4  # it ran out, and stopped well short of the end wall at 0.5 m
    assert 15.0 < b["slope_deg"] < 20.0  # the acceptance band (paper 16 deg)
    # gauges.nc: the runout history (front_position of the sand, there being no liquid) and the floor pressure
    with xr.open_dataset(out / "gauges.nc") as g:
        front = g["front_position"].sel(time=list(hist), method="nearest").values
        p_floor = g["pressure"].sel(probe="floor_x0.1").values
        assert "sediment" in g["front_position"].attrs["long_name"]
    runout = np.array([m["runout_m"] for m in hist.values()])
    assert np.all(np.abs(front + 0.5 * dx - runout) < 1e-6)  # the largest x of sand with neighbours: no spray here
    assert np.all(np.diff(front) > -0.1 * dx)  # the runout only grows
    # under the middle of the column, rho g H = 2.6 kPa at the start; the deposit there is lower at rest
    assert 0.8 * 2650 * 9.81 * 0.1 < p_floor[0] < 1.2 * 2650 * 9.81 * 0.1 and 0.0 < p_floor[-1] < p_floor[0]


@pytest.mark.slow
def test_sediment_collapse_fails_from_rest(tmp_path):
    """sediment_collapse2d at dx = 0.005 m (800 particles) for the first 0.08 s: the lithostatic column at rest
    must fail at its free face (holding-stress onset, effects/yield_dp.py) while its lower back corner stays
    (mostly) unyielded and at rest; finite, mass exact. Before the onset rule nothing ever yielded (the front
    stayed at 0.2 m). The full collapse (deposit slope at dx = 0.005 after 0.64 s; paper 16 deg) is the
    benchmark workflows/bench/collapse.py. Measured here on the dev VM (session 7): runout 0.2090 m, 41 %
    yielded, max speed 0.41 m/s; the same to 0.1 mm with the viscous number halved (dt / 2), which
    test_collapse_onset_does_not_depend_on_dt checks at 0.04 s."""
    deposit_metrics = bench_module("collapse").deposit_metrics

    dx = 0.005
    scene = load_scene("sediment_collapse2d", [f"scene.dx={dx}", "scene.end_time=0.08",
                                               "output.profile_times=[0.0, 0.08]"])
    s = Solver(scene, "cpu")
    info = s.run(tmp_path / "run", progress=False)
    assert info["status"] == "completed"
    assert_scene_mass(info, scene)
    h = s.state.host()
    sand = s.model.table.names.index("sand")
    m = deposit_metrics(h, sand, dx)
    sed = h["phase"] == sand
    x, z = h["position"][sed, 0], h["position"][sed, 1]
    back = (x < 0.05) & (z < 0.05)  # the lower back corner, far from the failing face
    speed = np.linalg.norm(h["velocity"][sed], axis=1)
    print(f"\ncollapse onset: {info['steps']} steps; {m}; back: yielded {h['yielded'][sed][back].mean():.3f}, "
          f"max speed {speed[back].max():.2e} m/s")
    for k in ("position", "velocity", "density", "pressure"):
        assert np.all(np.isfinite(h[k])), k
    assert m["runout_m"] > 0.2 + dx  # the face has failed and the toe runs out
    assert m["max_speed"] > 0.1  # the failing wedge moves
    assert 0.02 < m["yielded_fraction"] < 0.8  # a failing wedge, not the whole column
    # the back stays put (measured: 9 % of it yielded, the column against the wall; 8e-3 m/s at most)
    assert h["yielded"][sed][back].mean() < 0.2 and speed[back].max() < 0.01


def test_a_resumed_run_writes_the_profiles_from_its_start_on(tmp_path):
    """--resume past some profile times: the new run's profiles.nc holds the remaining times once each (until
    session 10 the run failed at its first record, appending the passed times twice)."""
    import json
    import subprocess
    import sys

    import xarray as xr

    from scourhpc.restart import particles_from_snapshot

    sets = ["scene.dx=0.01", "output.snapshot_interval=0.01", "output.profile_times=[0.0, 0.01, 0.02, 0.03]",
            "scene.end_time=0.03"]
    first = load_scene("sediment_collapse2d", sets)
    first.end_time = 0.02  # as --end-time does: the first segment stops at 0.02 s
    Solver(first, "cpu").run(tmp_path / "a", progress=False)
    scene = load_scene("sediment_collapse2d", sets)
    parts, t0, _ = particles_from_snapshot(tmp_path / "a", scene)
    solver = Solver(scene, "cpu", particles=parts)
    solver.time = t0
    assert solver.run(tmp_path / "b", progress=False)["status"] == "completed"
    with xr.open_dataset(tmp_path / "b" / "profiles.nc") as ds:
        assert np.allclose(ds["time"].values, [0.02, 0.03])
    # the benchmark's history of the two segments (collapse.py --from a b): one row per time, pressure finite
    bench = BENCH / "collapse.py"
    r = subprocess.run([sys.executable, str(bench), "--dx", "0.01", "--from", str(tmp_path / "a"), str(tmp_path / "b"),
                        "--out", str(tmp_path)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    rows = json.loads((tmp_path / "collapse_dx0.01_history.json").read_text())["history"]
    assert [round(row["time"], 6) for row in rows] == [0.0, 0.01, 0.02, 0.03]
    assert all(0.5 < row["pressure_over_lithostatic"] < 2.0 for row in rows)


def test_profiles_next_to_end_walls_read_the_fluid_there():
    """The sample line on an end wall's face sees a support half full of wall: the levels are fractions of the space
    the walls leave, so the column against the back wall reads its 0.1 m there (before: 0.0095 m) and a dry line
    beyond the column reads the floor."""
    from scourhpc.recorders import Columns

    scene = load_scene("sediment_collapse2d", ["scene.dx=0.005"])
    s = Solver(scene, "cpu")
    s.neighbours()  # the cell-sorted state the samplers read
    cols = Columns(s.model, np.array([[0.0], [0.0025], [0.1], [0.3]]))
    surf, bed = cols.levels(s.state, s.cells.starts)
    assert np.allclose(surf[:3], 0.1, atol=0.25 * scene.dx), surf
    assert np.allclose(bed[:3], 0.1, atol=0.25 * scene.dx), bed
    assert abs(surf[3]) < 0.25 * scene.dx and abs(bed[3]) < 0.25 * scene.dx  # dry floor


def test_erodible_shallow_bed_scours_at_the_gate_and_deposits_downstream(tmp_path):
    """Issue 22's coarse check: the 0.06 m bed at dx = 0.02 to 0.5 s is lowered by >= 1 mm near the gate
    (|x| < 0.1 m), the eroded sediment lies ahead of it as a deposit, the bed under the resting column upstream
    stays where it was, and the postproc metrics (postproc/erosion.py) read it so. Before the traction criterion
    (issue 22) the bed's largest lowering was at the back wall (x = -0.5), none at the gate."""
    erosion = postproc_module("erosion")
    scene = load_scene("erodible_dambreak2d_shallow", ["scene.dx=0.02", "scene.end_time=0.5",
                                                       "output.profile_times=[0.0, 0.5]"])
    info = Solver(scene, "cpu").run(tmp_path / "run", progress=False)
    assert info["status"] == "completed"
    ds = erosion.metrics(tmp_path / "run", xmin=-0.98, xmax=0.98).isel(section=0, time=-1)
    assert float(ds.scour_depth) >= 1.0e-3 and abs(float(ds.scour_x)) < 0.1, (float(ds.scour_depth),
                                                                                 float(ds.scour_x))
    assert float(ds.deposit_height) >= 2.0e-3 and float(ds.deposit_x) > 0.05
    prof = xr.open_dataset(tmp_path / "run" / "profiles.nc").isel(section=0)
    x = prof.x.values
    up = (x > -0.9) & (x < -0.3)
    drift = prof.bed_level.isel(time=-1).values[up] - prof.bed_level.isel(time=0).values[up]
    assert np.nanmax(np.abs(drift)) < 5e-4

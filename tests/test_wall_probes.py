"""Wall-pressure sensors ([[wall_probes]], scourhpc/wallprobes.py; issue 27 items 1-2): every formula against an
independent float64 numpy reference, the device queue against a direct sum, the timetable, gauges.nc, the scene
errors, the plot, and the settled tank (rho g (H - z) within 1 % with DBC and mDBC, two resolutions)."""

from __future__ import annotations

import copy
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from scourhpc.io import GaugeWriter
from scourhpc.io.filters import moving_average
from scourhpc.recorders import OutputSchedule
from scourhpc.scene import SceneError, WallProbe, apply_overrides, load_scene_dict, validate
from scourhpc.wallprobes import face_pressure, sensor_points

ROOT = Path(__file__).resolve().parents[1]
RHO, G = 1000.0, 9.81


def _wendland2d(r: np.ndarray, h: float) -> np.ndarray:
    """Wendland C2 in 2-D, written out: 7 / (4 pi h^2) (1 - q/2)^4 (2q + 1), q = r / h < 2."""
    q = r / h
    return np.where(q < 2.0, 7.0 / (4.0 * math.pi * h * h) * (1.0 - 0.5 * q) ** 4 * (2.0 * q + 1.0), 0.0)


# ------------------------------------------------------------------------------------------------ formulas
def test_sensor_points_2d_are_segment_centres_on_the_face():
    face, samp, w = sensor_points([1.61, 0.03], [-1.0, 0.0], 0.005, 0.0075, 0.0025)
    # reference: 2 equal segments of the 5 mm diameter along the face (tangent +-y), centres at +-1.25 mm
    np.testing.assert_allclose(np.sort(face[:, 1]), [0.03 - 0.00125, 0.03 + 0.00125], rtol=0, atol=1e-15)
    np.testing.assert_allclose(face[:, 0], 1.61, rtol=0, atol=0)
    np.testing.assert_allclose(samp, face + [[-0.0075, 0.0]], rtol=0, atol=1e-15)
    np.testing.assert_allclose(w, [0.5, 0.5])
    f0, s0, w0 = sensor_points([0.2, 0.0], [0.0, 1.0], 0.0, 0.01, 0.005)  # a point sensor on the floor
    np.testing.assert_allclose(f0, [[0.2, 0.0]])
    np.testing.assert_allclose(s0, [[0.2, 0.01]])
    assert w0.tolist() == [1.0]


def test_sensor_points_3d_fill_the_disc():
    n = np.array([1.0, 1.0, 0.0]) / math.sqrt(2.0)
    x0 = np.array([0.5, 0.2, 0.1])
    face, samp, w = sensor_points(x0, n, 0.02, 0.003, 0.001)
    rel = face - x0
    assert np.all(np.abs(rel @ n) < 1e-14)  # on the face's plane
    assert np.all(np.linalg.norm(rel, axis=1) <= 0.01 + 1e-12)  # inside the disc
    np.testing.assert_allclose(rel.mean(0), 0.0, atol=1e-15)  # centred on the sensor
    assert abs(w.sum() - 1.0) < 1e-14 and np.ptp(w) == 0.0
    # midpoint grid of spacing 1 mm clipped to the disc: its area count ~ pi r^2 / 1 mm^2 (314)
    assert abs(len(w) - math.pi * 100) < 20
    np.testing.assert_allclose(samp - face, np.tile(0.003 * n, (len(w), 1)), atol=1e-15)


def test_face_pressure_against_reference():
    rng = np.random.default_rng(1)
    sums = rng.uniform(0.2, 1.0, (5, 3, 4))
    sums[..., 3] *= 3000.0
    sums[1, 2, :2] = 0.0  # a dry point
    g, n, d = (0.0, -9.81), (0.0, 1.0), 0.0123
    p = face_pressure(sums, RHO, g, n, d)
    fluid = sums[..., 0] + sums[..., 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        ref = sums[..., 3] / fluid + RHO * 9.81 * d  # floor sensor: the face lies d below the sample point
    ref[1, 2] = 0.0
    np.testing.assert_allclose(p, ref, rtol=1e-14)
    side = face_pressure(sums, RHO, g, (-1.0, 0.0), d)  # a side wall: no head across a horizontal offset
    np.testing.assert_allclose(side[0], sums[0, :, 3] / fluid[0], rtol=1e-14)


def test_moving_average_against_loop():
    rng = np.random.default_rng(2)
    t = np.cumsum(rng.uniform(0.5e-3, 1.5e-3, 200))
    y = rng.normal(size=200)
    y[[3, 50, 51]] = np.nan
    win = 0.005
    got = moving_average(t, y, win)
    ref = np.empty(200)
    for i in range(200):
        sel = (np.abs(t - t[i]) <= 0.5 * win * (1 + 1e-9)) & np.isfinite(y)
        ref[i] = y[sel].mean()
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-14)


# ---------------------------------------------------------------------------------------- timetable, file
def test_wall_timetable_runs_each_sensor_at_its_own_rate():
    out = validate(_tank())
    sched = OutputSchedule(out.output, end=0.01, wall_intervals=[0.001, 0.003])
    times, dues = [], []
    t = 0.0
    while t < 0.01 - 1e-12:
        due = sched.wall_due(t)
        if due is not None:
            times.append(t)
            dues.append(due.tolist())
        sched.due("gauge", t)
        sched.due("snapshot", t)
        t = min(sched.next_time(), 0.01)
        if t >= 0.01 - 1e-12:
            due = sched.wall_due(t, final=True)
            if due is not None:
                times.append(t)
                dues.append(due.tolist())
            break
    np.testing.assert_allclose(times, np.arange(11) * 0.001, atol=1e-12)
    assert [d[1] for d in dues] == [k % 3 == 0 or k == 10 for k in range(11)]
    assert all(d[0] for d in dues)
    sched.book_walls(0.004)
    np.testing.assert_allclose(sched.wall_next, [0.005, 0.006])


def _probe(name, **kw):
    base = dict(position=(1.0, 0.1), normal=(-1.0, 0.0), diameter=0.01, interval=0.001, filter_window=0.0,
                offset=0.01)
    return WallProbe(name=name, **{**base, **kw})


def test_gauges_nc_wall_variables(tmp_path):
    walls = [_probe("A", filter_window=0.004), _probe("B", position=(1.0, 0.3))]
    w = GaugeWriter(tmp_path / "g.nc", scene_name="s", version="v", dim=2, gauge_names=[], gauge_xy=np.zeros((0, 1)),
                    probe_names=[], probe_xyz=np.zeros((0, 2)), has_front=False, wall_probes=walls)
    t = np.arange(10) * 0.001
    p = np.stack([np.arange(10.0), np.where(np.arange(10) % 2 == 0, 5.0, np.nan)], 1)
    w.append_wall(t[:4], p[:4])
    w.append_wall(t[4:], p[4:])
    with pytest.raises(ValueError, match="do not follow"):
        w.append_wall(t[:1], p[:1])
    w.flush()
    ds = xr.open_dataset(tmp_path / "g.nc")
    assert ds["wall_pressure"].dims == ("wall_time", "wall_probe")
    assert ds["wall_pressure"].attrs["units"] == "Pa" and ds["wall_pressure_filtered"].attrs["units"] == "Pa"
    np.testing.assert_array_equal(ds["wall_pressure"].values, p)
    np.testing.assert_allclose(ds["wall_pressure_filtered"].sel(wall_probe="A").values,
                               moving_average(t, p[:, 0], 0.004))
    assert np.all(np.isnan(ds["wall_pressure_filtered"].sel(wall_probe="B").values))  # no window: no filter
    np.testing.assert_array_equal(ds["wall_pressure_filtered"].attrs["filter_window"], [0.004, 0.0])
    np.testing.assert_array_equal(ds["wall_probe_y"].values, [0.1, 0.3])
    np.testing.assert_array_equal(ds["wall_normal_x"].values, [-1.0, -1.0])
    for c in ("wall_time", "wall_probe_x", "wall_probe_diameter", "wall_filter_window"):
        assert ds[c].attrs["units"], c
    assert "time" in ds.dims  # the gauges' own axis stays (the contract's)


# --------------------------------------------------------------------------------------------- scene errors
def _tank(dx: float = 0.02, boundary: str = "dbc", end: float = 0.5, zs=(0.05, 0.1, 0.2, 0.3)) -> dict:
    d = apply_overrides(load_scene_dict("hydrostatic2d"), [f"scene.dx={dx}", f"scene.end_time={end}",
                                                           f'physics.boundary="{boundary}"'])
    d["wall_probes"] = [{"name": f"z{round(z * 1000)}", "position": [0.4, z], "normal": [-1.0, 0.0],
                         "diameter": 0.02, "interval": 0.005, "filter_window": 0.05} for z in zs]
    d["wall_probes"].append({"name": "floor", "position": [0.2, 0.0], "normal": [0.0, 1.0], "diameter": 0.02,
                             "interval": 0.01})
    return d


BAD = [
    ("colour", "red", "wall_probes[0].colour: unknown key"),
    ("position", [0.3, 0.2], "wall_probes[0].position = [0.3, 0.2] (z50) is on no wall face"),
    ("position", [0.9, 0.2], "is outside the domain"),
    ("position", [0.4], "wall_probes[0].position: expected a list of 2 numbers"),
    ("normal", [1.0, 0.0], "does not point into the fluid from its face; use the unit vector along -x (tank)"),
    ("normal", [0.0, 0.0], "wall_probes[0].normal = [0.0, 0.0] (z50): the zero vector has no direction"),
    ("diameter", -0.01, "wall_probes[0].diameter = -0.01: must be >= 0"),
    ("diameter", 0.2, "wall_probes[0].diameter = 0.2 m (z50): the sensor reaches past the edge of its face"),
    ("interval", 0.0, "wall_probes[0].interval = 0.0: must be > 0"),
    ("filter_window", 0.006, "wall_probes[0].filter_window = 0.006 s (z50) averages fewer than 2 samples"),
    ("offset", 1.0, "wall_probes[0].offset = 1 m (z50) puts its sample points outside the domain"),
    ("name", "floor", "wall_probes: names must be unique"),
]


@pytest.mark.parametrize("key,value,msg", BAD)
def test_bad_wall_probe_is_one_clear_error(key, value, msg):
    d = copy.deepcopy(_tank())
    d["wall_probes"][0][key] = value
    with pytest.raises(SceneError) as e:
        validate(d)
    assert msg in str(e.value), str(e.value)


def test_check_exits_2_on_a_bad_wall_probe(tmp_path):
    import tomli_w

    d = _tank()
    d["wall_probes"][0]["normal"] = [1.0, 0.0]
    path = tmp_path / "bad.toml"
    path.write_bytes(tomli_w.dumps(d).encode())
    r = subprocess.run([sys.executable, "-m", "scourhpc", "check", str(path)], capture_output=True, text=True,
                       cwd=ROOT)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert r.stderr.strip().count("\n") == 0 and "wall_probes[0].normal" in r.stderr


# ------------------------------------------------------------------------------------------------- device
def test_device_queue_matches_direct_float64_sum(tmp_path):
    """WallSensors on a built (unsettled) tank: the queued device sums, drained over several buffers, against
    Shepard sums written out in numpy over the state's particles."""
    from scourhpc.solver import Solver
    from scourhpc.wallprobes import WallSensors

    sc = validate(_tank())
    s = Solver(sc, "cpu")
    s.neighbours()
    ws = WallSensors(s.model, capacity=2)
    got = []
    for k in range(5):  # 5 samples through a 2-slot buffer: two full drains and a remainder
        out = ws.sample(0.001 * k, np.ones(ws.n_sensors, bool), s.state, s.cells.starts)
        if out is not None:
            got.append(out)
    got.append(ws.drain())
    t = np.concatenate([g[0] for g in got])
    p = np.concatenate([g[1] for g in got])
    np.testing.assert_allclose(t, 0.001 * np.arange(5))
    h = s.state.host()
    fluid = h["phase"] != s.model.table.wall_index
    x, rho, pr = h["position"][fluid], h["density"][fluid], h["pressure"][fluid]
    vol = s.model.table.mass[h["phase"][fluid]] / rho
    ref = []
    for w in sc.wall_probes:
        face, samp, wt = sensor_points(w.position, w.normal, w.diameter, w.offset, 0.5 * sc.dx)
        r = np.linalg.norm(samp[:, None, :] - x[None, :, :2], axis=2)
        vw = vol[None, :] * _wendland2d(r, sc.h)
        pk = (vw * pr).sum(1) / vw.sum(1) - RHO * w.offset * np.dot(sc.gravity, w.normal)
        ref.append(float(pk @ wt))
    for row in p:
        np.testing.assert_allclose(row, ref, rtol=2e-5)
    assert np.all(np.array(ref) > 500.0)


def test_wall_kernel_not_compiled_without_sensors():
    code = ("import warp as wp, sys; wp.config.quiet = True; wp.init()\n"
            "from scourhpc.scene import load_scene\nfrom scourhpc.recorders import Recorders\n"
            "from scourhpc.model import Model\nimport tempfile\n"
            "m = Model(load_scene('hydrostatic2d'), 'cpu')\n"
            "r = Recorders(m, tempfile.mkdtemp(), write=False)\n"
            "print(r.walls is None, 'scourhpc.kernels.wall_sampling' in sys.modules)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert r.stdout.split()[-2:] == ["True", "False"], r.stdout + r.stderr


# ------------------------------------------------------------------------------------------ settled tanks
def _settled(tmp_path, d, name):
    from scourhpc.solver import Solver

    sc = validate(d)
    info = Solver(sc, "cpu").run(tmp_path / name, progress=False)
    assert info["status"] == "completed"
    ds = xr.open_dataset(tmp_path / name / "gauges.nc")
    late = ds["wall_time"] >= ds["wall_time"].values[-1] - 0.1  # the last 0.1 s: the settled state
    return sc, ds, ds["wall_pressure"].where(late).mean("wall_time")


@pytest.mark.parametrize("boundary", ["dbc", "mdbc"])
def test_settled_tank_reads_hydrostatic_within_1_percent(tmp_path, boundary):
    H = 0.4
    sc, ds, p = _settled(tmp_path, _tank(boundary=boundary), boundary)
    for w in sc.wall_probes:
        ref = RHO * 9.81 * (H - w.position[1])
        err = float(p.sel(wall_probe=w.name)) / ref - 1.0
        assert abs(err) < 0.01, (boundary, w.name, err)
    # the filtered trace is there, with its window, and agrees with the raw mean once settled
    f = ds["wall_pressure_filtered"].sel(wall_probe="z100").values
    assert abs(f[-5] / (RHO * 9.81 * 0.3) - 1.0) < 0.01
    assert ds["wall_pressure_filtered"].attrs["filter_window"][0] == 0.05
    # the floor sensor samples at its own 10 ms interval: every other 5 ms sample is NaN
    fl = ds["wall_pressure"].sel(wall_probe="floor").values
    assert np.isnan(fl[1:-1:2]).all() and np.isfinite(fl[0:-1:2]).all()


def test_still_column_against_a_wall_at_two_resolutions(tmp_path):
    """A 0.2 m column in a 0.2 m tank at H/10 and H/20: every wall sensor within 1 % of rho g (H - z)."""
    H = 0.2
    for dx in (0.02, 0.01):
        d = apply_overrides(load_scene_dict("hydrostatic2d"), [
            f"scene.dx={dx}", "scene.end_time=0.35", "fluid.0.max=[0.2, 0.2]", "walls.0.max=[0.2, 0.3]",
            "domain.max=[0.25, 0.35]", "gauges.0.position=[0.1]", "probes.0.position=[0.1, 0.0]",
            "probes.1.position=[0.1, 0.1]"])
        d["wall_probes"] = [{"name": f"z{round(z * 1000)}", "position": [0.0, z], "normal": [1.0, 0.0],
                             "diameter": 0.01, "interval": 0.005} for z in (0.04, 0.08, 0.12)]
        sc, ds, p = _settled(tmp_path, d, f"col{dx}")
        for w in sc.wall_probes:
            err = float(p.sel(wall_probe=w.name)) / (RHO * 9.81 * (H - w.position[1])) - 1.0
            assert abs(err) < 0.01, (dx, w.name, err)


def test_wall_run_directory_passes_the_contract_and_plots(tmp_path):
    from scourhpc.plot import plot_run
    from scourhpc.solver import Solver

    d = _tank(dx=0.04, end=0.05)
    d["domain"]["min"] = [-0.15, -0.15]
    d["domain"]["max"] = [0.55, 0.6]
    sc = validate(d)
    Solver(sc, "cpu").run(tmp_path / "run", progress=False)
    checker = ROOT / "tests" / "contract" / "check_run.py"
    r = subprocess.run([sys.executable, str(checker), str(tmp_path / "run")], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    paths = [Path(p).name for p in plot_run(tmp_path / "run")]
    assert "probes.png" in paths
    ds = xr.open_dataset(tmp_path / "run" / "gauges.nc")
    assert ds.sizes["wall_time"] == 11 and ds.sizes["wall_probe"] == 5


def test_plot_has_a_panel_per_wall_sensor(tmp_path, monkeypatch):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from scourhpc import plot

    w = GaugeWriter(tmp_path / "g.nc", scene_name="s", version="v", dim=2, gauge_names=[], gauge_xy=np.zeros((0, 1)),
                    probe_names=[], probe_xyz=np.zeros((0, 2)), has_front=False,
                    wall_probes=[_probe("A", filter_window=0.004), _probe("B", position=(1.0, 0.3))])
    w.append_wall(np.arange(10) * 0.001, np.ones((10, 2)))
    seen = []
    monkeypatch.setattr(plot, "_save", lambda fig, path: seen.append((path.name, len(fig.axes))) or path)
    plot.plot_gauges(w.dataset(), tmp_path, "s")
    plt.close("all")
    assert seen == [("probes.png", 2)]


def test_resume_in_place_keeps_the_wall_trace_bit_for_bit(tmp_path):
    """A run stopped at a snapshot and resumed in place writes the same wall samples as the run never stopped:
    the samples up to the snapshot are taken back from gauges.nc and the sensors' timetable booked from them."""
    import tomli_w

    from scourhpc.cli import main

    d = _tank(dx=0.04, end=0.04)
    d["domain"]["min"], d["domain"]["max"] = [-0.15, -0.15], [0.55, 0.6]
    d["output"]["snapshot_interval"] = 0.02
    scene = tmp_path / "tank.toml"
    scene.write_bytes(tomli_w.dumps(d).encode())
    base = ["run", str(scene), "--device", "cpu", "--no-progress"]
    assert main([*base, "--out", str(tmp_path / "full")]) == 0
    assert main([*base, "--out", str(tmp_path / "part"), "--end-time", "0.02"]) == 0
    assert main([*base, "--resume", str(tmp_path / "part"), "--end-time", "0.04"]) == 0
    with xr.open_dataset(tmp_path / "full" / "gauges.nc") as a, xr.open_dataset(tmp_path / "part" / "gauges.nc") as b:
        assert a.sizes["wall_time"] == 9
        np.testing.assert_array_equal(a["wall_time"].values, b["wall_time"].values)
        np.testing.assert_array_equal(a["wall_pressure"].values, b["wall_pressure"].values)
        np.testing.assert_array_equal(a["wall_pressure_filtered"].values, b["wall_pressure_filtered"].values)


def test_check_names_the_wall_probes():
    r = subprocess.run([sys.executable, "-m", "scourhpc", "check", "wallimpact2d"], capture_output=True, text=True,
                       cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert "wall probes  4 (S3mm, S15mm, S30mm, S80mm), every 0.0005 s: 1400 samples" in r.stdout


def test_wallimpact2d_is_the_issue_geometry():
    from scourhpc.scene import load_scene

    s = load_scene("wallimpact2d")
    fluid, tank = s.fluid[0], s.walls[0]
    assert (fluid.min, fluid.max) == ((0.0, 0.0), (0.6, 0.3)) and tank.max[0] == 1.61
    assert [w.position for w in s.wall_probes] == [(1.61, z) for z in (0.003, 0.015, 0.030, 0.080)]
    assert all(w.normal == (-1.0, 0.0) and w.filter_window == 0.005 for w in s.wall_probes)

"""The bed map (issue 26, output.bed_map -> bed.nc): volume integrals against analytic volumes and a plain numpy
reference, the vectorised column levels against recorders.Columns, and a coarse 3-D sediment box in a tank run on
1 and 2 ranks (bit-identical maps), resumed in place, checked by check_run.py and plotted."""

from __future__ import annotations

import math
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from scourhpc.io.bedmap import BedMapWriter, bed_volumes, cell_centres
from scourhpc.params import SceneError
from scourhpc.scene import validate

ROOT = Path(__file__).resolve().parents[1]
DX = 0.04
BLOCK = ((0.32, 0.64), (0.08, 0.32), 0.12)  # the sand block's x and y ranges and its top [m]
TANK = ((0.0, 0.8), (0.0, 0.4))

# a sediment box beside a water column in a tank, dx = 0.04 (3 912 particles, 12 steps to 0.006 s)
SCENE = f"""
[scene]
name = "sedbox3d"
dim = 3
dx = {DX}
end_time = 0.006

[domain]
min = [-0.15, -0.15, -0.15]
max = [0.95, 0.55, 0.55]

[phases.water]
kind = "liquid"
rho0 = 1000.0
viscosity = 1.0e-3
c0 = "auto"

[phases.sand]
kind = "sediment"
rho0 = 1540.0
viscosity = 0.01
max_viscosity = 200.0
c0 = "auto"
friction_angle = 31.0
porosity = 0.42
permeability = 0.01

[[fluid]]
phase = "sand"
min = [0.32, 0.08, 0.0]
max = [0.64, 0.32, 0.12]

[[fluid]]
phase = "water"
min = [0.0, 0.0, 0.0]
max = [0.24, 0.4, 0.24]

[[walls]]
type = "tank"
name = "tank"
min = [0.0, 0.0, 0.0]
max = [0.8, 0.4, 0.4]
sides = ["x-", "x+", "y-", "y+", "z-"]

[[gauges]]
name = "column"
position = [0.12, 0.2]
[[gauges]]
name = "bed"
position = [0.48, 0.2]

[output]
gauge_interval = 0.001
snapshot_interval = 0.003
profile_times = [0.0, 0.003, 0.006]
bed_map = true
bed_map_dx = 0.02
bed_map_x = [0.0, 0.8]
bed_map_y = [0.0, 0.4]
"""


# ------------------------------------------------------------------------------------------- volume integrals
def test_volumes_of_a_scour_hole_and_a_mound():
    """A Gaussian scour hole (depth 2 cm, sigma 0.25 m) and a Gaussian mound (1.5 cm, sigma 0.2 m) on a flat bed
    of a 6 x 3 m map: eroded and deposited volumes equal the analytic A 2 pi sigma^2 over the map (the midpoint
    sum of a resolved Gaussian is exact to round-off) and a plain float64 loop over the cells; the writer stores
    them."""
    step = 0.025
    x, y = cell_centres(0.0, 6.0, step), cell_centres(0.0, 3.0, step)
    assert len(x) == 240 and len(y) == 120 and np.isclose(x[1] - x[0], step)
    gx, gy = np.meshgrid(x, y)
    bed0 = np.full(gx.shape, 0.1)
    hole = 0.02 * np.exp(-((gx - 1.5) ** 2 + (gy - 1.5) ** 2) / (2 * 0.25**2))
    mound = 0.015 * np.exp(-((gx - 4.5) ** 2 + (gy - 1.5) ** 2) / (2 * 0.2**2))
    bed = bed0 - hole + mound
    ero, dep = bed_volumes(bed, bed0, step * step)

    # the tails beyond the map (1e-9) and the overlap of the two (the mound hides the hole's tail: 1e-10)
    def gauss_volume(a, sigma, cx, cy):
        share = [0.5 * (math.erf((hi - c) / (sigma * math.sqrt(2))) - math.erf((lo - c) / (sigma * math.sqrt(2))))
                 for lo, hi, c in ((0.0, 6.0, cx), (0.0, 3.0, cy))]
        return a * 2 * math.pi * sigma**2 * share[0] * share[1]

    assert ero == pytest.approx(gauss_volume(0.02, 0.25, 1.5, 1.5), rel=1e-9)
    assert dep == pytest.approx(gauss_volume(0.015, 0.2, 4.5, 1.5), rel=1e-9)
    # independent reference: cell by cell in float64
    ref_e = ref_d = 0.0
    for j in range(len(y)):
        for i in range(len(x)):
            d = float(bed[j, i]) - float(bed0[j, i])
            ref_e += max(0.0, -d) * step * step
            ref_d += max(0.0, d) * step * step
    assert ero == pytest.approx(ref_e, rel=1e-12) and dep == pytest.approx(ref_d, rel=1e-12)
    # a NaN cell (a line meeting nothing) counts for nothing; a flat change is its area times the height
    bed_nan = bed.copy()
    bed_nan[0, 0] = np.nan
    assert bed_volumes(bed_nan, bed0, step * step) == pytest.approx((ero, dep), rel=1e-12)
    assert bed_volumes(bed0 + 0.01, bed0, step * step)[1] == pytest.approx(6.0 * 3.0 * 0.01, rel=1e-12)
    # through the writer: bed0 is the first sample, bed_change the difference
    w = BedMapWriter("unused.nc", scene_name="s", version="0", x=x, y=y, cell_dx=step, cell_dy=step)
    w.append(0.0, bed0, bed0 + 0.2)
    w.append(1.0, bed, bed + 0.2)
    ds = w.dataset()
    assert ds["bed_level"].dims == ("time", "y", "x")
    assert ds["eroded_volume"].values[0] == 0.0 and ds["deposited_volume"].values[0] == 0.0
    assert ds["eroded_volume"].values[1] == pytest.approx(ref_e, rel=1e-12)
    assert ds["deposited_volume"].values[1] == pytest.approx(ref_d, rel=1e-12)
    assert np.array_equal(ds["bed_change"].values[1], bed - bed0)
    for name in list(ds.data_vars) + list(ds.coords):
        assert ds[name].attrs.get("units") and ds[name].attrs.get("long_name"), name
    with pytest.raises(ValueError, match="does not follow"):
        w.append(1.0, bed, bed)


def test_vectorised_crossings_equal_the_column_rules():
    """levels.crossing_heights / floor_tops give levels.crossing_height / floor_top for every row, bit for bit:
    random rows, rows all above or all below 1/2, a crossing at the top sample, a lid above the floor."""
    from scourhpc.levels import crossing_height, crossing_heights, floor_top, floor_tops

    rng = np.random.default_rng(26)
    z = np.linspace(-0.1, 0.5, 31)
    f = rng.uniform(0.0, 1.0, (200, len(z)))
    f[0], f[1], f[2] = 1.0, 0.0, np.linspace(0.0, 1.0, len(z))
    f[3] = np.where((z < 0.0) | (z > 0.4), 1.0, 0.1)  # floor and lid
    f[4] = np.where(z < 0.2, 0.9, 0.1)
    for vec, scalar in ((crossing_heights, crossing_height), (floor_tops, floor_top)):
        got = vec(z, f)
        ref = np.array([scalar(z, row) for row in f])
        assert np.array_equal(got, ref, equal_nan=True), (vec.__name__, np.nonzero(got != ref))


# ------------------------------------------------------------------------------------------- scene keys
def _scene(**output) -> dict:
    d = tomllib.loads(SCENE)
    d["output"].update(output)
    return d


def test_bed_map_keys_validate():
    s = validate(_scene())
    assert s.output.bed_map and s.output.bed_map_dx == 0.02 and s.output.bed_map_z is None
    off = validate(_scene(bed_map=False))
    assert not off.output.bed_map
    for bad, say in (({"bed_map_x": [0.5, 0.2]}, "x0 < x1"), ({"bed_map_y": [0.0, 9.0]}, "in the domain"),
                     ({"profile_times": []}, "profile_times"), ({"bed_map_dx": 0.0}, "bed_map_dx")):
        with pytest.raises(SceneError, match=say):
            validate(_scene(**bad))
    no_sed = _scene()
    del no_sed["phases"]["sand"]
    no_sed["fluid"] = no_sed["fluid"][1:]
    with pytest.raises(SceneError, match="no sediment phase"):
        validate(no_sed)
    from scourhpc.scene import load_scene

    with pytest.raises(SceneError, match="2-D"):
        load_scene("erodible_dambreak2d", ["output.bed_map=true"])


def test_a_scene_without_the_map_builds_none(tmp_path):
    """The map costs nothing where the scene does not ask for it: no BedMap, no bed.nc."""
    from scourhpc.recorders import Recorders
    from scourhpc.solver import Solver

    s = Solver(validate(_scene(bed_map=False)), "cpu")
    rec = Recorders(s.model, tmp_path)
    assert rec.bedmap is None
    rec.flush()
    assert not (tmp_path / "bed.nc").exists()


def test_map_levels_equal_columns_and_cost():
    """The map's levels are recorders.Columns' on the same lines and heights, bit for bit (a change to the
    column rules that the map does not follow fails here); prints the cost of one sample on this CPU."""
    import time

    from scourhpc.bedmap import BedMap
    from scourhpc.recorders import Columns, Sampler
    from scourhpc.solver import Solver

    s = Solver(validate(_scene()), "cpu")
    s.neighbours()
    bm = BedMap(s.model, "unused", write=False)
    bm.per_launch = 97  # several launches, the last one short
    t0 = time.perf_counter()
    surf, bed = bm.levels(s.state, s.cells.starts)
    cost = time.perf_counter() - t0
    cols = Columns(s.model, bm.lines)
    pts = np.empty((len(bm.lines), len(bm.z), 3))
    pts[:, :, :2] = bm.lines[:, None]
    pts[:, :, 2] = bm.z
    cols.z, cols.sampler = bm.z, Sampler(s.model, pts.reshape(-1, 3))
    surf_c, bed_c = cols.levels(s.state, s.cells.starts)
    assert surf.shape == bed.shape == (20, 40)
    assert np.array_equal(surf.ravel(), surf_c, equal_nan=True)
    assert np.array_equal(bed.ravel(), bed_c, equal_nan=True)
    print(f"bed map: {len(bm.lines)} columns x {len(bm.z)} heights, {cost:.3f} s per sample on the CPU")


# ------------------------------------------------------------------------------------------- runs
def _env() -> dict:
    e = {k: v for k, v in os.environ.items() if not k.startswith("SCOURHPC_")}
    e.update(PYTHONPATH=str(ROOT), PYTHONUNBUFFERED="1")
    return e


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "scourhpc", "run", *args, "--device", "cpu", "--no-progress"],
                          capture_output=True, text=True, cwd=ROOT, env=_env(), timeout=300)


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> dict[str, Path]:
    from test_parallel import _mpi_ready, mpirun

    base = tmp_path_factory.mktemp("bedmap")
    scene = base / "sedbox3d.toml"
    scene.write_text(SCENE)
    out = {"scene": scene, "n1": base / "n1"}
    r = _cli(str(scene), "--out", str(out["n1"]))
    assert r.returncode == 0, r.stderr
    if _mpi_ready():
        out["n2"] = base / "n2"
        r = mpirun(2, out["n2"], [str(scene)])
        assert r.returncode == 0, r.stdout + r.stderr
    return out


def test_bed_map_at_the_start_is_the_block_and_the_floor(runs):
    with xr.open_dataset(runs["n1"] / "bed.nc") as ds:
        assert ds.attrs["Conventions"] == "CF-1.8" and ds.attrs["scene"] == "sedbox3d" and ds.attrs["source"]
        for name in list(ds.data_vars) + list(ds.coords):
            assert ds[name].attrs.get("units") and ds[name].attrs.get("long_name"), name
        assert np.allclose(ds["time"].values, [0.0, 0.003, 0.006])
        with xr.open_dataset(runs["n1"] / "profiles.nc") as prof:  # the same times; profiles keep their dims
            assert np.array_equal(prof["time"].values, ds["time"].values)
            assert prof["bed_level"].dims == ("time", "section", "x")
        x, y = ds["x"].values, ds["y"].values
        assert np.allclose(np.diff(x), 0.02) and np.allclose(np.diff(y), 0.02)
        assert x[0] == pytest.approx(0.01) and y[-1] == pytest.approx(0.39)
        bed0 = ds["bed_level"].isel(time=0).values
        gx, gy = np.meshgrid(x, y)
        (bx0, bx1), (by0, by1), top = BLOCK

        def inside(m):  # the block's footprint shrunk (m < 0: grown) by m
            return (gx > bx0 + m) & (gx < bx1 - m) & (gy > by0 + m) & (gy < by1 - m)

        over = inside(DX)  # kernel smoothing rounds the block's edges over ~h: its interior, one dx in
        assert over.sum() >= 50
        assert np.all(np.abs(bed0[over] - top) < DX / 2), bed0[over]
        # the floor (z = 0) away from the block and the tank's side walls (their faces lie within the support)
        (tx0, tx1), (ty0, ty1) = TANK
        floor = ~inside(-DX) & (gx > tx0 + DX) & (gx < tx1 - DX) & (gy > ty0 + DX) & (gy < ty1 - DX)
        assert floor.sum() >= 200
        assert np.all(np.abs(bed0[floor]) < DX / 2), bed0[floor]
        # the water column's surface over its footprint (away from its front and the walls)
        col = (gx > DX) & (gx < 0.24 - DX) & (gy > DX) & (gy < 0.4 - DX)
        assert np.all(np.abs(ds["free_surface"].isel(time=0).values[col] - 0.24) < DX / 2)
        assert ds["eroded_volume"].values[0] == 0.0 and ds["deposited_volume"].values[0] == 0.0
        assert np.all(ds["bed_change"].isel(time=0).values == 0.0)
        assert np.array_equal(ds["bed_change"].values, ds["bed_level"].values - bed0[None])
        # 12 steps move the bed by far less than a cell's worth: volumes small but defined
        assert np.all(np.isfinite(ds["eroded_volume"].values))
        assert ds["eroded_volume"].values[-1] < 0.01 * 0.32 * 0.24 * top


def test_bed_map_two_ranks_bit_identical(runs):
    if "n2" not in runs:
        pytest.skip("needs mpi4py and an mpiexec")
    import json

    assert json.loads((runs["n2"] / "run.json").read_text())["ranks"] == 2
    with xr.open_dataset(runs["n1"] / "bed.nc") as a, xr.open_dataset(runs["n2"] / "bed.nc") as b:
        assert sorted(a.data_vars) == sorted(b.data_vars)
        for v in [*a.data_vars, "time", "x", "y"]:
            assert a[v].dtype == b[v].dtype and np.array_equal(a[v].values, b[v].values), v


def test_bed_map_resumed_in_place_equals_the_straight_run(runs, tmp_path):
    """Stopped at 0.003 s (--end-time) and continued in place to 0.006 s: bed.nc takes back its samples up to the
    start and ends equal to the straight run's."""
    run = tmp_path / "half"
    assert _cli(str(runs["scene"]), "--out", str(run), "--end-time", "0.003").returncode == 0
    with xr.open_dataset(run / "bed.nc") as ds:
        assert np.allclose(ds["time"].values, [0.0, 0.003])
    r = _cli(str(runs["scene"]), "--resume", str(run))  # the run's scene.toml ends at 0.003 s
    assert r.returncode == 0, r.stderr
    with xr.open_dataset(runs["n1"] / "bed.nc") as a, xr.open_dataset(run / "bed.nc") as b:
        assert a.sizes["time"] == b.sizes["time"] == 3
        for v in [*a.data_vars, "time"]:
            assert np.array_equal(a[v].values, b[v].values, equal_nan=True), v


def test_run_directory_passes_check_run_and_plots_the_bed(runs, checker, tmp_path, capsys):
    from scourhpc.cli import main

    for key in ("n1", "n2"):
        if key in runs:
            r = subprocess.run([sys.executable, str(checker), str(runs[key])], capture_output=True, text=True)
            assert r.returncode == 0, r.stdout + r.stderr
    assert main(["plot", str(runs["n1"]), "--out", str(tmp_path)]) == 0
    names = sorted(Path(p).name for p in capsys.readouterr().out.split())
    assert "bed_change.png" in names, names
    import matplotlib.image as mpimg

    img = mpimg.imread(tmp_path / "bed_change.png")
    assert img.shape[0] > 300 and img.shape[1] > 400
    colours = np.unique((img[..., :3] * 255).astype(np.uint8).reshape(-1, 3), axis=0)
    assert len(colours) > 50, "bed_change.png looks blank"

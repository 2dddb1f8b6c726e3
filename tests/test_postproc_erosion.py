"""postproc/erosion.py on a synthetic erodible-bed run directory with analytic bed shapes (no solver run)."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
import xarray as xr
from bench import postproc_module

REPO = Path(__file__).resolve().parents[1]
SCRIPT = REPO / "postproc" / "erosion.py"
erosion = postproc_module("erosion")

X = np.linspace(-1.0, 1.0, 401)  # 5 mm spacing, as the scene's profile_dx
BED0 = 0.06
HOLE, HOLE_S = 0.02, 0.05  # gaussian hole at x = 0: depth [m], e-folding width [m]
BUMP, BUMP_X, BUMP_S = 0.01, 0.5, 0.05  # gaussian bump downstream, 10 widths away: no overlap
WALL_DIP = 0.04  # a spurious end-wall sample at x = -1, lowered by this much (the window must exclude it)
DX = 0.01


def bed_at(x: np.ndarray) -> np.ndarray:
    return BED0 - HOLE * np.exp(-((x / HOLE_S) ** 2)) + BUMP * np.exp(-(((x - BUMP_X) / BUMP_S) ** 2))


def write_profiles(d: Path) -> None:
    """t = 0: flat bed, water x <= 0; t = 0.125: unchanged; t = 0.25: hole, bump, NaN tail, linear surge."""
    flat = np.full_like(X, BED0)
    b1 = bed_at(X)
    b1[0] = BED0 - WALL_DIP
    b1[-3:] = np.nan  # nothing sampled at the last three lines
    s0 = np.where(X <= 0.0, flat + 0.1, flat)  # dry lines report the bed
    depth1 = np.clip(0.08 * (0.6 - X) / 0.6, 0.0, None)  # surge front ramp, 5 mm deep at x = 0.5625
    s1 = b1 + depth1
    bed = np.stack([flat, flat, b1])[:, None, :]
    surf = np.stack([s0, s0, s1])[:, None, :]
    ds = xr.Dataset(
        {"bed_level": (("time", "section", "x"), bed, {"units": "m", "long_name": "sediment-water interface height"}),
         "free_surface": (("time", "section", "x"), surf, {"units": "m", "long_name": "free-surface height"})},
        coords={"time": ("time", [0.0, 0.125, 0.25], {"units": "s"}), "section": ["centre"],
                "section_y": ("section", [np.nan], {"units": "m"}), "x": ("x", X, {"units": "m"})},
        attrs={"scene": "synthetic_erodible"})
    ds.to_netcdf(d / "profiles.nc")


def write_snapshot(d: Path, index: int, time: float, step: int, conc: np.ndarray, yielded: np.ndarray,
                   phase: np.ndarray, density: np.ndarray) -> None:
    (d / "particles").mkdir(exist_ok=True)
    n = len(phase)
    with h5py.File(d / "particles" / f"snap_{index:06d}.h5", "w") as f:
        f["position"] = np.zeros((n, 2))
        f["velocity"] = np.zeros((n, 2))
        f["density"] = density
        f["phase"] = phase.astype(np.int32)
        f["id"] = np.arange(n, dtype=np.int32)
        f["yielded"] = yielded.astype(np.uint8)
        f["concentration"] = conc
        f.attrs.update(time=time, step=step, dx=DX, h=1.5 * DX, dim=2, n_particles=n)
        f.attrs["phase_names"] = np.array(["water", "sediment", "wall"], dtype=h5py.string_dtype())


# particles of the t = 0.25 snapshot: water, 5 sediment, wall. Suspended: sediment 1 and 2 (yielded, c_v < 0.3);
# sediment 3 sits at the threshold (not below), 4 is un-yielded, 5 is too dense (c_v 0.5); water is never counted.
PHASE = np.array([0, 1, 1, 1, 1, 1, 2])
CONC = np.array([0.0, 0.1, 0.29, 0.3, 0.1, 0.5, 0.0])
YIELDED = np.array([1, 1, 1, 1, 0, 1, 0], bool)
RHO = np.array([1000.0, 1540.0, 1400.0, 1540.0, 1540.0, 1540.0, 1000.0])


@pytest.fixture
def run_dir(tmp_path: Path) -> Path:
    d = tmp_path / "run"
    d.mkdir()
    write_profiles(d)
    scene = {"scene": {"name": "synthetic_erodible", "dim": 2, "dx": DX},
             "phases": {"water": {"kind": "liquid", "rho0": 1000.0},
                        "sediment": {"kind": "sediment", "rho0": 1540.0, "suspension_threshold": 0.3}},
             "fluid": [{"phase": "sediment", "min": [-1.0, 0.0], "max": [1.0, BED0]}],
             "output": {"snapshot_interval": 0.1, "profile_times": [0.0, 0.125, 0.25]}}
    (d / "run.json").write_text(json.dumps({"status": "completed", "scene": scene, "dx": DX}))
    # step 0: c_v not computed yet (all 0, all yielded) -> NaN, not "the whole bed is suspended"
    write_snapshot(d, 0, 0.0, 0, np.zeros(7), np.ones(7, bool), PHASE, RHO)
    write_snapshot(d, 1, 0.2500001, 900, CONC, YIELDED, PHASE, RHO)
    return d


def test_scour_deposit_front_gate(run_dir: Path):
    ds = erosion.metrics(run_dir, xmin=-0.98, xmax=0.98)
    assert ds["scour_depth"].dims == ("time", "section") and ds.sizes["section"] == 1
    sd = ds.isel(section=0)
    # t = 0 and the unchanged t = 0.125: no scour, no deposit, no position
    assert sd["scour_depth"].values[:2].tolist() == [0.0, 0.0] and np.isnan(sd["scour_x"].values[:2]).all()
    assert sd["eroded_area"].values[:2].tolist() == [0.0, 0.0]
    # t = 0.25: the hole at x = 0 (the bump's tail there is exp(-100) * 1 cm)
    hole0 = BED0 - float(bed_at(np.array([0.0]))[0])
    assert sd["scour_depth"].values[2] == pytest.approx(hole0, rel=1e-12)
    assert hole0 == pytest.approx(HOLE, rel=1e-12)
    assert sd["scour_x"].values[2] == pytest.approx(0.0, abs=1e-12)
    assert sd["deposit_height"].values[2] == pytest.approx(BUMP, rel=1e-9)
    assert sd["deposit_x"].values[2] == pytest.approx(BUMP_X, abs=1e-12)
    # areas: a gaussian's integral A s sqrt(pi); the trapezoid on a 5 mm grid (s / 10) is spectrally accurate
    assert sd["eroded_area"].values[2] == pytest.approx(HOLE * HOLE_S * math.sqrt(math.pi), rel=1e-5)
    assert sd["deposited_area"].values[2] == pytest.approx(BUMP * BUMP_S * math.sqrt(math.pi), rel=1e-5)
    # front: water x <= 0 at t = 0 (0.1 m deep at x = 0, dry at 5 mm: linear crossing of 5 mm at 4.75 mm);
    # at t = 0.25 the 5 mm depth of the ramp is at x = 0.5625, between two samples
    assert sd["front_position"].values[0] == pytest.approx(0.005 * 0.095 / 0.1, rel=1e-9)
    assert sd["front_position"].values[2] == pytest.approx(0.5625, rel=1e-9)
    assert sd["bed_at_gate"].values.tolist()[:2] == [BED0, BED0]
    assert sd["bed_at_gate"].values[2] == pytest.approx(BED0 - HOLE, rel=1e-12)
    assert ds["initial_bed"].values[0].tolist() == [BED0] * len(X)
    assert "first profile time" in ds.attrs["initial_bed"]
    assert all(ds[v].attrs.get("units") and ds[v].attrs.get("long_name") for v in ds.data_vars)


def test_window_options(run_dir: Path):
    whole = erosion.metrics(run_dir).isel(section=0, time=2)
    # the end-wall dip at x = -1 wins without a window; its trapezoid segment adds 0.04 * 0.005 / 2
    assert whole["scour_depth"] == pytest.approx(WALL_DIP, rel=1e-12) and whole["scour_x"] == -1.0
    assert whole["eroded_area"] == pytest.approx(HOLE * HOLE_S * math.sqrt(math.pi) + 0.5 * WALL_DIP * 0.005,
                                                 rel=1e-5)
    # a window ending at 0.4 m keeps the bump out: the largest rise is the bump's tail at the window's end
    near = erosion.metrics(run_dir, xmin=-0.98, xmax=0.4).isel(section=0, time=2)
    tail = float(bed_at(np.array([0.4]))[0]) - BED0
    assert tail == pytest.approx(BUMP * math.exp(-4), rel=1e-9)
    assert near["deposit_height"] == pytest.approx(tail, rel=1e-9) and near["deposit_x"] == pytest.approx(0.4)
    # gate between two samples: linear interpolation; front threshold: the ramp reaches 2 cm at x = 0.45
    other = erosion.metrics(run_dir, gate_x=0.0025, depth_threshold=0.02).isel(section=0, time=2)
    assert other["bed_at_gate"] == pytest.approx(float(np.mean(bed_at(np.array([0.0, 0.005])))), rel=1e-12)
    assert other["front_position"] == pytest.approx(0.45, rel=1e-9)
    with pytest.raises(erosion.InputError, match="--xmin"):
        erosion.metrics(run_dir, xmin=0.5, xmax=0.4)


def test_suspended(run_dir: Path):
    ds = erosion.metrics(run_dir)
    # t = 0: step-0 snapshot (c_v not computed) -> NaN; t = 0.125: no snapshot within 0.05 s -> NaN
    assert np.isnan(ds["suspended_count"].values[:2]).all() and np.isnan(ds["suspended_volume"].values[:2]).all()
    assert ds["snapshot_time"].values[0] == 0.0 and np.isnan(ds["snapshot_time"].values[1])
    assert ds["suspended_count"].values[2] == 2
    assert ds["suspended_volume"].values[2] == pytest.approx(DX**2 * (1540.0 / 1540.0 + 1540.0 / 1400.0), rel=1e-12)
    assert ds["suspended_volume"].attrs["units"] == "m2"
    assert ds["snapshot_time"].values[2] == pytest.approx(0.2500001)
    # without run.json: phase named "sediment", threshold 0.3, dx^dim per particle (no rho0)
    (run_dir / "run.json").unlink()
    bare = erosion.metrics(run_dir)
    assert bare["suspended_count"].values[2] == 2
    assert bare["suspended_volume"].values[2] == pytest.approx(2 * DX**2, rel=1e-12)
    assert bare.attrs["run_json"] == "none"


def test_suspended_missing_concentration(run_dir: Path):
    with h5py.File(run_dir / "particles" / "snap_000001.h5", "a") as f:
        del f["concentration"]
    ds = erosion.metrics(run_dir)
    assert np.isnan(ds["suspended_count"].values[2]) and ds["snapshot_time"].values[2] == pytest.approx(0.2500001)


def test_netcdf_roundtrip(run_dir: Path, tmp_path: Path):
    ds = erosion.metrics(run_dir, xmin=-0.98, xmax=0.98)
    out = erosion.write(ds, tmp_path / "out" / "erosion.nc")
    assert sorted(p.name for p in out.parent.iterdir()) == ["erosion.nc"]  # no temp file left behind
    with xr.open_dataset(out) as back:
        for v in ds.data_vars:
            np.testing.assert_array_equal(back[v].values, ds[v].values)
            assert back[v].attrs["units"] == ds[v].attrs["units"] and back[v].attrs["long_name"]
        assert back["scour_depth"].attrs["units"] == "m" and back["eroded_area"].attrs["units"] == "m2"
        assert back["section"].values.tolist() == ["centre"]
        assert back.attrs["x_window"] == "x in [-0.98, 0.98] m"


def test_figure(run_dir: Path, tmp_path: Path, capsys):
    png = tmp_path / "fig" / "erosion.png"
    drawn = erosion.figure(run_dir, png, times=(0.25, 0.5))
    assert drawn == [0.25]
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 5000
    assert "t = 0.5 s" in capsys.readouterr().err
    with pytest.raises(erosion.InputError, match="profiles at 0, 0.125, 0.25 s"):
        erosion.figure(run_dir, tmp_path / "none.png", times=(0.75,))
    assert not (tmp_path / "none.png").exists()


def run_cli(*args: object) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(REPO), MPLBACKEND="Agg")
    return subprocess.run([sys.executable, str(SCRIPT), *map(str, args)], env=env, capture_output=True, text=True)


def test_cli(run_dir: Path, tmp_path: Path):
    r = run_cli(run_dir, "--xmin", "-0.98", "--xmax", "0.98", "--png", tmp_path / "e.png", "--times", "0.25")
    assert r.returncode == 0, r.stderr
    row = [ln for ln in r.stdout.splitlines() if ln.split()[:1] == ["0.25"]][0].split()
    # t, front, scour mm @ x, deposit mm @ x, eroded, deposited, count, volume
    assert row[1] == "0.562" and row[2:5] == ["20.0", "@", "0.000"] and row[5:8] == ["10.0", "@", "0.500"]
    assert row[10] == "2"
    with xr.open_dataset(run_dir / "erosion.nc") as back:  # the default output place
        assert back["scour_depth"].values[2, 0] == pytest.approx(HOLE, rel=1e-12)
    assert (tmp_path / "e.png").is_file()


def test_cli_bad_input(tmp_path: Path):
    r = run_cli(tmp_path / "nowhere")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "does not exist" in r.stderr and "nowhere" in r.stderr
    (tmp_path / "empty").mkdir()
    r = run_cli(tmp_path / "empty")
    assert r.returncode == 2 and "no profiles.nc" in r.stderr and "Traceback" not in r.stderr

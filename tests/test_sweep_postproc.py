"""postproc/ scripts on a collected sweep of synthetic run directories (real file formats)."""

from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from test_sweep_helpers import sweep_file, write_run

from scourhpc.sweep.analysis import (
    align_profiles,
    interp_along,
    reference_from_csv,
    rms_error,
)
from scourhpc.sweep.collect import collect, write_netcdf
from scourhpc.sweep.members import prepare
from scourhpc.sweep.spec import load_sweep

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def sweep_nc(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("pp")
    f = sweep_file(tmp, """
        [sweep]
        name = "pp"
        base = "base.toml"
        [parameters]
        "phases.water.viscosity" = { values = [1e-3, 2e-3], name = "nu" }
        dx = [0.02, 0.01]
        """)
    out = tmp / "out"
    prepare(load_sweep(f), out)
    for nu in (1e-3, 2e-3):
        for dx in (0.02, 0.01):
            if (nu, dx) != (2e-3, 0.01):         # this one failed
                write_run(out / f"nu={nu}_dx={dx}", nu=nu, dx=dx, wall_time=100 * (0.03 - dx) * nu * 1e3)
    write_run(tmp / "ref", nu=1e-3, dx=0.005)
    return write_netcdf(collect([out]), out / "sweep.nc")


def run_script(name: str, *args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(REPO), MPLBACKEND="Agg")
    return subprocess.run([sys.executable, str(REPO / "postproc" / name), *map(str, args)], env=env,
                          capture_output=True, text=True)


def test_analysis_helpers():
    da = xr.DataArray(np.array([[0.0, 1.0, np.nan, 3.0]]), dims=("s", "x"),
                      coords={"x": [0.0, 1.0, 2.0, 3.0]})
    out = interp_along(da, "x", np.array([-1.0, 0.5, 1.5, 3.0]))
    assert np.isnan(out.values[0, 0]) and out.values[0, 1] == 0.5 and np.isnan(out.values[0, 2])
    assert out.values[0, 3] == 3.0
    a = xr.DataArray(np.arange(3.0), dims="x", coords={"x": [0.0, 0.5, 1.0]})
    b = xr.DataArray(np.arange(5.0), dims="x", coords={"x": [0.0, 0.25, 0.5, 0.75, 1.0]})
    a2, b2 = align_profiles([a, b])
    assert a2["x"].size == 5 and np.allclose(a2, [0, 0.5, 1, 1.5, 2])
    ref = xr.DataArray(np.zeros(2), dims="x", coords={"x": [0.0, 0.5]})
    e = rms_error(a.rename("z"), ref, "x")              # x = 1 outside the reference: left out
    assert np.isclose(float(e), np.sqrt(0.5))


def test_reference_csv(tmp_path):
    p = tmp_path / "r.csv"
    p.write_text("T [-],Z [-]\n1.0,2.0\n0.0,1.0\n")
    r = reference_from_csv(p, "time", "T", "Z", x_scale=0.5, y_scale=2.0, y_offset=1.0, units="m")
    assert r["time"].values.tolist() == [0.0, 0.5] and r.values.tolist() == [3.0, 5.0]
    assert r.attrs["units"] == "m"


def test_plot_sweep(sweep_nc, tmp_path):
    r = run_script("plot_sweep.py", sweep_nc, "--out", tmp_path / "fig")
    assert r.returncode == 0, r.stderr
    for name in ("water_level", "pressure", "front_position", "bed_profiles"):
        png = tmp_path / "fig" / f"{name}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _csv(path: Path) -> list[dict]:
    with open(path) as f:
        return list(csv.DictReader(f))


def test_errors_against_member_expression_run_and_csv(sweep_nc, tmp_path):
    # another member: water_level = 1000 nu + t, so nu = 2e-3 is off by 1 m at gauge G1 and 2 m at G2
    out = tmp_path / "e1.nc"
    r = run_script("errors.py", sweep_nc, "--var", "water_level", "--gauge", "G2", "--ref-member",
                   "nu=0.001,dx=0.01", "--out", out)
    assert r.returncode == 0, r.stderr
    t = xr.open_dataset(out)
    assert t["rms_error"].dims == ("nu", "dx") and t["rms_error"].attrs["units"] == "m"
    assert np.allclose(t["rms_error"].sel(nu=1e-3), 0.0)
    assert np.isclose(t["rms_error"].sel(nu=2e-3, dx=0.02), 2.0)
    assert np.isnan(t["rms_error"].sel(nu=2e-3, dx=0.01))           # the failed member
    rows = _csv(out.with_suffix(".csv"))
    assert [r["nu"] for r in rows] == ["0.001", "0.001", "0.002", "0.002"] and "wall_time" in rows[0]
    # by folder name as well
    r = run_script("errors.py", sweep_nc, "--var", "water_level", "--ref-member", "nu=0.001_dx=0.02",
                   "--out", tmp_path / "e1b.nc")
    assert r.returncode == 0, r.stderr
    assert np.isclose(xr.open_dataset(tmp_path / "e1b.nc")["rms_error"].sel(nu=2e-3, dx=0.02), 1.0)
    # analytic: front = 0.1 + t, reference 0.1 + 1.1 t -> rms of 0.1 t over t = 0 .. 0.05
    r = run_script("errors.py", sweep_nc, "--var", "front_position", "--ref-expr", "0.1 + 1.1*t",
                   "--out", tmp_path / "e2.nc")
    assert r.returncode == 0, r.stderr
    t_s = np.arange(6) * 0.01
    want = np.sqrt(np.mean((0.1 * t_s) ** 2))
    assert np.allclose(xr.open_dataset(tmp_path / "e2.nc")["rms_error"].sel(nu=1e-3), want)
    # another run directory: bed_level = nu + x along x at the last profile time
    r = run_script("errors.py", sweep_nc, "--var", "bed_level", "--ref-run", tmp_path.parent / "pp0" / "ref",
                   "--out", tmp_path / "e3.nc")
    assert r.returncode == 0, r.stderr
    e3 = xr.open_dataset(tmp_path / "e3.nc")["rms_error"]
    assert np.allclose(e3.sel(nu=1e-3), 0.0) and np.isclose(e3.sel(nu=2e-3, dx=0.02), 1e-3)
    # measured data in CSV (x, value) with scales: the same bed, given in mm
    p = tmp_path / "bed.csv"
    p.write_text("x [mm],bed [mm]\n" + "".join(f"{x},{1.0 + x}\n" for x in np.linspace(0, 100, 21)))
    r = run_script("errors.py", sweep_nc, "--var", "bed_level", "--ref-csv", p, "--x-scale", "0.001",
                   "--y-scale", "0.001", "--out", tmp_path / "e4.nc")
    assert r.returncode == 0, r.stderr
    assert np.allclose(xr.open_dataset(tmp_path / "e4.nc")["rms_error"].sel(dx=0.02), [0.0, 1e-3], atol=1e-12)
    # bad input: one line, exit 2
    r = run_script("errors.py", sweep_nc, "--var", "nope", "--ref-expr", "t", "--out", tmp_path / "x.nc")
    assert r.returncode == 2 and "no variable 'nope'" in r.stderr and "Traceback" not in r.stderr


def test_cost_accuracy(sweep_nc, tmp_path):
    out = tmp_path / "e.nc"
    assert run_script("errors.py", sweep_nc, "--var", "front_position", "--ref-expr", "0.1 + 1.1*t",
                      "--out", out).returncode == 0
    png = tmp_path / "cost.png"
    r = run_script("cost_accuracy.py", out, "--out", png, "--colour", "dx")
    assert r.returncode == 0, r.stderr
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    r = run_script("cost_accuracy.py", out, "--out", png, "--colour", "zz")
    assert r.returncode == 2 and "not a sweep parameter" in r.stderr

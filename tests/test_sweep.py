"""Sweep engine: sweep files, member expansion and naming, executors, job templates, collect."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from test_sweep_helpers import calls, fake_solver, read_json, sweep_file, write_run

from scourhpc.sweep import executors
from scourhpc.sweep.analysis import failed_members
from scourhpc.sweep.cli import collect_main, main, status_main, sweep_main
from scourhpc.sweep.collect import collect, write_netcdf
from scourhpc.sweep.members import expand, member_name, prepare, run_status
from scourhpc.sweep.spec import SweepError, load_sweep, parse_sweep, parse_walltime

REPO = Path(__file__).resolve().parents[1]


def spec_of(params: dict, **sweep) -> object:
    d = {"sweep": {"name": "t", "base": "dambreak2d", **sweep}, "parameters": params}
    return parse_sweep(d)


# ------------------------------------------------------------------------------------------ sweep files

def test_parse_example_shape(tmp_path):
    f = sweep_file(tmp_path, """
        [sweep]
        name = "hbp_mn"
        base = "base.toml"
        combine = "grid"
        ranks = 2
        device = "cpu"
        walltime = "02:00:00"
        end_time = 1.0
        [parameters]
        m = { phase = "sediment", values = [5, 10, 20] }
        n.phase = "sediment"
        n.values = [1.0, 1.2, 1.4]
        "output.gauge_interval" = { values = [0.01] }
        dx = { range = [0.004, 0.002], num = 3 }
        "phases.water.viscosity" = [1e-3, 2e-3]
        """)
    s = load_sweep(f)
    assert s.dims == ["m", "n", "output_gauge_interval", "dx", "water_viscosity"]
    keys = {p.name: p.key for p in s.parameters}
    assert keys["m"] == "phases.sediment.hbp_m" and keys["n"] == "phases.sediment.hbp_n"
    assert keys["dx"] == "scene.dx" and keys["water_viscosity"] == "phases.water.viscosity"
    units = {p.name: p.units for p in s.parameters}
    assert units == {"m": "s", "n": "1", "output_gauge_interval": "s", "dx": "m", "water_viscosity": "Pa s"}
    assert s.parameters[3].values == (0.004, 0.003, 0.002)
    assert s.walltime_s == 7200 and s.ranks == 2 and s.device == "cpu"
    assert s.base == str((tmp_path / "base.toml").resolve())


def test_ranges():
    s = spec_of({"dx": {"start": 0.01, "stop": 0.03, "step": 0.01},
                 "ranks": {"start": 1, "stop": 4, "step": 1},
                 "c": {"range": [1.0, 100.0], "num": 3, "spacing": "log"}}, phase="sed")
    p = {q.name: q.values for q in s.parameters}
    assert p["dx"] == (0.01, 0.02, 0.03)            # stop included when on the step
    assert p["ranks"] == (1, 2, 3, 4) and all(isinstance(v, int) for v in p["ranks"])
    assert np.allclose(p["c"], (1.0, 10.0, 100.0))
    down = spec_of({"dx": {"start": 0.03, "stop": 0.01, "step": -0.01}})
    assert down.parameters[0].values == (0.03, 0.02, 0.01)
    assert spec_of({"m": [5, 10.5]}, phase="s").parameters[0].values == (5.0, 10.5)   # one type per axis


@pytest.mark.parametrize("params, sweep, message", [
    ({"m": [1, 2]}, {}, "needs a phase name"),
    ({"q": [1, 2]}, {}, "not a known short name"),
    ({"dx": {"range": [1, 2]}}, {}, "integer 'num'"),
    ({"dx": {"values": [1], "range": [1, 2], "num": 2}}, {}, "exactly one of"),
    ({"dx": {"start": 0.1, "stop": 0.0, "step": 0.1}}, {}, "does not lead"),
    ({"dx": [0.1, 0.1]}, {}, "repeated values"),
    ({"dx": [0.1, "a"]}, {}, "mixed value types"),
    ({"dx": {"values": [1], "colour": 2}}, {}, "unknown key(s) colour"),
    ({"dx": [1, 2], "c": [1, 2, 3]}, {"combine": "zip", "phase": "s"}, "lists of one length"),
    ({"dx": [1]}, {"combine": "mesh"}, "combine must be"),
    ({"dx": [1]}, {"walltime": "1:75:00"}, "must be < 60"),
    ({"dx": [1]}, {"device": "gpu"}, "device must be"),
    ({"ranks": [0, 1]}, {}, "ranks must be integers"),
    ({"dx": [1], "scene.dx": [2]}, {}, "scene key 'scene.dx' swept twice"),
    ({"dx": [1], "phases.water.x": {"values": [1], "name": "dx"}}, {}, "both give dimension"),
    ({}, {}, "[parameters] is missing or empty"),
    ({"dx": [1]}, {"colour": 1}, "[sweep]: unknown key(s) colour"),
    ({"dx": {"phase": "water", "values": [1]}}, {}, "'phase' does not apply"),
])
def test_spec_errors(params, sweep, message):
    with pytest.raises(SweepError, match=None) as e:
        spec_of(params, **sweep)
    assert message in str(e.value)


def test_file_level_errors(tmp_path):
    with pytest.raises(SweepError, match="not found"):
        load_sweep(tmp_path / "nope.toml")
    (tmp_path / "bad.toml").write_text("[sweep\n")
    with pytest.raises(SweepError, match="invalid TOML"):
        load_sweep(tmp_path / "bad.toml")
    with pytest.raises(SweepError, match="missing \\[sweep\\]"):
        parse_sweep({"parameters": {"dx": [1]}})
    with pytest.raises(SweepError, match="scene file .* not found"):
        parse_sweep({"sweep": {"name": "a", "base": "missing.toml"}, "parameters": {"dx": [1]}}, tmp_path)
    with pytest.raises(SweepError, match="also swept"):
        parse_sweep({"sweep": {"name": "a", "base": "x"}, "parameters": {"dx": [1]},
                     "set": {"scene": {"dx": 1}}})


def test_walltime():
    assert parse_walltime("1-00:00:01") == 86401
    assert parse_walltime("30:00") == 1800
    assert parse_walltime(90) == 90
    with pytest.raises(SweepError):
        parse_walltime("soon")


# --------------------------------------------------------------------------------- members and naming

def test_grid_and_zip_expansion():
    g = expand(spec_of({"dx": [0.02, 0.01], "phases.water.viscosity": [1e-3, 2e-3, 5e-3]}))
    assert len(g) == 6
    assert [m.name for m in g[:3]] == ["dx=0.02_water_viscosity=0.001", "dx=0.02_water_viscosity=0.002",
                                       "dx=0.02_water_viscosity=0.005"]
    assert g[4].index == {"dx": 1, "water_viscosity": 1}
    assert g[4].sets == {"scene.dx": 0.01, "phases.water.viscosity": 2e-3}
    z = expand(spec_of({"dx": [0.02, 0.01], "ranks": [1, 2], "device": ["cpu", "cuda:1"]}, combine="zip"))
    assert [(m.params["dx"], m.ranks, m.device) for m in z] == [(0.02, 1, "cpu"), (0.01, 2, "cuda:1")]
    assert z[1].name == "dx=0.01_ranks=2_device=cuda-1"        # ':' is not kept in folder names
    assert "ranks" not in z[1].sets and "device" not in z[1].sets
    e = expand(spec_of({"dx": [0.02]}, end_time=0.5))
    assert e[0].sets["scene.end_time"] == 0.5


def test_member_names():
    assert member_name({"m": 10.0, "n": 1.2}) == "m=10_n=1.2"
    assert member_name({"c": 1e-06, "flag": True, "s": "a b/c"}) == "c=1e-06_flag=true_s=a-b-c"
    long = member_name({f"p{i}": 0.123456789 for i in range(20)})
    assert len(long) <= 120 and "~" in long
    assert long != member_name({f"p{i}": 0.123456788 for i in range(20)})
    with pytest.raises(SweepError, match="same folder name"):
        expand(spec_of({"phases.a.yield_fit": ["x y", "x/y"]}))


def test_member_scenes_and_restart_states(tmp_path):
    f = sweep_file(tmp_path, """
        [sweep]
        name = "t"
        base = "base.toml"
        phase = "sediment"
        end_time = 0.02
        [set]
        output.gauge_interval = 0.005
        [parameters]
        m = [5, 10]
        "gauges.0.position" = { values = [0.2], name = "g1" }
        """)
    spec = load_sweep(f)
    out = tmp_path / "out"
    prep = prepare(spec, out)
    assert [p.state for p in prep] == ["pending", "pending"]
    import tomllib
    sc = tomllib.loads((out / "m=5_g1=0.2" / "scene.toml").read_text())
    assert sc["phases"]["sediment"]["hbp_m"] == 5 and sc["scene"]["end_time"] == 0.02
    assert sc["output"]["gauge_interval"] == 0.005 and sc["gauges"][0]["position"] == 0.2
    assert sc["phases"]["water"]["viscosity"] == 1e-3                 # untouched keys kept
    info = read_json(out / "m=5_g1=0.2" / "member.json")
    assert info["params"] == {"m": 5, "g1": 0.2} and info["dims"][0]["key"] == "phases.sediment.hbp_m"
    assert read_json(out / "sweep.json")["members"] == ["m=5_g1=0.2", "m=10_g1=0.2"]

    write_run(out / "m=5_g1=0.2")
    write_run(out / "m=10_g1=0.2", status="failed")
    prep = prepare(spec, out)
    assert [(p.state, p.previous) for p in prep] == [("completed", "completed"), ("rerun", "failed")]
    # unchanged scene: not rewritten, still completed; a changed fixed setting makes the old run stale
    time.sleep(0.01)
    f.write_text(f.read_text().replace("0.005", "0.004"))
    prep = prepare(load_sweep(f), out)
    assert [(p.state, p.previous) for p in prep] == [("rerun", "stale"), ("rerun", "failed")]


def test_phase_must_exist(tmp_path):
    f = sweep_file(tmp_path, """
        [sweep]
        name = "t"
        base = "base.toml"
        [parameters]
        m = { phase = "mud", values = [1] }
        """)
    with pytest.raises(SweepError, match="no phase 'mud' \\(phases: sediment, water\\)"):
        prepare(load_sweep(f), tmp_path / "o")


# -------------------------------------------------------------------------------------------- collect

def test_collect_grid_with_different_dx_and_a_failure(tmp_path):
    f = sweep_file(tmp_path, """
        [sweep]
        name = "t"
        base = "base.toml"
        [parameters]
        "phases.water.viscosity" = { values = [1e-3, 2e-3], name = "nu" }
        dx = [0.02, 0.01]
        """)
    spec = load_sweep(f)
    out = tmp_path / "out"
    prepare(spec, out)
    write_run(out / "nu=0.001_dx=0.02", nu=1e-3, dx=0.02, wall_time=2.0)
    write_run(out / "nu=0.001_dx=0.01", nu=1e-3, dx=0.01, wall_time=4.0, ranks=2)
    write_run(out / "nu=0.002_dx=0.02", nu=2e-3, dx=0.02, t_offset=0.005)    # other time samples
    (out / "nu=0.002_dx=0.01" / "stderr.log").write_text("scene.dx: bad\n")   # never produced run.json
    ds = collect([out])
    assert dict(ds.sizes) == {"nu": 2, "dx": 2, "time": 6, "gauge": 2, "probe": 1, "profile_time": 3,
                              "section": 1, "x": 11, "phase": 2, "pass": 2}
    assert ds["water_level"].dims == ("nu", "dx", "time", "gauge")
    assert ds["bed_level"].dims == ("nu", "dx", "profile_time", "section", "x")
    assert ds["nu"].values.tolist() == [1e-3, 2e-3] and ds["dx"].values.tolist() == [0.02, 0.01]
    assert ds["nu"].attrs["units"] == "Pa s" and ds["dx"].attrs["units"] == "m"
    assert ds["nu"].attrs["scene_key"] == "phases.water.viscosity"
    assert ds["water_level"].attrs["units"] == "m" and ds["pressure"].attrs["units"] == "Pa"
    assert ds["time"].attrs["units"] == "s" and ds["x"].attrs["units"] == "m"
    assert ds["gauge"].values.tolist() == ["G1", "G2"] and ds["gauge_x"].values.tolist() == [0.1, 0.3]
    assert ds["probe_y"].values.tolist() == [0.01]
    assert ds.attrs["failed_members"] == "nu=0.002_dx=0.01" and ds.attrs["Conventions"] == "CF-1.8"
    t = ds["time"].values
    assert np.allclose(t, np.arange(6) * 0.01)                    # the first completed member's axis
    wl = ds["water_level"].sel(gauge="G1")
    assert np.allclose(wl.sel(nu=1e-3, dx=0.01), 1.0 + t)
    # member with times offset by 5 ms: linearly interpolated, NaN before its first sample
    off = wl.sel(nu=2e-3, dx=0.02).values
    assert np.isnan(off[0]) and np.allclose(off[1:], 2.0 + t[1:])
    assert np.isnan(ds["water_level"].sel(nu=2e-3, dx=0.01)).all()
    assert np.allclose(ds["pressure"].sel(nu=1e-3).isel(time=0, probe=0), [981.02, 981.01])
    # profiles: dx = 0.02 (6 points) interpolated onto the finer dx = 0.01 grid (11 points)
    assert np.allclose(ds["x"], np.linspace(0, 0.1, 11))
    bed = ds["bed_level"].isel(profile_time=0, section=0)
    assert np.allclose(bed.sel(nu=1e-3, dx=0.02), 1e-3 + ds["x"])
    assert ds["section_y"].isnull().all()
    assert ds["status"].sel(nu=2e-3, dx=0.01).item() == "missing"
    assert ds["status"].sel(nu=1e-3, dx=0.02).item() == "completed"
    assert ds["wall_time"].sel(nu=1e-3).values.tolist() == [2.0, 4.0]
    assert ds["wall_time"].attrs["units"] == "s"
    assert ds["ranks"].sel(nu=1e-3).values.tolist() == [1, 2]
    assert ds["particles"].sel(nu=1e-3, dx=0.01).item() == 107
    assert ds["device"].sel(nu=1e-3, dx=0.01).item() == "cpu"
    assert ds["device"].sel(nu=2e-3, dx=0.01).item() == ""
    assert np.isnan(ds["steps"].sel(nu=2e-3, dx=0.01))
    assert ds["pass_time"].sel(nu=1e-3, dx=0.02, **{"pass": "forces"}).item() == 1.0
    # a member folder deleted altogether keeps its place on the grid (from sweep.json)
    shutil.rmtree(out / "nu=0.002_dx=0.01")
    again = collect([out])
    assert again["water_level"].dims == ds["water_level"].dims
    assert again["status"].sel(nu=2e-3, dx=0.01).item() == "missing"
    # round trip through netCDF: xarray opens it with the same content
    nc = write_netcdf(ds, tmp_path / "sweep.nc")
    back = xr.open_dataset(nc)
    assert failed_members(back) == ["nu=0.002_dx=0.01"] and back.attrs["n_failed"] == 1
    assert back["device"].sel(nu=1e-3, dx=0.01).item() == "cpu"
    xr.testing.assert_allclose(back["water_level"], ds["water_level"])
    assert not list(tmp_path.glob(".sweep.nc.tmp*"))


def test_collect_zip_union_time_and_loose_runs(tmp_path):
    f = sweep_file(tmp_path, """
        [sweep]
        name = "t"
        base = "base.toml"
        combine = "zip"
        [parameters]
        dx = [0.02, 0.01]
        ranks = [1, 2]
        """)
    out = tmp_path / "out"
    prepare(load_sweep(f), out)
    write_run(out / "dx=0.02_ranks=1", dx=0.02)
    write_run(out / "dx=0.01_ranks=2", dx=0.01, t_offset=0.005, ranks=2)
    ds = collect([out / "dx=0.02_ranks=1", out / "dx=0.01_ranks=2"], time_axis="union")
    assert ds["water_level"].dims == ("member", "time", "gauge")
    assert ds["member"].values.tolist() == ["dx=0.02_ranks=1", "dx=0.01_ranks=2"]
    assert ds["dx"].dims == ("member",) and ds["ranks"].values.tolist() == [1, 2]
    assert ds.sizes["time"] == 12 and "union" in ds.attrs["time_alignment"]
    assert ds.attrs["failed_members"] == ""
    # run directories not made by a sweep: parameters read from their run.json scene
    loose = []
    for i, dx in enumerate([0.02, 0.01]):
        d = write_run(tmp_path / f"run{i}", dx=dx)
        meta = read_json(d / "run.json")
        meta["scene"] = {"scene": {"dx": dx}}
        (d / "run.json").write_text(__import__("json").dumps(meta))
        loose.append(d)
    ds = collect(loose, params=["dx=scene.dx"])
    assert ds["water_level"].dims == ("dx", "time", "gauge") and ds["dx"].values.tolist() == [0.01, 0.02]
    ds = collect(loose)
    assert ds["member"].values.tolist() == ["run0", "run1"]
    with pytest.raises(SweepError, match="neither a run directory"):
        collect([tmp_path / "out" / "logs_none"] if False else [tmp_path])


def test_collect_cli(tmp_path, capsys):
    write_run(tmp_path / "a")
    assert collect_main([str(tmp_path / "a"), "--out", str(tmp_path / "c.nc"), "--x-step", "0.05"]) == 0
    ds = xr.open_dataset(tmp_path / "c.nc")
    assert ds["x"].values.tolist() == [0.0, 0.05, 0.1]
    assert collect_main([str(tmp_path / "nothing"), "--out", str(tmp_path / "d.nc")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no such directory" in err and "Traceback" not in err


# ------------------------------------------------------------------------------------ local executor

@pytest.fixture
def fake_env(tmp_path, monkeypatch):
    log = tmp_path / "calls.log"
    monkeypatch.setenv("FAKE_LOG", str(log))
    return fake_solver(tmp_path), log


def test_local_sweep_restart_and_failure(tmp_path, fake_env, capsys):
    python, log = fake_env
    f = sweep_file(tmp_path, """
        [sweep]
        name = "t"
        base = "base.toml"
        end_time = 0.03
        device = "cpu"
        [parameters]
        dx = [0.02, 0.01, -1.0]
        ranks = [1, 2]
        """)
    out = tmp_path / "out"
    args = [str(f), "--out", str(out), "--python", str(python), "--parallel", "2"]
    assert sweep_main(args) == 1                             # one bad member: the others still ran
    printed = capsys.readouterr().out
    assert "2 member(s) did not complete" in printed and "scene.dx: must be positive" in printed
    assert sorted(calls(log)) == sorted(f"dx={dx}_ranks={r} ranks={r} device=cpu"
                                        for dx in ("0.02", "0.01", "-1") for r in (1, 2))
    attempt = read_json(out / "dx=-1_ranks=2" / "attempt.json")
    assert attempt["exit_code"] == 2 and attempt["command"][:3] == [executors.find_mpiexec(), "-n", "2"]
    ds = xr.open_dataset(out / "sweep.nc")
    assert ds["water_level"].dims == ("dx", "ranks", "time", "gauge")
    assert failed_members(ds) == ["dx=-1_ranks=1", "dx=-1_ranks=2"]
    assert np.isnan(ds["water_level"].sel(dx=-1.0)).all()
    assert ds["exit_code"].sel(dx=-1.0).values.tolist() == [2, 2]
    assert ds["run_ranks"].sel(dx=0.01).values.tolist() == [1, 2]     # what run.json says the run used
    assert np.allclose(ds["water_level"].sel(dx=0.01, ranks=2, gauge="G1"), 1.0 + ds["time"])

    log.unlink()
    assert sweep_main(args) == 1
    assert sorted(calls(log)) == ["dx=-1_ranks=1 ranks=1 device=cpu", "dx=-1_ranks=2 ranks=2 device=cpu"]
    f.write_text(f.read_text().replace(", -1.0]", "]"))           # the user drops the bad value
    log.unlink()
    assert sweep_main(args) == 0 and calls(log) == []             # all completed: nothing runs
    for name in ("run.json", "gauges.nc", "profiles.nc"):
        (out / "dx=0.01_ranks=2" / name).unlink()
    assert sweep_main(args) == 0
    assert calls(log) == ["dx=0.01_ranks=2 ranks=2 device=cpu"]
    ds = xr.open_dataset(out / "sweep.nc")
    assert ds.sizes["dx"] == 2 and ds.attrs["failed_members"] == ""


def test_walltime_stops_a_member(tmp_path, fake_env, monkeypatch):
    python, log = fake_env
    monkeypatch.setenv("FAKE_SLEEP", "30")  # the fake solver's run time (a [set] key must be a scene key)
    f = sweep_file(tmp_path, """
        [sweep]
        name = "t"
        base = "base.toml"
        walltime = 2
        [parameters]
        dx = [0.02]
        """)
    t0 = time.monotonic()
    assert sweep_main([str(f), "--out", str(tmp_path / "o"), "--python", str(python), "--no-collect"]) == 1
    assert time.monotonic() - t0 < 20
    d = tmp_path / "o" / "dx=0.02"
    assert read_json(d / "attempt.json")["status"] == "timeout" and run_status(d) == "missing"
    assert "walltime" in (d / "stderr.log").read_text()
    ds = collect([tmp_path / "o"])
    assert ds["status"].item() == "timeout" and ds.attrs["failed_members"] == "dx=0.02"


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_interrupted_sweep_keeps_completed_members(tmp_path, fake_env, sig):
    python, log = fake_env
    f = sweep_file(tmp_path, """
        [sweep]
        name = "t"
        base = "base.toml"
        [parameters]
        dx = [0.02, 0.01]
        """)
    out = tmp_path / "out"
    env = dict(os.environ, PYTHONPATH=str(REPO), FAKE_SLOW="dx=0.01")
    cmd = [sys.executable, "-m", "scourhpc.sweep", "sweep", str(f), "--out", str(out),
           "--python", str(python)]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while len(calls(log)) < 2 and time.monotonic() < deadline:   # first member done, second running
        time.sleep(0.1)
    assert run_status(out / "dx=0.02") == "completed"
    proc.send_signal(getattr(signal, sig))
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130 and "interrupted" in err and "Traceback" not in err
    attempt = read_json(out / "dx=0.01" / "attempt.json")
    assert attempt["status"] == "interrupted"
    # the member's process (own session) was stopped with the sweep, not left running
    pid = int(attempt.get("pid", 0))
    assert pid and not Path(f"/proc/{pid}").exists()
    assert run_status(out / "dx=0.01") == "missing"
    log.unlink()
    assert sweep_main([str(f), "--out", str(out), "--python", str(python)]) == 0
    assert calls(log) == ["dx=0.01 ranks=1 device=auto"]            # only the interrupted member reran


def test_dry_run_and_cli_errors(tmp_path, fake_env, capsys):
    python, log = fake_env
    f = sweep_file(tmp_path, """
        [sweep]
        name = "t"
        base = "base.toml"
        ranks = 2
        [parameters]
        dx = [0.02, 0.01]
        """)
    out = tmp_path / "out"
    assert sweep_main([str(f), "--out", str(out), "--python", str(python), "--dry-run"]) == 0
    printed = capsys.readouterr().out
    assert "dx=0.02" in printed and "2 to run" in printed
    assert (out / "dx=0.01" / "scene.toml").exists() and not (out / "dx=0.01" / "run.json").exists()
    script = (out / "commands.sh").read_text()
    assert f"-n 2 {python} -m scourhpc run {out.resolve()}/dx=0.01/scene.toml" in script
    assert subprocess.run(["bash", "-n", str(out / "commands.sh")]).returncode == 0
    assert calls(log) == []
    # bad input: exit 2 with one line on stderr, no traceback
    bad = tmp_path / "bad.toml"
    bad.write_text('[sweep]\nname = "b"\nbase = "base.toml"\ncombine = "cube"\n[parameters]\ndx = [1]\n')
    assert sweep_main([str(bad)]) == 2
    err = capsys.readouterr().err
    assert err == "scourhpc sweep: [sweep] combine must be 'grid' or 'zip', got 'cube'\n"
    assert sweep_main([str(f), "--executor", "lsf"]) == 2
    assert "invalid choice" in capsys.readouterr().err
    assert main([]) == 2


def test_module_entry_point(tmp_path):
    # `python -m scourhpc.sweep` works without the main scourhpc CLI
    write_run(tmp_path / "a")
    env = dict(os.environ, PYTHONPATH=str(REPO))
    r = subprocess.run([sys.executable, "-m", "scourhpc.sweep", "status", str(tmp_path / "a")],
                       capture_output=True, text=True, env=env)
    assert r.returncode == 0 and "completed" in r.stdout
    assert status_main([str(tmp_path), "--quiet"]) == 1
    # and through the main CLI
    r = subprocess.run([sys.executable, "-m", "scourhpc", "collect", str(tmp_path / "a"), "--out",
                        str(tmp_path / "a.nc")], capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stderr
    assert xr.open_dataset(tmp_path / "a.nc")["member"].values.tolist() == ["a"]


# ------------------------------------------------------------------------------ Slurm and PBS arrays

def _fake_tool(bindir: Path, name: str, record: Path, stdout: str = "") -> None:
    """A stand-in for sbatch/qsub/srun/mpirun: records argv (and a submitted script) then succeeds."""
    bindir.mkdir(exist_ok=True)
    tool = bindir / name
    tool.write_text(f"""#!/bin/bash
printf '%s\\n' "{name} $*" >> {record}
for a in "$@"; do if [ -f "$a" ] && [[ "$a" == *.sh ]]; then cp "$a" {record}.{name}.script; fi; done
# a real qsub reads a script piped to it; one that exits first gave the piping sed a SIGPIPE (exit 141) under load
if [ "{name}" = qsub ] && [ -p /dev/stdin ]; then timeout 5 cat > /dev/null; fi
echo "{stdout}"
""")
    tool.chmod(0o755)


@pytest.mark.parametrize("scheduler", ["slurm", "pbs"])
def test_batch_render_submit_and_tasks(tmp_path, monkeypatch, capsys, scheduler):
    f = sweep_file(tmp_path, """
        [sweep]
        name = "arr"
        base = "base.toml"
        walltime = "1:30:00"
        device = "cuda"
        ranks = 2
        [parameters]
        dx = [0.04, 0.02]
        "phases.water.viscosity" = [1e-3, 2e-3]
        [jobs]
        setup = ["echo setting up"]
        directives = ["--account=abc"]
        gpus_per_task = 1
        [jobs.slurm]
        max_concurrent = 3
        [jobs.pbs]
        directives = ["-q gpu"]
        """)
    out = tmp_path / "out"
    bindir, record = tmp_path / "bin", tmp_path / "record.txt"
    tool = {"slurm": "sbatch", "pbs": "qsub"}[scheduler]
    launcher = {"slurm": "srun", "pbs": "mpirun"}[scheduler]
    _fake_tool(bindir, tool, record, stdout="12345")
    _fake_tool(bindir, launcher, record)
    monkeypatch.setenv("PATH", f"{bindir}{os.pathsep}{os.environ['PATH']}")
    write_run(out / "dx=0.04_water_viscosity=0.001")           # completed already: not in the array
    os.utime(out / "dx=0.04_water_viscosity=0.001" / "run.json", (time.time() + 5, time.time() + 5))
    assert sweep_main([str(f), "--out", str(out), "--executor", scheduler]) == 0
    printed = capsys.readouterr().out
    assert "submitted" in printed and "12345" in printed
    script = out / f"{scheduler}_array.sh"
    assert subprocess.run(["bash", "-n", str(script)]).returncode == 0
    text = script.read_text()
    assert "{{" not in text
    submitted = record.read_text().splitlines()
    assert submitted == [f"{tool} {script}"]
    assert Path(f"{record}.{tool}.script").read_text() == text
    members = (out / "members.txt").read_text().splitlines()
    assert [Path(m).name for m in members] == ["dx=0.04_water_viscosity=0.002",
                                               "dx=0.02_water_viscosity=0.001",
                                               "dx=0.02_water_viscosity=0.002"]
    if scheduler == "slurm":
        for line in ("#SBATCH --job-name=arr", "#SBATCH --array=0-2%3", "#SBATCH --ntasks=2",
                     "#SBATCH --time=01:30:00", "#SBATCH --account=abc", "echo setting up",
                     "#SBATCH --gpus-per-task=1"):
            assert line in text.splitlines(), line
    else:
        for line in ("#PBS -N arr", "#PBS -J 0-2", "#PBS -l select=1:ncpus=2:mpiprocs=2:ngpus=2",
                     "#PBS -l walltime=01:30:00", "#PBS --account=abc", "#PBS -q gpu"):
            assert line in text.splitlines(), line
    # run each array task as the scheduler would: the launcher records the command it was given
    record.unlink()
    index_var = {"slurm": "SLURM_ARRAY_TASK_ID", "pbs": "PBS_ARRAY_INDEX"}[scheduler]
    for i in range(3):
        env = dict(os.environ, **{index_var: str(i)})
        r = subprocess.run(["bash", str(script)], env=env, capture_output=True, text=True, cwd=tmp_path)
        assert r.returncode == 0, r.stderr
    want_launch = "srun" if scheduler == "slurm" else "mpirun -n 2"
    got = record.read_text().splitlines()
    assert got == [f"{want_launch} {sys.executable} -m scourhpc run {m}/scene.toml --out {m} --device cuda --overwrite"
                   for m in members]
    # a task whose member completed in the meantime does nothing
    write_run(Path(members[0]))
    record.unlink()
    r = subprocess.run(["bash", str(script)], env=dict(os.environ, **{index_var: "0"}), capture_output=True,
                       text=True)
    assert r.returncode == 0 and "already completed" in r.stdout and not record.exists()
    # an index past the list is an error, not a silent success
    r = subprocess.run(["bash", str(script)], env=dict(os.environ, **{index_var: "7"}), capture_output=True,
                       text=True)
    assert r.returncode == 2 and "no member for array index 7" in r.stderr


def test_local_member_resumes_only_an_interrupted_run_with_a_snapshot(tmp_path):
    """Issue 24: a member stopped by a signal continues from its snapshot; any other rerun starts clean with
    --overwrite (the member folder holds the sweep's own files, so a plain run would be refused)."""
    from scourhpc.sweep.members import Member, Prepared

    m = Member(name="a", params={}, index={}, sets={}, ranks=1, device="cpu")
    d = tmp_path / "a"
    for status in ("failed", "interrupted"):
        write_run(d, status=status)
        p = Prepared(member=m, dir=d, state="rerun", previous=status)
        assert executors.local_command(p, "py", None)[-1] == "--overwrite"  # no snapshot to continue from
    (d / "particles").mkdir()
    (d / "particles" / "snap_000000.h5").write_bytes(b"")
    assert executors.local_command(p, "py", None)[-2:] == ["--resume", str(d.resolve())]
    p = Prepared(member=m, dir=d, state="pending", previous="missing")
    assert executors.local_command(p, "py", None)[-1] == "--overwrite"


@pytest.mark.parametrize("scheduler", ["slurm", "pbs"])
def test_batch_task_passes_the_walltime_signal_on_and_resubmits(tmp_path, monkeypatch, capsys, scheduler):
    """Issue 24: a task whose member was interrupted continues it (--resume); the stop signal the scheduler sends
    the job script (Slurm: USR1 300 s before the walltime, asked for by --signal=B:USR1@300; PBS: the script's
    own timer) reaches the run, which stops with exit 4; the task then resubmits itself and ends with 0."""
    f = sweep_file(tmp_path, """
        [sweep]
        name = "wt"
        base = "base.toml"
        walltime = "0:30:00"
        [parameters]
        dx = [0.04]
        """)
    out = tmp_path / "out"
    bindir, record = tmp_path / "bin", tmp_path / "record.txt"
    submit, launcher = {"slurm": ("sbatch", "srun"), "pbs": ("qsub", "mpirun")}[scheduler]
    _fake_tool(bindir, submit, record, stdout="1")
    # a run that waits for the stop signal and then stops as scourhpc does
    run = bindir / launcher
    run.write_text(f"""#!/bin/bash
printf '%s\\n' "{launcher} $*" >> {record}
trap 'echo "got USR1" >> {record}; exit 4' USR1
for i in $(seq 300); do sleep 0.1; done
""")
    run.chmod(0o755)
    monkeypatch.setenv("PATH", f"{bindir}{os.pathsep}{os.environ['PATH']}")
    assert sweep_main([str(f), "--out", str(out), "--executor", scheduler]) == 0
    capsys.readouterr()
    script = out / f"{scheduler}_array.sh"
    text = script.read_text()
    if scheduler == "slurm":
        assert "#SBATCH --signal=B:USR1@300" in text.splitlines()
    member = Path((out / "members.txt").read_text().split()[0])
    write_run(member, status="interrupted")  # stopped at an earlier walltime, with a snapshot
    (member / "particles").mkdir()
    (member / "particles" / "snap_000003.h5").write_bytes(b"")
    record.unlink()
    index_var = {"slurm": "SLURM_ARRAY_TASK_ID", "pbs": "PBS_ARRAY_INDEX"}[scheduler]
    p = subprocess.Popen(["bash", str(script)], env=dict(os.environ, **{index_var: "0"}), stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    t0 = time.monotonic()
    while not (record.exists() and launcher in record.read_text()):
        assert time.monotonic() - t0 < 20 and p.poll() is None, p.communicate()
        time.sleep(0.05)
    p.send_signal(signal.SIGUSR1)
    stdout, stderr = p.communicate(timeout=30)
    assert p.returncode == 0, stdout + stderr
    lines = record.read_text().splitlines()
    assert lines[0].startswith(f"{launcher} ") and lines[0].endswith(f"--resume {member}"), lines
    assert lines[1] == "got USR1" and "resubmitted (1 of 20)" in stdout
    if scheduler == "slurm":
        assert lines[2] == f"sbatch --array=0 --export=ALL,SCOURHPC_RESUBMIT=1 {script}"
    else:
        assert lines[2] == "qsub -v SCOURHPC_TASK=0,SCOURHPC_RESUBMIT=1"
    # a cancelled job (TERM: scancel, qdel) stops the run the same way but does not come back
    record.unlink()
    p = subprocess.Popen(["bash", str(script)], env=dict(os.environ, **{index_var: "0"}), stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    while not (record.exists() and launcher in record.read_text()):
        assert p.poll() is None, p.communicate()
        time.sleep(0.05)
    p.send_signal(signal.SIGTERM)
    stdout, stderr = p.communicate(timeout=30)
    assert p.returncode == 4 and record.read_text().splitlines()[1:] == ["got USR1"], stdout + stderr


def test_batch_without_scheduler_prints_command(tmp_path, monkeypatch, capsys):
    f = sweep_file(tmp_path, """
        [sweep]
        name = "one"
        base = "base.toml"
        [parameters]
        dx = [0.04]
        ranks = [1, 4]
        """)
    monkeypatch.setenv("PATH", "/usr/bin:/bin")
    assert shutil.which("qsub") is None
    out = tmp_path / "out"
    assert sweep_main([str(f), "--out", str(out), "--executor", "pbs"]) == 0
    printed = capsys.readouterr().out
    for r in (1, 4):
        assert f"qsub {out.resolve()}/pbs_array_r{r}_auto.sh" in printed
        text = (out / f"pbs_array_r{r}_auto.sh").read_text()
        assert "#PBS -J" not in text                           # PBS refuses one-element arrays
        assert f"mpirun -n {r} " in text and f"mpiprocs={r}" in text
        assert subprocess.run(["bash", "-n", str(out / f"pbs_array_r{r}_auto.sh")]).returncode == 0
    assert "qsub not found on PATH" in printed
    assert sweep_main([str(f), "--out", str(out), "--executor", "slurm", "--dry-run"]) == 0
    assert "dry run; submit 1 member(s) with:\n  sbatch" in capsys.readouterr().out


def test_template_placeholders_are_checked():
    with pytest.raises(SweepError, match="placeholder"):
        executors.render("#SBATCH --x={{nope}}", {})
    assert executors.render("a={{ x }} $HOME ${B:-1}", {"x": "1"}) == "a=1 $HOME ${B:-1}"
    for sched in ("slurm", "pbs"):
        assert executors.template_path(sched).parent == REPO / "jobs"
    assert (REPO / "scourhpc" / "sweep" / "templates" / "slurm_array.sh.tmpl").read_text() == \
        (REPO / "jobs" / "slurm_array.sh.tmpl").read_text()


# ------------------------------------------------------------------------------------ example sweeps

def _grid_size(path: Path) -> int:
    """Members of a `combine = "grid"` sweep read from its file: the product of its parameters' value counts."""
    import math
    import tomllib

    d = tomllib.loads(path.read_text())
    assert d["sweep"]["combine"] == "grid", path
    return math.prod(len(v["values"] if isinstance(v, dict) else v) for v in d["parameters"].values())


def test_example_sweeps_parse():
    hbp = load_sweep(REPO / "workflows" / "hbp_mn.toml")
    assert hbp.dims == ["m", "n"] and hbp.base == "erodible_dambreak2d"
    assert {p.key for p in hbp.parameters} == {"phases.sediment.hbp_m", "phases.sediment.hbp_n"}
    res = load_sweep(REPO / "workflows" / "resolution.toml")
    assert res.dims == ["dx"] and res.base == "dambreak2d"
    bnd = load_sweep(REPO / "workflows" / "cost_accuracy_boundary.toml")
    assert bnd.dims == ["dx", "boundary"]
    for name in ("hbp_mn", "resolution", "cost_accuracy_boundary", "cost_accuracy"):
        f = REPO / "workflows" / f"{name}.toml"
        members = expand(load_sweep(f))
        assert len(members) == _grid_size(f) >= 2 and len({m.name for m in members}) == len(members), name


@pytest.mark.parametrize("name", ["cost_accuracy", "cost_accuracy_boundary"])
def test_cost_accuracy_sweeps_dry_run_valid_scenes(name, tmp_path):
    out = tmp_path / name
    assert sweep_main([str(REPO / "workflows" / f"{name}.toml"), "--out", str(out), "--dry-run"]) == 0
    assert len(list(out.glob("*/scene.toml"))) == len(expand(load_sweep(REPO / "workflows" / f"{name}.toml")))


@pytest.mark.parametrize("name", ["resolution", "hbp_mn"])
def test_example_sweeps_dry_run_valid_scenes(name, tmp_path, capsys):
    from scourhpc import scene

    spec = load_sweep(REPO / "workflows" / f"{name}.toml")
    out = tmp_path / name
    for executor in ("local", "slurm"):
        assert sweep_main([str(REPO / "workflows" / f"{name}.toml"), "--out", str(out), "--dry-run",
                           "--executor", executor]) == 0
    printed = capsys.readouterr().out
    assert "INVALID" not in printed
    for m in expand(spec):
        scene.validate(scene.load_scene_dict(str(out / m.name / "scene.toml")))
    assert subprocess.run(["bash", "-n", str(out / "slurm_array.sh")]).returncode == 0

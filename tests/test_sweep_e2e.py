"""End to end: a real 2 x 2 sweep (dx x ranks) of dambreak2d through `python -m scourhpc run` and mpiexec."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from scourhpc.sweep.analysis import failed_members
from scourhpc.sweep.cli import sweep_main
from scourhpc.sweep.executors import find_mpiexec

pytestmark = pytest.mark.mpi

SWEEP = """\
[sweep]
name = "tiny"
base = "dambreak2d"
combine = "grid"
device = "cpu"
walltime = "00:05:00"
end_time = 0.002
parallel = 2

[set]
"output.gauge_interval" = 0.0005
"output.snapshot_interval" = 1.0

[parameters]
dx = [0.008, 0.006]
ranks = [1, 2]
"""


def _mtimes(out: Path) -> dict[str, int]:
    return {p.parent.name: p.stat().st_mtime_ns for p in out.glob("*/attempt.json")}


def test_tiny_local_sweep(tmp_path, capsys):
    if find_mpiexec() is None:
        pytest.skip("no mpiexec (pip install mpich)")
    f = tmp_path / "tiny.toml"
    f.write_text(SWEEP)
    out = tmp_path / "sweep"
    assert sweep_main([str(f), "--out", str(out)]) == 0, capsys.readouterr()
    ds = xr.open_dataset(out / "sweep.nc")
    assert ds.attrs["Conventions"] == "CF-1.8" and ds.attrs["failed_members"] == ""
    assert ds["water_level"].dims == ("dx", "ranks", "time", "gauge")
    assert ds["pressure"].dims == ("dx", "ranks", "time", "probe")
    assert ds["front_position"].dims == ("dx", "ranks", "time")
    assert ds["dx"].values.tolist() == [0.008, 0.006] and ds["dx"].attrs["units"] == "m"
    assert ds["ranks"].values.tolist() == [1, 2]
    assert ds["gauge"].values.tolist() == ["G1"] and ds["probe"].values.tolist() == ["P_back"]
    assert ds["water_level"].attrs["units"] == "m" and ds["pressure"].attrs["units"] == "Pa"
    assert ds["front_position"].attrs["units"] == "m" and ds["time"].attrs["units"] == "s"
    assert ds.sizes["time"] >= 4 and float(ds["time"].max()) == pytest.approx(0.002, abs=3e-4)
    for v in ("water_level", "pressure", "front_position"):
        assert np.isfinite(ds[v].isel(time=slice(0, -1))).all(), v
    # every member ran as asked: its own run.json says so
    assert (ds["status"] == "completed").all()
    assert (ds["run_ranks"] == ds["ranks"]).all()
    assert (ds["device"] == "cpu").all()
    assert (ds["wall_time"] > 0).all() and (ds["steps"] > 0).all()
    # coarser dx, fewer particles; rank count does not change the scene
    p = ds["particles"]
    assert (p.sel(dx=0.008) < p.sel(dx=0.006)).all() and (p.sel(ranks=1) == p.sel(ranks=2)).all()
    # the column starts at x = a = 0.05715 m and has barely moved after 2 ms
    front0 = ds["front_position"].isel(time=0)
    assert np.allclose(front0, 0.05715, atol=0.01)
    # probe 1 cm above the bed at the back wall: of the order of rho g (2a - 0.01) ~ 1.02 kPa
    assert (abs(ds["pressure"].isel(time=0, probe=0) - 1023.0) < 400.0).all()

    # rerun: everything completed, nothing runs
    before = _mtimes(out)
    capsys.readouterr()
    assert sweep_main([str(f), "--out", str(out)]) == 0
    assert "0 to run" in capsys.readouterr().out and _mtimes(out) == before
    # delete one member's outputs: only that member runs again
    victim = out / "dx=0.006_ranks=2"
    for name in ("run.json", "gauges.nc"):
        (victim / name).unlink()
    assert sweep_main([str(f), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "1 to run" in printed
    after = _mtimes(out)
    assert {k for k in after if after[k] != before[k]} == {"dx=0.006_ranks=2"}
    ds = xr.open_dataset(out / "sweep.nc")
    assert np.isfinite(ds["front_position"].sel(dx=0.006, ranks=2)).any()


def test_failing_member_is_reported(tmp_path, capsys):
    f = tmp_path / "bad.toml"
    f.write_text(SWEEP.replace("dx = [0.008, 0.006]\nranks = [1, 2]",
                               '"phases.water.viscosity" = { values = [1.0e-3, -1.0], name = "mu" }'))
    out = tmp_path / "sweep"
    assert sweep_main([str(f), "--out", str(out)]) == 1            # the sweep ran through, with a failure
    printed = capsys.readouterr().out
    assert "1 member(s) did not complete: mu=-1 (failed)" in printed
    ds = xr.open_dataset(out / "sweep.nc")
    assert failed_members(ds) == ["mu=-1"]
    assert ds["status"].values.tolist() == ["completed", "failed"]
    assert ds["exit_code"].values.tolist() == [0, 2]
    assert np.isfinite(ds["front_position"].sel(mu=1e-3)).any()
    assert np.isnan(ds["front_position"].sel(mu=-1.0)).all()
    assert "viscosity" in (out / "mu=-1" / "stderr.log").read_text()
    assert os.path.getsize(out / "mu=-1" / "scene.toml") > 0


STOPPED = """\
[sweep]
name = "stopped"
base = "dambreak2d"
device = "cpu"
end_time = 0.06
parallel = 1

[set]
"output.log_interval" = 0.05
"output.snapshot_interval" = 0.03

[parameters]
dx = [0.008, 0.006]
"""


def test_stopped_sweep_resumes_its_partial_member(tmp_path, capsys):
    """Issue 24: a SIGTERM to a local sweep reaches its running member, which ends its step with a snapshot
    (run.json 'interrupted'); the next sweep skips the completed member, continues the interrupted one in place
    from that snapshot, and collect holds each member once, on one time axis."""
    import json
    import signal
    import subprocess
    import sys
    import time

    f = tmp_path / "stopped.toml"
    f.write_text(STOPPED)
    out = tmp_path / "sweep"
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]))
    proc = subprocess.Popen([sys.executable, "-m", "scourhpc.sweep", "sweep", str(f), "--out", str(out)], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    log = out / "dx=0.006" / "stderr.log"
    deadline = time.monotonic() + 120
    while not (log.exists() and "step=" in log.read_text()):  # the second member's time loop runs
        assert time.monotonic() < deadline and proc.poll() is None, proc.communicate()
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=90)
    assert proc.returncode == 130 and "Traceback" not in err, err
    first = json.loads((out / "dx=0.008" / "run.json").read_text())
    info = json.loads((out / "dx=0.006" / "run.json").read_text())
    assert first["status"] == "completed"
    assert info["status"] == "interrupted" and info["interrupted"]["signal"] == "SIGTERM", info.get("status")
    stopped_at = info["steps"]
    assert sweep_main([str(f), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "1 to run" in printed and "rerun (was interrupted)" in printed
    info = json.loads((out / "dx=0.006" / "run.json").read_text())
    assert info["status"] == "completed" and info["resumed_from"]["in_place"]
    assert info["start_step"] == stopped_at < info["steps"]
    assert json.loads((out / "dx=0.008" / "run.json").read_text())["finished_utc"] == first["finished_utc"]
    ds = xr.open_dataset(out / "sweep.nc")
    assert ds.sizes["dx"] == 2 and (ds["status"] == "completed").all()
    with xr.open_dataset(out / "dx=0.006" / "gauges.nc") as g:
        t = g["time"].values
    assert np.all(np.diff(t) > 0) and t[0] == 0.0 and t[-1] == pytest.approx(0.06)
    assert len(t) == round(0.06 / 0.005) + 1  # each gauge time once, none lost at the interrupt

"""The command line as users call it, and the run directory against the contract checker."""

import json
import subprocess
import sys

import numpy as np

from scourhpc.cli import main


def _cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "scourhpc", *args], capture_output=True, text=True, cwd=cwd)


def test_cases_list_show_copy(tmp_path, capsys):
    assert main(["cases"]) == 0
    out = capsys.readouterr().out
    for name in ("dambreak2d", "dambreak3d", "hydrostatic2d"):
        assert name in out
    assert main(["cases", "show", "dambreak3d"]) == 0
    assert "SPHERIC" in capsys.readouterr().out
    dest = tmp_path / "db.toml"
    assert main(["cases", "copy", "dambreak2d", str(dest)]) == 0
    assert dest.read_text().startswith("# Martin & Moyce")
    assert main(["cases", "copy", "dambreak2d", str(dest)]) == 2  # never overwrites
    assert main(["cases", "show", "nosuchcase"]) == 2


def test_check_prints_plan(capsys):
    assert main(["check", "dambreak3d", "--set", "scene.dx=0.04"]) == 0
    out = capsys.readouterr().out
    for word in ("particles", "water", "wall", "dx = 0.04", "c0 =", "time step", "limited by", "effects",
                 "delta_sph", "viscosity", "memory"):
        assert word in out, word
    assert main(["check", "dambreak3d", "--set", "physics.viscosity=\"artificial\"", "--set", "scene.dx=0.04"]) == 0
    out = capsys.readouterr().out
    assert "artificial_viscosity" in out and "eqs. 3.11-3.13" not in out


def test_run_writes_contract_run_directory(tmp_path, checker):
    out = tmp_path / "run"
    r = _cli("run", "dambreak2d", "--device", "cpu", "--out", str(out), "--end-time", "0.01", "--no-progress")
    assert r.returncode == 0, r.stderr
    assert str(out) in r.stdout
    chk = subprocess.run([sys.executable, str(checker), str(out)], capture_output=True, text=True)
    assert chk.returncode == 0, chk.stdout
    info = json.loads((out / "run.json").read_text())
    assert info["status"] == "completed"
    assert info["ranks"] == 1 and info["steps"] > 0
    for k in ("neighbours", "rates", "stress", "integrate", "dt"):
        assert info["time_per_pass"][k] > 0
    import warp

    assert info["versions"]["warp"] == warp.__version__  # the installed one (run.json reads package metadata)
    # resume from the last snapshot and continue
    out2 = tmp_path / "resumed"
    r = _cli("run", "dambreak2d", "--device", "cpu", "--out", str(out2), "--end-time", "0.015", "--no-progress",
             "--resume", str(out))
    assert r.returncode == 0, r.stderr
    info2 = json.loads((out2 / "run.json").read_text())
    assert abs(info2["simulated_time"] - 0.015) < 1e-9
    assert info2["start_step"] == info["steps"] < info2["steps"]  # step numbers go on across a resume (issue 24)


def test_resume_at_another_resolution_is_refused(tmp_path):
    """A snapshot continues only the dx (and h) it was written at: masses and h follow dx, so resuming a dx = 0.002
    heap with --set scene.dx=0.01 used to run silently on the wrong masses. Exit 2 and the fix named."""
    out = tmp_path / "run"
    assert _cli("run", "dambreak2d", "--device", "cpu", "--out", str(out), "--end-time", "0.001",
                "--no-progress").returncode == 0
    r = _cli("run", "dambreak2d", "--device", "cpu", "--out", str(tmp_path / "r2"), "--end-time", "0.002",
             "--no-progress", "--resume", str(out), "--set", "scene.dx=0.004")
    assert r.returncode == 2, r.stderr
    assert "dx = 0.0028575" in r.stderr and "--set scene.dx=0.0028575" in r.stderr and "Traceback" not in r.stderr
    r = _cli("run", "dambreak2d", "--device", "cpu", "--out", str(tmp_path / "r3"), "--end-time", "0.002",
             "--no-progress", "--resume", str(out), "--set", "scene.h_over_dx=1.3")
    assert r.returncode == 2 and "h_over_dx" in r.stderr, r.stderr


def test_same_short_run_is_reproducible(tmp_path):
    """Two identical CPU runs: same particle count, same mass, bit-identical positions."""
    from scourhpc.io import latest_snapshot, read_snapshot

    res = []
    for k in range(2):
        out = tmp_path / f"r{k}"
        assert _cli("run", "dambreak2d", "--device", "cpu", "--out", str(out), "--end-time", "0.005",
                    "--no-progress").returncode == 0
        f, _ = read_snapshot(latest_snapshot(out))
        res.append(f)
    a, b = res
    assert len(a["id"]) == len(b["id"])
    oa, ob = np.argsort(a["id"]), np.argsort(b["id"])
    assert np.array_equal(a["position"][oa], b["position"][ob])


def test_bad_device_and_end_time():
    r = _cli("run", "dambreak2d", "--device", "tpu")
    assert r.returncode == 2 and "--device tpu" in r.stderr
    r = _cli("run", "dambreak2d", "--device", "cpu", "--end-time", "-1")
    assert r.returncode == 2


def test_end_time_longer_than_the_scene_admits_its_profile_times(tmp_path):
    import xarray as xr

    out = tmp_path / "long"
    r = _cli("run", "sediment_collapse2d", "--device", "cpu", "--no-progress", "--out", str(out),
             "--set", "scene.dx=0.01", "--set", "scene.end_time=0.004", "--set", "output.profile_times=[0.008]",
             "--end-time", "0.01")
    assert r.returncode == 0, r.stderr
    with xr.open_dataset(out / "profiles.nc") as ds:
        assert ds.sizes["time"] == 1 and abs(float(ds.time[0]) - 0.008) < 1e-3
    assert json.loads((out / "run.json").read_text())["simulated_time"] >= 0.01 - 1e-9
    # without --end-time the profile time past the scene's end is an input error
    r = _cli("run", "sediment_collapse2d", "--device", "cpu", "--no-progress", "--out", str(tmp_path / "bad"),
             "--set", "scene.end_time=0.004", "--set", "output.profile_times=[0.008]")
    assert r.returncode == 2 and "output.profile_times" in r.stderr


def test_levels_ignore_the_lid():
    from scourhpc.recorders import crossing_height, floor_top

    z = np.linspace(-0.1, 1.1, 121)
    wall = ((z < 0.0) | (z > 1.0)).astype(float)  # floor below 0, lid above 1
    assert abs(floor_top(z, wall) - 0.0) < 0.011
    fluid = (z < 0.3).astype(float) * (z > 0.0)
    assert abs(crossing_height(z, fluid) - 0.3) < 0.011
    assert np.isnan(crossing_height(z, np.zeros_like(z)))

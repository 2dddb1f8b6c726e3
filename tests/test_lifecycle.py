"""Batch-safe runs (issue 24): stop signals, exact restarts, run directories that never mix, provenance.

Coarse dambreak2d (dx = 0.006 m: 637 particles, 8 steps per ms) so a run to 0.1 s takes ~3 s on one core."""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time
from datetime import datetime
from pathlib import Path

import h5py
import numpy as np
import pytest
import xarray as xr

from scourhpc.cli import main

ROOT = Path(__file__).resolve().parents[1]
COARSE = ["dambreak2d", "--device", "cpu", "--set", "scene.dx=0.006", "--no-progress"]
T_END = 0.1  # the scene's snapshots are 0.05 s apart: T/2 is on the timetable


def _env(**kw: str) -> dict[str, str]:
    e = {k: v for k, v in os.environ.items() if not k.startswith("SCOURHPC_")}
    e.update(PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""), PYTHONUNBUFFERED="1", **kw)
    return e


def _cli(*args: str, **env: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "scourhpc", "run", *args], capture_output=True, text=True,
                          cwd=ROOT, env=_env(**env), timeout=300)


def run_json(run: Path) -> dict:
    return json.loads((run / "run.json").read_text())


def snaps(run: Path) -> list[Path]:
    return sorted((run / "particles").glob("snap_*.h5"))


def assert_same_snapshot(a: Path, b: Path) -> None:
    """Every dataset and the time and step attributes, bit for bit."""
    with h5py.File(a) as fa, h5py.File(b) as fb:
        assert sorted(fa) == sorted(fb)
        for k in fa:
            x, y = fa[k][()], fb[k][()]
            assert x.dtype == y.dtype and np.array_equal(x, y), (k, a, b)
        for k in ("time", "step"):
            assert fa.attrs[k] == fb.attrs[k], (k, fa.attrs[k], fb.attrs[k])


def assert_same_gauges(a: Path, b: Path, after: float = -1.0) -> None:
    with xr.open_dataset(a / "gauges.nc") as ga, xr.open_dataset(b / "gauges.nc") as gb:
        ta, tb = ga["time"].values, gb["time"].values
        assert np.array_equal(ta[ta > after], tb[tb > after])
        for v in ga.data_vars:
            assert np.array_equal(ga[v].values[ta > after], gb[v].values[tb > after], equal_nan=True), v


@pytest.fixture(scope="module")
def full_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("full") / "run"
    r = _cli(*COARSE, "--end-time", str(T_END), "--out", str(out))
    assert r.returncode == 0, r.stderr
    return out


def test_sigterm_at_a_random_step_then_resume_is_bit_for_bit(full_run, tmp_path, checker):
    """Acceptance: a run to T/2, resumed in place towards T, gets a real SIGTERM from outside at a random moment
    (so a random step), ends that step with a snapshot (exit 4, run.json 'interrupted' with the signal and the
    time), and `--resume RUN` finishes it: the final snapshot, every snapshot after T/2 and every gauge sample
    equal the uninterrupted run's bit for bit, and the steps count on across both resumes."""
    out = tmp_path / "run"
    r = _cli(*COARSE, "--end-time", str(T_END / 2), "--out", str(out))
    assert r.returncode == 0, r.stderr
    half_steps = run_json(out)["steps"]
    # the resume towards T: log lines every 0.05 s of wall time tell that the time loop runs
    cmd = [sys.executable, "-m", "scourhpc", "run", *COARSE[:-1], "--end-time", str(T_END), "--resume", str(out),
           "--set", "output.log_interval=0.05"]
    p = subprocess.Popen(cmd, stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True, cwd=ROOT, env=_env())
    while "step=" not in (line := p.stderr.readline()):
        assert line, "the run ended before its time loop printed progress"
    time.sleep(random.uniform(0.0, 0.5))
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=120)
    err = line + err
    assert p.returncode == 4, err
    info = run_json(out)
    i = info["interrupted"]
    print(f"\nSIGTERM landed after step {i['step']} (t = {i['simulated_time']:.5f} s)")
    assert info["status"] == "interrupted" and i["signal"] == "SIGTERM" and half_steps < i["step"] < 800
    assert datetime.fromisoformat(i["utc"]) and 0.05 < i["simulated_time"] < T_END
    assert "interrupted by SIGTERM" in err and f"--resume {out}" in err and "Traceback" not in err
    with h5py.File(i["snapshot"]) as f:  # the snapshot of the interrupt, written as the run stopped
        assert f.attrs["step"] == i["step"] and f.attrs["time"] == i["simulated_time"]
    with xr.open_dataset(out / "gauges.nc") as g:  # flushed at the interrupt: every sample up to it
        assert float(g["time"][-1]) == pytest.approx(i["simulated_time"], abs=0.005)
    chk = subprocess.run([sys.executable, str(checker), str(out)], capture_output=True,
                         text=True)
    assert chk.returncode == 0, chk.stdout
    # continue: in place, from the run's own scene.toml, as the message says
    r = _cli(str(out / "scene.toml"), "--device", "cpu", "--no-progress", "--resume", str(out))
    assert r.returncode == 0, r.stderr
    info = run_json(out)
    assert info["status"] == "completed" and info["steps"] == run_json(full_run)["steps"]
    assert info["start_step"] == i["step"] and info["resumed_from"]["step"] == i["step"]
    assert_same_snapshot(snaps(full_run)[-1], snaps(out)[-1])
    assert_same_gauges(full_run, out)
    # the snapshots of the timetable after T/2 (the interrupt's own one aside) are the uninterrupted run's
    on_time = [s for s in snaps(out) if s.name != Path(i["snapshot"]).name]
    assert len(on_time) == len(snaps(full_run))
    for a, b in zip(snaps(full_run), on_time):
        assert_same_snapshot(a, b)
    with xr.open_dataset(out / "gauges.nc") as g:
        assert np.all(np.diff(g["time"].values) > 0)  # each time once
    log = (out / "run.log").read_text()
    assert "interrupted by SIGTERM" in log and "completed:" in log
    chk = subprocess.run([sys.executable, str(checker), str(out)], capture_output=True,
                         text=True)
    assert chk.returncode == 0, chk.stdout


def test_the_pressures_a_snapshot_holds_are_the_ones_resumed(full_run):
    """A resume starts from the snapshot's pressures (float32 from the device), not the equation of state
    evaluated again in numpy, which rounds differently: the first evaluation after a resume reads them."""
    from scourhpc.build import Particles
    from scourhpc.io import read_snapshot
    from scourhpc.model import Model, State
    from scourhpc.restart import particles_from_snapshot
    from scourhpc.scene import load_scene

    scene = load_scene("dambreak2d", ["scene.dx=0.006", f"scene.end_time={T_END}"])
    snap = snaps(full_run)[1]
    parts, t, step = particles_from_snapshot(snap, scene)
    assert step > 0 and t == 0.05
    st = State(Model(scene, "cpu"), parts)
    fields, _ = read_snapshot(snap)
    assert np.array_equal(st.host()["pressure"], fields["pressure"])
    again = State(Model(scene, "cpu"), Particles(**{**parts.__dict__, "pressure": None}))
    # the equation of state on the host differs in the last bits for some particles: why the field is carried
    assert not np.array_equal(again.host()["pressure"], fields["pressure"])


def test_out_is_never_mixed(tmp_path, capsys):
    """A non-empty --out is refused (exit 2, one line naming --overwrite and --resume); --overwrite starts clean
    (the old snapshots go, other files stay); a scene file alone in the folder is no obstacle; --resume with an
    end time not after the snapshot is exit 2."""
    out = tmp_path / "run"
    args = ["run", *COARSE, "--end-time", "0.004", "--set", "output.snapshot_interval=0.002", "--out", str(out)]
    assert main(args) == 0
    first = [s.name for s in snaps(out)]
    capsys.readouterr()
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--overwrite" in err and "--resume" in err and "not empty" in err, err
    (out / "notes.txt").write_text("mine")
    assert main([*args, "--set", "output.snapshot_interval=0.004", "--overwrite"]) == 0
    assert [s.name for s in snaps(out)] == first[:2] and (out / "notes.txt").read_text() == "mine"
    xdmf = (out / "particles" / "particles.xdmf").read_text()
    assert xdmf.count("<Time ") == 2
    capsys.readouterr()
    # the run reached 0.004 s: continuing it to 0.003 s or 0.004 s is no run at all
    for t in ("0.003", "0.004"):
        assert main(["run", *COARSE, "--resume", str(out), "--end-time", t]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "t = 0.004 s" in err and "--end-time after" in err, err
    assert main(["run", *COARSE, "--resume", str(out), "--end-time", "0.006", "--overwrite"]) == 2
    assert "exclude each other" in capsys.readouterr().err
    # in place from an earlier snapshot: the later one (another history) goes, gauges are cut back to the
    # snapshot (a second sample at 0.004 s would be refused as not increasing), and the rerun gives the same end
    with h5py.File(snaps(out)[-1]) as f:
        end = {k: f[k][()] for k in f}
    assert main(["run", *COARSE, "--resume", str(snaps(out)[0]), "--end-time", "0.004"]) == 0
    assert "1 snapshot(s) after t = 0 s removed" in capsys.readouterr().err
    assert [s.name for s in snaps(out)] == first[:2]
    with h5py.File(snaps(out)[-1]) as f:
        assert all(np.array_equal(f[k][()], v) for k, v in end.items())
    with xr.open_dataset(out / "gauges.nc") as g:
        assert g["time"].values.tolist() == [0.0, pytest.approx(0.004)]
    # a folder holding only the scene to run
    d = tmp_path / "member"
    d.mkdir()
    (d / "scene.toml").write_text((out / "scene.toml").read_text())
    assert main(["run", str(d / "scene.toml"), "--device", "cpu", "--no-progress", "--out", str(d)]) == 0
    assert (d / "scene.toml").read_text() == (out / "scene.toml").read_text()  # the input is left alone


def test_snapshot_write_error_keeps_earlier_files(tmp_path, capsys, monkeypatch):
    """An I/O error half-way through the second snapshot (injected): exit 1 with the path of that snapshot,
    the first snapshot, the XDMF, gauges.nc and run.json as they were (no temporaries left)."""
    out = tmp_path / "run"
    monkeypatch.setenv("SCOURHPC_FAULT_SNAPSHOT", "1")
    rc = main(["run", *COARSE, "--end-time", "0.004", "--set", "output.snapshot_interval=0.002", "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 1 and err.count("\n") == 2, err  # the run's header line, then the error
    assert f"could not write the snapshot {out / 'particles' / 'snap_000001.h5'}" in err
    assert [s.name for s in snaps(out)] == ["snap_000000.h5"]
    with h5py.File(snaps(out)[0]) as f:
        assert f.attrs["time"] == 0.0 and len(f["id"]) == 637
    assert "snap_000001" not in (out / "particles" / "particles.xdmf").read_text()
    assert not list(out.rglob(".*tmp*"))
    with xr.open_dataset(out / "gauges.nc") as g:
        assert g.sizes["time"] == 1
    info = run_json(out)
    assert info["status"] == "failed" and "snap_000001.h5" in info["error"]


def test_provenance_scene_toml_and_run_log(tmp_path, capsys):
    """run.json: command line, UTC start and end, version, commit; scene.toml reruns the run bit for bit;
    run.log holds the console's lines; a resumed run names its snapshot."""
    from scourhpc.lifecycle import git_commit

    out = tmp_path / "a"
    assert main(["run", *COARSE, "--end-time", "0.003", "--out", str(out)]) == 0
    console = capsys.readouterr()
    info = run_json(out)
    assert info["command"] == "scourhpc run " + " ".join([*COARSE, "--end-time", "0.003", "--out", str(out)])
    t0, t1 = (datetime.fromisoformat(info[k]) for k in ("started_utc", "finished_utc"))
    assert t0.utcoffset().total_seconds() == 0 and t0 <= t1
    from scourhpc import __version__

    assert info["scourhpc_version"] == __version__ and info["start_step"] == 0 and "resumed_from" not in info
    assert info["git_commit"] is None or len(info["git_commit"].split("-")[0]) == 40
    assert git_commit(tmp_path) is None  # not a checkout: no commit, no failure
    log = (out / "run.log").read_text()
    assert "scourhpc " in log and "completed:" in log
    assert all(line in log for line in (console.out + console.err).splitlines() if line.strip())
    b = tmp_path / "b"
    assert main(["run", str(out / "scene.toml"), "--device", "cpu", "--no-progress", "--out", str(b)]) == 0
    assert_same_snapshot(snaps(out)[-1], snaps(b)[-1])
    c = tmp_path / "c"
    assert main(["run", *COARSE, "--end-time", "0.004", "--resume", str(out), "--out", str(c)]) == 0
    rf = run_json(c)["resumed_from"]
    assert rf["snapshot"] == str(snaps(out)[-1]) and rf["step"] == info["steps"] and not rf["in_place"]
    assert run_json(c)["start_step"] == info["steps"] < run_json(c)["steps"]


def test_sediment_stop_and_resume_keeps_profiles_flags_and_plugs(tmp_path):
    """The same on a sediment scene (yield flags, plug anchors, bed profiles): stopped at a step by the signal hook,
    resumed in place, equal to the straight run in every snapshot field, gauge and profile."""
    args = ["sediment_collapse2d", "--device", "cpu", "--no-progress", "--set", "scene.dx=0.01", "--end-time",
            "0.01", "--set", "output.profile_times=[0.0, 0.004, 0.006, 0.01]"]
    full, run = tmp_path / "full", tmp_path / "run"
    assert _cli(*args, "--out", str(full)).returncode == 0
    r = _cli(*args, "--out", str(run), SCOURHPC_FAULT="signal:251:0")
    assert r.returncode == 4 and run_json(run)["steps"] == 251, r.stderr
    r = _cli(str(run / "scene.toml"), "--device", "cpu", "--no-progress", "--resume", str(run))
    assert r.returncode == 0, r.stderr
    assert_same_snapshot(snaps(full)[-1], snaps(run)[-1])
    with h5py.File(snaps(run)[-1]) as f:
        assert "yielded" in f and "plug_anchor" in f
    assert_same_gauges(full, run)
    with xr.open_dataset(full / "profiles.nc") as a, xr.open_dataset(run / "profiles.nc") as b:
        assert a.sizes["time"] == b.sizes["time"] == 4
        for v in ("bed_level", "free_surface"):
            assert np.array_equal(a[v].values, b[v].values, equal_nan=True), v

"""Fast slab crossing under MPI (issue 7): a free block of water at the speed the sound-speed step allows
(u dt = 0.2 h per step: 2/3 of the Courant distance 0.3 h, 80 % of the halo skin 0.25 h) crosses every slab
face with 2 and 3 ranks: all particles arrive, with the same count and mass, in the state of the 1-rank run bit
for bit (this replaced test_parallel's block crossing two slabs at a uniform 40 m/s, a weaker copy).
Plus the faults under MPI: a NaN planted on rank 1, a raising rank, and resuming after both."""

from __future__ import annotations

import json

import numpy as np
import pytest
from references import assert_scene_mass
from stab_common import (
    assert_finite,
    assert_healthy,
    initial_of,
    mpi_ready,
    mpirun,
    run_json,
    snapshot_by_id,
    solver_for,
    write_scene,
)

from scourhpc.io import latest_snapshot

pytestmark = [pytest.mark.mpi, pytest.mark.skipif(not mpi_ready(), reason="needs mpi4py and an mpiexec (mpich)")]
CE = 10
U, DU, C0 = 40.0, 2.0, 60.0
TOL_SERIAL = 1e-5  # against the serial solver, relative to the field's largest magnitude (see test_fast_slab_crossing)
UNIFORM = {"SCOURHPC_SLAB_INIT": "uniform", "SCOURHPC_BALANCE_EVERY": "0"}


def crossing(end: float = 0.01625) -> dict:
    """A 0.2 x 0.1 m block (200 particles, dx = 0.01 m), c0 = 60 m/s, no gravity, no walls, in a 1 m domain: its
    rear half at 42 m/s runs into its front half at 38 m/s (a compression wave, so that the halos carry real
    gradients across the slab faces); at the mean 40 m/s it travels 0.65 m (217 steps), from x in [0.04, 0.24]
    to about [0.69, 0.89]."""
    return {"scene": {"name": "crossing", "description": "a free block through every slab face", "dim": 2,
                      "dx": 0.01, "end_time": end, "gravity": [0.0, 0.0]},
            "domain": {"min": [0.0, -0.2], "max": [1.0, 0.3]},  # the collision spreads the block by ~7 cm in y
            "phases": {"water": {"kind": "liquid", "rho0": 1000.0, "viscosity": 1.0e-3, "c0": C0}},
            "fluid": [{"phase": "water", "min": [0.04, 0.0], "max": [0.14, 0.1], "velocity": [U + DU, 0.0]},
                      {"phase": "water", "min": [0.14, 0.0], "max": [0.24, 0.1], "velocity": [U - DU, 0.0]}],
            "output": {"gauge_interval": end / 5, "snapshot_interval": end / 5},
            "stability": {"check_every": CE}}


def run_args(scene, out, *more) -> list[str]:
    return ["run", str(scene), "--device", "cpu", "--out", str(out), "--no-progress", *more]


def snaps(run) -> list:
    return sorted((run / "particles").glob("snap_*.h5"))


def deviation(ref_dir, run) -> dict:
    """Largest deviation of `run` from `ref_dir` over every snapshot, relative to the field's largest magnitude."""
    dev: dict = {}
    for sa, sb in zip(snaps(ref_dir), snaps(run), strict=True):
        fa, aa = snapshot_by_id(sa)
        fb, ab = snapshot_by_id(sb)
        assert aa["time"] == ab["time"] and np.array_equal(fa["id"], fb["id"])
        for k in ("position", "velocity", "density", "pressure"):
            dev[k] = max(dev.get(k, 0.0), float(np.max(np.abs(fb[k] - fa[k])) / max(np.max(np.abs(fa[k])), 1e-30)))
    return dev


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("crossing")
    d = crossing()
    scene = write_scene(d, base / "crossing.toml")
    s = solver_for(d)
    ini = initial_of(s)
    ref = s.run(base / "serial", progress=False)  # the serial solver
    out = {0: (base / "serial", ref)}
    for n in (1, 2, 3):  # 1 rank: the decomposition's own reference (same (cell, id) order, bit for bit)
        r = mpirun(n, run_args(scene, base / f"n{n}"), UNIFORM)
        assert r.returncode == 0, r.stdout + r.stderr
        out[n] = (base / f"n{n}", run_json(base / f"n{n}"))
    return d, s, ini, out


@pytest.mark.parametrize("n", [2, 3])
def test_fast_slab_crossing(runs, n):
    d, s, ini, out = runs
    ref_dir, ref = out[1]
    run, info = out[n]
    assert out[0][1]["status"] == "completed" and out[0][1]["steps"] == ref["steps"]
    assert info["status"] == "completed" and info["ranks"] == n
    assert info["particles"] == ref["particles"]
    assert info["mass_final"] == ref["mass_final"]
    assert_scene_mass(info, s.scene)
    assert info["steps"] == ref["steps"]
    cuts = np.asarray(info["decomposition"]["cuts_final"])
    first, _ = snapshot_by_id(snaps(run)[0])
    last, a = snapshot_by_id(snaps(run)[-1])
    assert_healthy(last, s.model.table, s.scene.stability.density_band, ini, None, info, f"{n} ranks")
    assert np.array_equal(first["id"], last["id"]) and len(np.unique(last["id"])) == len(last["id"]) == 200
    assert np.all(np.searchsorted(cuts, first["position"][:, 0], side="right") == 0)
    assert np.all(np.searchsorted(cuts, last["position"][:, 0], side="right") == n - 1)  # every face crossed
    dev, dev_serial = deviation(ref_dir, run), deviation(out[0][0], run)
    step = (U + DU) * info["simulated_time"] / info["steps"]
    print(f"\ncrossing, {n} ranks: {info['steps']} steps, u dt = {step / s.scene.h:.3f} h per step, skin warnings "
          f"{info['decomposition']['skin_warnings']}, cuts {cuts.round(3).tolist()}; max relative deviation from "
          f"1 rank {dev}; from the serial solver {dev_serial}")
    assert step <= 0.25 * s.scene.h  # within the halo skin
    assert all(v == 0.0 for v in dev.values()), dev  # the 1-rank decomposition's order: bit for bit
    # the serial solver sums neighbours in another order (its own cell sort): float32 rounding only, measured
    # (session 17) 2.9e-7 in positions, 7.3e-7 in velocities, 3.3e-7 in densities (pressure, a small difference of
    # large densities, 3.3e-5: not compared)
    for k in ("position", "velocity", "density"):
        assert dev_serial[k] <= TOL_SERIAL, (k, dev_serial[k])
    assert abs(last["velocity"][:, 0].mean() - U) <= 1e-4 * U  # momentum: the mean speed stays U
    assert np.ptp(last["density"]) > 1.0  # the collision did compress the block (kg/m^3)


# --------------------------------------------------------------------------------------------- MPI faults
PID = 150  # x-major lattice ids: 150 lies in the right half of the block, on rank 1 with balanced slabs


@pytest.fixture(scope="module")
def nan_run(tmp_path_factory):
    """2 ranks (balanced slabs: the block is split between them), NaN planted in particle 150 (rank 1) at step
    CE = 10, the first check of the scene (stability.check_every = 10)."""
    base = tmp_path_factory.mktemp("mpi_nan")
    scene = write_scene(crossing(), base / "crossing.toml")
    r = mpirun(2, run_args(scene, base / "faulty"), {"SCOURHPC_FAULT": f"nan:{CE}:{PID}"})
    return scene, base, r


def test_mpi_nan_exit_code_and_diagnostic(nan_run):
    scene, base, r = nan_run
    info = run_json(base / "faulty")
    assert r.returncode == 3, (r.returncode, r.stderr[-2000:])
    assert info["status"] == "unstable"
    d = info["diagnostic"]
    assert d["check"] == "non_finite"
    ids = [w["id"] for w in d["worst"]]
    assert ids[0] == PID and d["worst"][0]["rank"] == 1, d["worst"]


def test_mpi_nan_caught_within_check_every(nan_run):
    scene, base, r = nan_run
    d = run_json(base / "faulty")["diagnostic"]
    print(f"\nMPI NaN at step {CE}: caught at step {d['step']} (scene stability.check_every = {CE})")
    assert CE <= d["step"] < 2 * CE, d["step"]


def test_mpi_nan_leaves_last_good_snapshot(nan_run):
    scene, base, r = nan_run
    d = run_json(base / "faulty")["diagnostic"]
    snap = d.get("last_good_snapshot")
    assert snap and latest_snapshot(base / "faulty") == snap, (snap, d.get("last_good"))


def test_mpi_nan_resume_completes(nan_run):
    scene, base, r = nan_run
    r2 = mpirun(2, run_args(scene, base / "resumed", "--resume", str(base / "faulty")))
    assert r2.returncode == 0, r2.stderr[-3000:]
    info = run_json(base / "resumed")
    assert info["status"] == "completed"
    f0, a0 = snapshot_by_id(snaps(base / "resumed")[0])
    fl, _ = snapshot_by_id(snaps(base / "resumed")[-1])
    good = run_json(base / "faulty")["diagnostic"].get("last_good_snapshot")
    if good:  # the resumed run starts from the last good state (its absence is test_mpi_nan_leaves_last_good_snapshot)
        fg, ag = snapshot_by_id(good)
        assert a0["time"] == ag["time"] and np.array_equal(f0["position"], fg["position"])
    assert_finite(f0, "resumed start")
    assert_finite(fl, "resumed end")
    assert np.array_equal(f0["id"], fl["id"]) and len(fl["id"]) == 200
    print(f"\nMPI NaN: resumed from t = {a0['time']:.5f} s (step {a0['step']}) to {info['simulated_time']:.5f} s")


def test_mpi_nan_between_checks(tmp_path):
    """A NaN planted between two checks (step CE + 3): like the serial monitor, non_finite within CE steps."""
    scene = write_scene(crossing(end=0.004), tmp_path / "crossing.toml")
    r = mpirun(2, run_args(scene, tmp_path / "faulty"), {"SCOURHPC_FAULT": f"nan:{CE + 3}:{PID}"})
    info = run_json(tmp_path / "faulty")
    d = info.get("diagnostic") or {}
    print(f"\nMPI NaN at step {CE + 3}: exit {r.returncode}, status {info['status']}, {d.get('check')} at "
          f"{d.get('step')}: {info.get('error', d.get('message'))}")
    assert r.returncode == 3 and info["status"] == "unstable", (r.returncode, info.get("error"))
    assert d["check"] == "non_finite" and CE + 3 <= d["step"] < 2 * CE + 3
    assert PID in [w["id"] for w in d["worst"]]


def test_mpi_raising_rank_then_resume(tmp_path):
    """Rank 1 raises at step 15 (SCOURHPC_FAULT_RANK, tests/test_parallel.py): the job stops with exit 1 and
    run.json "failed" naming the rank; `run --resume <run dir>` continues from the newest snapshot (all finite,
    written before the failure) and completes with all 200 particles."""
    scene = write_scene(crossing(), tmp_path / "crossing.toml")
    r = mpirun(2, run_args(scene, tmp_path / "failed"), {"SCOURHPC_FAULT_RANK": "1", "SCOURHPC_FAULT_STEP": "15"},
               timeout=90)
    info = run_json(tmp_path / "failed")
    assert r.returncode == 1, r.stderr[-2000:]
    assert info["status"] == "failed" and info["failed_rank"] == 1 and "fault injected" in info["error"]
    snap = latest_snapshot(tmp_path / "failed")
    f, a = snapshot_by_id(snap)
    assert_finite(f, "snapshot before the failure")
    assert a["step"] <= 15
    r2 = mpirun(2, run_args(scene, tmp_path / "resumed", "--resume", str(tmp_path / "failed")))
    assert r2.returncode == 0, r2.stderr[-3000:]
    info2 = json.loads((tmp_path / "resumed" / "run.json").read_text())
    assert info2["status"] == "completed"
    fl, _ = snapshot_by_id(snaps(tmp_path / "resumed")[-1])
    assert_finite(fl, "resumed end")
    assert np.array_equal(fl["id"], f["id"]) and len(fl["id"]) == 200


# ------------------------------------------------------------------------------ domain guards under MPI
# the serial monitor's domain checks, made collective (scourhpc/parallel/monitor.py)
def test_mpi_closed_side_is_a_failure(tmp_path):
    """In a domain only 0.2 m tall the collision's spray leaves through the closed y sides: the serial monitor
    stops the run (left_domain, exit 3); the same run on 2 ranks must too, at the same check, naming the same
    particles (measured: step 210, 4 particles, on rank 1 with 2 ranks), leaving the last good snapshot."""
    d = crossing()
    d["domain"] = {"min": [0.0, -0.05], "max": [1.0, 0.15]}
    serial = solver_for(d).run(tmp_path / "serial", progress=False)
    assert serial["status"] == "unstable" and serial["diagnostic"]["check"] == "left_domain"
    scene = write_scene(d, tmp_path / "closed.toml")
    r = mpirun(2, run_args(scene, tmp_path / "n2"), UNIFORM)
    info = run_json(tmp_path / "n2")
    fl, _ = snapshot_by_id(latest_snapshot(tmp_path / "n2"))
    y = fl["position"][:, 1]
    print(f"\nclosed side: serial left_domain at step {serial['diagnostic']['step']}; 2 ranks: exit {r.returncode}, "
          f"status {info['status']}, {(info.get('diagnostic') or {}).get('check')}; particles outside at the end "
          f"{int(np.sum((y < -0.05) | (y > 0.15)))}")
    assert r.returncode == 3 and info["status"] == "unstable", (r.returncode, info["status"])
    dg, ds = info["diagnostic"], serial["diagnostic"]
    assert dg["check"] == "left_domain" and dg["step"] == ds["step"] and dg["message"] == ds["message"]
    # the same particles named as by the serial monitor (ties in speed may come in another order), beyond a
    # closed y side, each with the rank that owns it
    assert sorted(w["id"] for w in dg["worst"]) == sorted(w["id"] for w in ds["worst"])
    assert all(not -0.05 <= w["position"][1] <= 0.15 and w["rank"] in (0, 1) for w in dg["worst"])
    assert dg["last_good_snapshot"] and dg["last_good"]["step"] < dg["step"]


def test_mpi_open_side_outflow(tmp_path):
    """The block runs out through an open x+ side at x = 0.8 m: removed and counted on 2 ranks as in serial
    (the same particles, measured: 76 of 200), the rest conserved exactly."""
    d = crossing()
    d["domain"]["max"][0] = 0.8
    d["domain"]["open"] = ["x+"]
    s = solver_for(d)
    ini = initial_of(s)
    serial = s.run(tmp_path / "serial", progress=False)
    assert serial["status"] == "completed" and serial["outflow"].get("water", 0) > 0
    scene = write_scene(d, tmp_path / "open.toml")
    r = mpirun(2, run_args(scene, tmp_path / "n2"), UNIFORM)
    info = run_json(tmp_path / "n2")
    assert r.returncode == 0, r.stderr[-3000:]
    fl, _ = snapshot_by_id(latest_snapshot(tmp_path / "n2"))
    print(f"\nopen side: serial outflow {serial['outflow']}; 2 ranks {info.get('outflow')}, {len(fl['id'])} particles "
          f"left in the domain, largest x {fl['position'][:, 0].max():.3f} m")
    assert info.get("outflow") == serial["outflow"] and info["outflow_mass"] == serial["outflow_mass"]
    assert np.array_equal(fl["id"], np.sort(s.state.host()["id"]))  # the same particles removed
    assert np.all(fl["position"][:, 0] <= 0.8)
    assert_healthy(fl, s.model.table, s.scene.stability.density_band, ini, info.get("outflow"), info, "MPI outflow")

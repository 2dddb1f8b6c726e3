"""Shared helpers of the stability suite (issue 7): scene dicts, runs, the checks every case asserts, and the
fault-injection / resume round trip through the real CLI.

Every case asserts, on its final state (and on the resumed run of its fault variant):
  * every float field finite (position, velocity, density, pressure, and the sediment fields when present);
  * moving particles' densities within the scene's band |rho / rho0 - 1| <= stability.density_band;
  * mass exact per phase: the particle count of each phase equals the initial one minus the counted outflow,
    the particle ids are exactly the initial ones minus the removed ones (none lost, none duplicated), and
    run.json's masses agree (bit for bit where nothing left the domain).
"""

from __future__ import annotations

import contextlib
import copy
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import tomli_w

from scourhpc.io import latest_snapshot, read_snapshot
from scourhpc.scene import apply_overrides, load_scene_dict, validate

ROOT = Path(__file__).resolve().parents[2]
FLOAT_FIELDS = ("position", "velocity", "density", "pressure", "concentration", "wall_mirror")


# ------------------------------------------------------------------------------------------------ scenes
def scene_dict(name: str, sets: list[str] | tuple[str, ...] = ()) -> dict:
    """Raw TOML dict of a built-in case with `a.b=v` overrides applied (a new dict)."""
    return apply_overrides(load_scene_dict(name), list(sets))


def write_scene(d: dict, path: Path) -> Path:
    validate(copy.deepcopy(d))  # fail here, with the scene's own message, rather than in a run
    path.write_text(tomli_w.dumps(d))
    return path


@contextlib.contextmanager
def env(**kw: str | None):
    """Temporarily set (or, with None, unset) environment variables; the solver reads SCOURHPC_FAULT at init."""
    old = {k: os.environ.get(k) for k in kw}
    try:
        for k, v in kw.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def solver_for(d: dict, particles=None):
    from scourhpc.solver import Solver

    with env(SCOURHPC_FAULT=None):
        return Solver(validate(copy.deepcopy(d)), "cpu", particles=particles)


def run_json(run_dir: Path) -> dict:
    return json.loads((Path(run_dir) / "run.json").read_text())


# ------------------------------------------------------------------------------------------------ checks
def initial_of(solver) -> dict:
    """What the checks compare against: ids and phase counts of the solver's initial particles, and the mass of
    each phase the scene's fluid blocks hold (rho0 x volume, references.block_mass; None where not exact)."""
    from references import block_mass

    p = solver.particles
    names = solver.model.table.names
    counts = {n: int(np.sum(p.phase == k)) for k, n in enumerate(names)}
    return {"ids": np.sort(p.id.astype(np.int64)), "counts": counts, "names": names,
            "mass": block_mass(solver.scene)}


def assert_finite(fields: dict, where: str = "") -> None:
    for k in FLOAT_FIELDS:
        if k in fields:
            bad = ~np.isfinite(np.asarray(fields[k], np.float64))
            assert not bad.any(), f"{where}: {int(bad.any(axis=-1).sum() if bad.ndim > 1 else bad.sum())} " \
                                  f"non-finite value(s) in {k}"


def density_deviation(fields: dict, table) -> float:
    """Largest |rho / rho0 - 1| over moving (non-wall) particles."""
    ph = fields["phase"]
    mob = table.mobile[ph] > 0
    if not mob.any():
        return 0.0
    return float(np.max(np.abs(fields["density"][mob] / table.rho0[ph[mob]] - 1.0)))


def assert_healthy(fields: dict, table, band: float, initial: dict, outflow: dict | None = None,
                   info: dict | None = None, where: str = "") -> dict:
    """The three checks of every case (module docstring); returns the measured numbers."""
    assert_finite(fields, where)
    dev = density_deviation(fields, table)
    assert dev <= band, f"{where}: density departs from rho0 by {dev:.4f} (band {band})"
    outflow = outflow or {}
    names = initial["names"]
    ids = np.sort(fields["id"].astype(np.int64))
    assert len(np.unique(ids)) == len(ids), f"{where}: duplicated particle ids"
    assert np.all(np.isin(ids, initial["ids"])), f"{where}: particle ids that were not there at the start"
    for k, n in enumerate(names):
        have = int(np.sum(fields["phase"] == k))
        assert have + int(outflow.get(n, 0)) == initial["counts"][n], \
            f"{where}: phase {n}: {have} particles + {outflow.get(n, 0)} counted outflow != {initial['counts'][n]}"
    assert len(ids) + sum(int(v) for v in outflow.values()) == len(initial["ids"])
    if info is not None:
        # the mass that is there plus the mass counted out is the mass the scene declares (where its blocks give it
        # exactly); the run's own mass_initial stands in only for the bookkeeping of what left
        m0, m1, om = info["mass_initial"], info["mass_final"], info.get("outflow_mass") or {}
        for n, ref in initial.get("mass", {}).items():
            if ref is not None:
                got = m1[n] + om.get(n, 0.0)
                assert abs(got - ref) <= 1e-12 * ref, f"{where}: mass of {n}: {got!r} kg, the scene holds {ref!r}"
            if outflow.get(n):
                assert abs(m1[n] + om[n] - m0[n]) <= 1e-12 * m0[n], (n, m0[n], m1[n], om[n])
    return {"density_deviation": dev}


# ------------------------------------------------------------------------------------------- runs
def cli(args: list[str], fault: str | None = None, extra_env: dict | None = None) -> int:
    """`scourhpc ...` in this process (compiled kernels are reused); SCOURHPC_FAULT set only for the call."""
    from scourhpc.cli import main

    with env(SCOURHPC_FAULT=fault, **(extra_env or {})):
        return main(list(args))


def cli_run(scene: Path | str, out: Path, *more: str, fault: str | None = None) -> int:
    return cli(["run", str(scene), "--device", "cpu", "--out", str(out), "--no-progress", *more], fault=fault)


def cli_subprocess(args: list[str], fault: str | None = None, timeout: float = 120) -> subprocess.CompletedProcess:
    e = {k: v for k, v in os.environ.items() if not k.startswith("SCOURHPC_")}
    e.update(PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""), PYTHONUNBUFFERED="1")
    if fault:
        e["SCOURHPC_FAULT"] = fault
    return subprocess.run([sys.executable, "-m", "scourhpc", *args], capture_output=True, text=True, cwd=ROOT, env=e,
                          timeout=timeout)


def snapshot_by_id(path) -> tuple[dict, dict]:
    f, a = read_snapshot(path)
    order = np.argsort(f["id"], kind="stable")
    return {k: v[order] for k, v in f.items()}, a


def fault_round_trip(scene_path: Path, tmp: Path, pid: int, step: int, check_every: int, table, band: float,
                     resume_from: Path | None = None, end_time: float | None = None) -> dict:
    """Run the scene through the CLI with SCOURHPC_FAULT=nan:STEP:PID and check what the issue asks:

    exit code 3; run.json status "unstable" with check "non_finite" caught within check_every steps of the
    injection, naming particle PID; the last good snapshot is finite, is the newest snapshot of the run
    directory, holds the state of the last passed check; `run --resume <run dir>` starts from it and completes
    with the case's own checks (finite, density band, exact mass). `resume_from` starts the faulty run itself
    from a snapshot (cases whose particles no scene file can express). Returns the measured numbers."""
    bad, good = tmp / "faulty", tmp / "resumed"
    more = ["--end-time", repr(end_time)] if end_time else []
    first = ["--resume", str(resume_from)] if resume_from else []
    rc = cli_run(scene_path, bad, *more, *first, fault=f"nan:{step}:{pid}")
    info = run_json(bad)
    assert rc == 3, (rc, info.get("status"), info.get("diagnostic"))
    assert info["status"] == "unstable"
    d = info["diagnostic"]
    assert d["check"] == "non_finite", d
    assert step <= d["step"] < step + check_every, (step, d["step"], check_every)
    ids = [w["id"] for w in d["worst"]]
    assert pid in ids, (pid, ids)
    assert ids[0] == pid, (pid, ids)
    snap = d["last_good_snapshot"]
    assert snap and Path(snap).is_file(), d
    assert latest_snapshot(bad) == snap  # `--resume <run dir>` picks it
    f, a = snapshot_by_id(snap)
    assert_finite(f, "last good snapshot")
    assert a["step"] == d["last_good"]["step"] < d["step"] and a["step"] % check_every == 0, (a["step"], d)
    assert a["time"] == d["last_good"]["time"]
    assert pid in f["id"]
    rc = cli_run(scene_path, good, *more, "--resume", str(bad))
    info2 = run_json(good)
    assert rc == 0, (rc, info2.get("status"), info2.get("diagnostic"))
    assert info2["status"] == "completed"
    want_end = end_time or info["end_time"]
    assert abs(info2["simulated_time"] - want_end) <= 1e-9 * max(1.0, want_end)
    f0, a0 = snapshot_by_id(sorted((good / "particles").glob("snap_*.h5"))[0])
    assert a0["time"] == a["time"], "the resumed run does not start at the last good state"
    assert np.array_equal(f0["position"], f["position"]) and np.array_equal(f0["id"], f["id"])
    fl, _ = read_snapshot(latest_snapshot(good))
    names = list(table.names)
    start = {"ids": np.sort(f["id"].astype(np.int64)), "names": names,
             "counts": {n: int(np.sum(f["phase"] == k)) for k, n in enumerate(names)}}
    assert_healthy(fl, table, band, start, info2.get("outflow"), info2, where="resumed run")
    return {"caught_at": d["step"], "last_good": a["step"], "worst": ids[:3]}


def sample_at_checks(solver, fn) -> list:
    """Call fn(solver, diagnostics) after every monitor check of solver.run (every stability.check_every
    steps and at the end); returns the list the results are appended to."""
    out: list = []
    orig = solver.check_stable

    def wrapped(*a, **k):
        r = orig(*a, **k)
        out.append(fn(solver, r))
        return r

    solver.check_stable = wrapped
    return out


def unaligned_fault(d: dict, tmp: Path, pid: int, step: int, check_every: int, end_time: float) -> dict:
    """The monitor's latency: a NaN planted between two checks (step = k * check_every + 3) must be reported
    as non_finite, naming the particle, within check_every steps (nothing else may mask it)."""
    from scourhpc.solver import Solver

    assert step % check_every != 0
    dd = copy.deepcopy(d)
    dd["scene"]["end_time"] = end_time
    with env(SCOURHPC_FAULT=f"nan:{step}:{pid}"):
        s = Solver(validate(dd), "cpu")
    info = s.run(tmp / "unaligned", progress=False)
    assert info["status"] == "unstable", info["status"]
    dg = info["diagnostic"]
    msg = f"{dg['check']} at step {dg['step']} ({dg['message']}), worst ids {[w['id'] for w in dg['worst']]}"
    assert dg["check"] == "non_finite", msg
    assert step <= dg["step"] < step + check_every, msg
    assert pid in [w["id"] for w in dg["worst"]], msg
    return dg


# ------------------------------------------------------------------------------------------------- MPI
def mpiexec() -> str | None:
    import shutil

    cand = Path(sys.executable).parent / "mpiexec"
    return str(cand) if cand.exists() else shutil.which("mpiexec")


def mpi_ready() -> bool:
    try:
        import mpi4py  # noqa: F401
    except ImportError:
        return False
    return mpiexec() is not None


def mpirun(n: int, args: list[str], env_extra: dict | None = None, timeout: float = 120) -> subprocess.CompletedProcess:
    """`mpiexec -n N python -m scourhpc ...` (as tests/test_parallel.py launches it), SCOURHPC_* from env_extra only."""
    e = {k: v for k, v in os.environ.items() if not k.startswith("SCOURHPC_")}
    e.update(PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""), PYTHONUNBUFFERED="1")
    e.update(env_extra or {})
    return subprocess.run([mpiexec(), "-n", str(n), sys.executable, "-m", "scourhpc", *args], capture_output=True,
                          text=True, cwd=ROOT, env=e, timeout=timeout)

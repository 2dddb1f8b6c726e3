"""MPI slab decomposition (issue 5): `mpiexec -n K python -m scourhpc run ...` as subprocesses, compared with
the 1-rank run particle by particle (matched by id). Plus host-side unit tests of the slab geometry."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from scourhpc.io import read_snapshot
from scourhpc.parallel import decomp

ROOT = Path(__file__).resolve().parents[1]
# ~200 steps of dambreak2d at its default dx (dt ~ 6e-5 s); one snapshot mid-run and one at the end
DAMBREAK = ["dambreak2d", "--end-time", "0.012", "--set", "output.snapshot_interval=0.006",
            "--set", "output.gauge_interval=0.001"]
# ~100 steps with artificial viscosity: the rates pass alone, the one plan whose automatic halo mode is the exchange
# (a laminar plan always has the wall-velocity pass, walls or not, which only deep halos serve)
ARTIFICIAL = ["dambreak2d", "--end-time", "0.006", "--set", "output.snapshot_interval=0.003",
              "--set", "physics.viscosity=\"artificial\""]


def _mpiexec() -> str | None:
    cand = Path(sys.executable).parent / "mpiexec"
    if cand.exists():
        return str(cand)
    return shutil.which("mpiexec")


def _mpi_ready() -> bool:
    try:
        import mpi4py  # noqa: F401
    except ImportError:
        return False
    return _mpiexec() is not None


mpi = pytest.mark.skipif(not _mpi_ready(), reason="needs mpi4py and an mpiexec (pip install mpich)")


def mpirun(n: int, out: Path, scene_args: list[str], env: dict[str, str] | None = None,
           timeout: float = 150) -> subprocess.CompletedProcess:
    e = {k: v for k, v in os.environ.items() if not k.startswith("SCOURHPC_")}
    e.update(PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""), PYTHONUNBUFFERED="1")
    e.update(env or {})
    cmd = [_mpiexec(), "-n", str(n), sys.executable, "-m", "scourhpc", "run", *scene_args, "--device", "cpu",
           "--out", str(out), "--no-progress"]
    return subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, env=e, timeout=timeout)


def snapshots(run: Path) -> list[Path]:
    return sorted((run / "particles").glob("snap_*.h5"))


def by_id(path: Path) -> tuple[dict[str, np.ndarray], dict]:
    f, a = read_snapshot(path)
    order = np.argsort(f["id"])
    return {k: v[order] for k, v in f.items()}, a


def rel_dev(a: np.ndarray, ref: np.ndarray) -> float:
    return float(np.max(np.abs(a - ref)) / max(float(np.max(np.abs(ref))), 1e-30)) if ref.size else 0.0


def compare_runs(ref: Path, other: Path, skip: str | None = None) -> dict[str, float]:
    """Largest relative deviations of `other` from `ref` over every snapshot and gauges.nc; also checks that
    every snapshot holds the same particles (ids, phases) at the same times. `skip`: a snapshot of `other` off
    the timetable (an interrupt's)."""
    import xarray as xr

    sr, so = snapshots(ref), [s for s in snapshots(other) if skip is None or s.name != Path(skip).name]
    assert len(sr) == len(so) >= 2, (sr, so)
    dev: dict[str, float] = {}
    for a, b in zip(sr, so):
        fa, aa = by_id(a)
        fb, ab = by_id(b)
        assert aa["step"] == ab["step"] and aa["time"] == ab["time"]
        assert np.array_equal(fa["id"], fb["id"]), "particle ids differ (lost or duplicated particles)"
        assert np.array_equal(fa["phase"], fb["phase"])
        for k in ("position", "velocity", "density", "pressure"):
            dev[k] = max(dev.get(k, 0.0), rel_dev(fb[k], fa[k]))
    with xr.open_dataset(ref / "gauges.nc") as ga, xr.open_dataset(other / "gauges.nc") as gb:
        assert np.array_equal(ga["time"].values, gb["time"].values)
        for v in ga.data_vars:
            x, y = ga[v].values, gb[v].values
            assert np.array_equal(np.isnan(x), np.isnan(y)), v
            ok = ~np.isnan(x)
            dev["gauges:" + v] = rel_dev(y[ok], x[ok])
    return dev


def run_json(run: Path) -> dict:
    return json.loads((run / "run.json").read_text())


def assert_identical(dev: dict[str, float], what: str = "") -> None:
    """N ranks against 1: the same particles in the same (cell, id) order sum their neighbours in the same order,
    so every snapshot field and gauge is bit for bit the 1-rank one."""
    assert all(v == 0.0 for v in dev.values()), (what, {k: v for k, v in dev.items() if v})


# ----------------------------------------------------------------------------------------- unit tests
def test_owners_and_quantile_cuts():
    x = np.r_[np.zeros(10), np.linspace(1.0, 2.0, 30)]
    cuts = decomp.quantile_cuts(x, 4)
    counts = np.bincount(decomp.owners(x, cuts), minlength=4)
    assert counts.sum() == 40 and counts.min() >= 10 and counts.max() <= 11  # ten identical x cannot be split
    assert np.all(np.diff(cuts) >= 0)
    # a particle exactly on a cut belongs to the upper slab, as in the device kernel
    assert decomp.owners(np.array([0.5, 0.49]), np.array([0.5])).tolist() == [1, 0]


def test_histogram_cuts_balance_and_partners():
    rng = np.random.default_rng(1)
    x = np.r_[rng.uniform(0.0, 0.1, 3000), rng.uniform(0.1, 1.0, 1000)]  # skewed
    edges = np.linspace(0.0, 1.0, 2001)
    hist = np.histogram(x, edges)[0].astype(float)
    cuts = decomp.histogram_cuts(edges, hist, 3)
    assert decomp.imbalance(np.bincount(decomp.owners(x, cuts), minlength=3)) < 0.02
    assert decomp.imbalance([1, 1, 4]) == pytest.approx(1.0)
    # thin slabs: a partner two slabs away is still within the halo width; periodic seams connect the ends
    c = np.array([0.3, 0.32, 0.7])
    assert decomp.halo_partners(c, 0, 0.05, 0.0, (0.0, 1.0)) == [1, 2]
    assert decomp.halo_partners(c, 3, 0.05, 0.0, (0.0, 1.0)) == [2]
    assert decomp.halo_partners(c, 3, 0.05, 1.0, (0.0, 1.0)) == [0, 2]
    # periodic end slabs are finite, so a particle mid-slab is far from them over every image
    lo, hi = decomp.slab_extent(c, 0, 1.0, 0.0)
    assert (lo, hi) == (0.0, 0.3) and decomp.slab_extent(c, 3, 1.0, 0.0) == (0.7, 1.0)
    assert decomp.slab_extent(c, 0, 0.0, 0.0)[0] == -decomp.BIG


def test_slab_subset_keeps_every_particle_field():
    """Each rank keeps its slab of the built particles with all their fields (a dropped field, e.g. the wall
    mirrors, would change the physics of every rank count alike, so the N-vs-1 comparisons cannot see it)."""
    import dataclasses

    from scourhpc.build import build_particles
    from scourhpc.parallel.state import subset
    from scourhpc.phases import build_table
    from scourhpc.scene import load_scene

    scene = load_scene("dambreak2d")
    p = build_particles(scene, build_table(scene))
    mask = p.position[:, 0] > 0.25
    q = subset(p, mask)
    assert q.n == int(mask.sum()) > 0
    for f in dataclasses.fields(p):
        a = getattr(p, f.name)
        if isinstance(a, np.ndarray):
            assert np.array_equal(getattr(q, f.name), a[mask]), f.name


# ------------------------------------------------------------------------------------------- MPI runs
@pytest.fixture(scope="module")
def dambreak_runs(tmp_path_factory) -> dict[int, Path]:
    if not _mpi_ready():
        pytest.skip("needs mpi4py and an mpiexec")
    base = tmp_path_factory.mktemp("dambreak")
    runs: dict = {}
    for n in (1, 2, 3):
        out = base / f"n{n}"
        r = mpirun(n, out, DAMBREAK)
        assert r.returncode == 0, r.stdout + r.stderr
        runs[n] = out
    return runs


@pytest.fixture(scope="module")
def artificial_runs(tmp_path_factory) -> dict:
    """ARTIFICIAL on 1 rank, and on 3 ranks with deep halos forced where the plan's own mode is the exchange: deep
    halos serve any plan (dambreak_runs' plans are deep already, so 3 deep ranks need this one)."""
    if not _mpi_ready():
        pytest.skip("needs mpi4py and an mpiexec")
    base = tmp_path_factory.mktemp("artificial")
    runs: dict = {}
    for key, n, env in ((1, 1, None), ("3deep", 3, {"SCOURHPC_HALO_MODE": "deep"})):
        r = mpirun(n, base / f"n{key}", ARTIFICIAL, env)
        assert r.returncode == 0, r.stdout + r.stderr
        runs[key] = base / f"n{key}"
    return runs


@mpi
@pytest.mark.mpi
@pytest.mark.parametrize("n", [2, 3, "3deep"])
def test_dambreak_matches_one_rank(dambreak_runs, artificial_runs, n):
    """dambreak2d on 2 and 3 ranks (laminar: deep halos, 3 passes), and with artificial viscosity on 3 ranks with
    deep halos forced (its own mode is the exchange), each bit for bit its 1-rank run."""
    from references import assert_scene_mass

    from scourhpc.scene import load_scene

    deep3 = n == "3deep"
    ref, run = (artificial_runs[1], artificial_runs[n]) if deep3 else (dambreak_runs[1], dambreak_runs[n])
    n = 3 if deep3 else n
    i1, i = run_json(ref), run_json(run)
    assert i["status"] == "completed" and i["ranks"] == n and len(i["devices"]) == n
    assert i["steps"] == i1["steps"] >= (90 if deep3 else 190)
    assert i["particles"] == i1["particles"]
    assert i["mass_final"] == i1["mass_final"]
    assert_scene_mass(i, load_scene("dambreak2d"))
    dev = compare_runs(ref, run)
    print(f"\n{n} ranks vs 1{' (deep halos forced)' if deep3 else ''}: max relative deviation {dev}")
    assert_identical(dev)
    d = i["decomposition"]
    assert d["axis"] == "x" and len(d["cuts_final"]) == n - 1
    assert d["halo_mode"] == "deep" and d["halo_depth"] == (1 if deep3 else 3), d  # the rates pass alone / + 2
    # 2h per chained pass + skin, plus (wall-velocity pass) the largest wall-mirror offset along x: the back
    # wall's mirror points lie up to ~2.5 dx inside the fluid; the artificial plan reads no mirror point
    reach = d["halo_mirror_reach"]
    assert reach == 0.0 if deep3 else reach > 1.5 * i["dx"]
    assert d["halo_width"] == pytest.approx((2.0 * d["halo_depth"] + 0.25) * i["h"] + reach)
    assert sum(d["particles_per_rank_final"]) == sum(i["particles"].values())
    assert all(h > 0 for h in d["halo_particles_per_rank"])
    for k in ("halo_pack", "halo_transfer", "halo_unpack", "migrate", "rates", "neighbours", *(() if deep3 else
                                                                                                   ("stress",))):
        assert i["time_per_pass"][k] > 0, k


@mpi
@pytest.mark.mpi
def test_overlap_is_bit_identical(dambreak_runs, tmp_path):
    """SCOURHPC_HALO_OVERLAP=on (2 ranks, deep halos: the wall-velocity, stress and rates chain): the corrector's
    refresh travels while the evaluation runs, the band near the slab faces is redone on the arrived halos, and
    every snapshot and gauge is bit for bit that of the run without overlap (and of 1 rank)."""
    out = tmp_path / "overlap"
    r = mpirun(2, out, DAMBREAK, {"SCOURHPC_HALO_OVERLAP": "on"})
    assert r.returncode == 0, r.stdout + r.stderr
    i = run_json(out)
    assert i["decomposition"]["halo_overlap"] == "on" and run_json(dambreak_runs[2])["decomposition"]["halo_overlap"] \
        .startswith("off")
    dev_off, dev_1 = compare_runs(dambreak_runs[2], out), compare_runs(dambreak_runs[1], out)
    ranks = i["ranks_detail"]
    print(f"\noverlap, 2 ranks: deviation from no overlap {dev_off}; band redone / sub-problem / owned / halo per "
          f"rank {[(r['mean_band'], r['mean_band_subproblem'], r['n_own'], round(r['mean_halo'])) for r in ranks]}")
    assert_identical(dev_off, "overlap vs none")
    assert_identical(dev_1, "overlap vs 1 rank")
    for k in ("halo_band", "band_rates", "band_stress", "halo_transfer"):
        assert i["time_per_pass"][k] > 0, k
    assert all(0 < r["mean_band"] <= r["mean_band_subproblem"] <= r["n_own"] + r["mean_halo"] + 1 for r in ranks)


@mpi
@pytest.mark.mpi
def test_overlap_exchange_mode(artificial_runs, tmp_path):
    """The same with artificial viscosity (the rates pass alone: 2h exchange halos, a band of 2h + skin): 3 ranks
    with overlap against 1 rank and against 3 ranks with deep halos, bit for bit; the band is a part of the slab
    only."""
    r3 = mpirun(3, tmp_path / "n3", ARTIFICIAL, {"SCOURHPC_HALO_OVERLAP": "on"})
    assert r3.returncode == 0, r3.stderr
    i = run_json(tmp_path / "n3")
    assert i["decomposition"]["halo_mode"] == "exchange" and i["decomposition"]["halo_overlap"] == "on"
    assert_identical(compare_runs(artificial_runs[1], tmp_path / "n3"), "vs 1 rank")
    assert_identical(compare_runs(artificial_runs["3deep"], tmp_path / "n3"), "vs deep halos")
    mid = i["ranks_detail"][1]  # two faces, yet most of its slab is interior
    print(f"\noverlap, exchange mode, 3 ranks: middle rank redoes {mid['mean_band']:.0f} of {mid['n_own']} + "
          f"{mid['mean_halo']:.0f} halo particles (sub-problem {mid['mean_band_subproblem']:.0f})")
    assert mid["mean_band"] < 0.75 * (mid["n_own"] + mid["mean_halo"])


def _sill_scene(tmp_path: Path, end: float, snapshots: float, physics: dict | None = None) -> Path:
    """dambreak2d (dx = 0.005) flowing at 0.6 m/s over a sill at x = 0.22-0.28 m, written to sill.toml."""
    import tomli_w

    from scourhpc.scene import load_scene_dict

    d = load_scene_dict("dambreak2d")
    d["scene"].update(dx=0.005, end_time=end)
    u = [0.6, 0.0]
    d["fluid"] = [{"phase": "water", "min": [0.0, 0.0], "max": [0.22, 0.07], "velocity": u},
                  {"phase": "water", "min": [0.28, 0.0], "max": [0.5, 0.07], "velocity": u},
                  {"phase": "water", "min": [0.22, 0.035], "max": [0.28, 0.07], "velocity": u}]
    d["walls"].append({"type": "box", "name": "sill", "min": [0.22, 0.0], "max": [0.28, 0.035]})
    d["output"].update(gauge_interval=0.005, snapshot_interval=snapshots)
    d.setdefault("physics", {}).update(physics or {})
    scene = tmp_path / "sill.toml"
    scene.write_text(tomli_w.dumps(d))
    return scene


@mpi
@pytest.mark.mpi
def test_overlap_face_through_an_obstacle(tmp_path):
    """A flow over a sill whose wall particles the slab face cuts (uniform slabs: the face at x = 0.25 m): the
    wall-velocity pass reads around mirror points up to 4h along x, which widens the band's sub-problem (measured:
    15.8 h deep instead of 12.5 h); overlap on 2 ranks against 1 rank, bit for bit. (With the band narrowed to
    2h + skin the pressures depart by 2e-5: the comparison does see a band too thin.)"""
    scene = _sill_scene(tmp_path, end=0.02, snapshots=0.01)
    env = {"SCOURHPC_SLAB_INIT": "uniform", "SCOURHPC_BALANCE_EVERY": "0"}
    r1 = mpirun(1, tmp_path / "n1", [str(scene)], env)
    r2 = mpirun(2, tmp_path / "n2", [str(scene)], {**env, "SCOURHPC_HALO_OVERLAP": "on"})
    assert r1.returncode == 0 and r2.returncode == 0, r1.stderr + r2.stderr
    i = run_json(tmp_path / "n2")
    assert i["decomposition"]["cuts_final"] == [0.25] and i["decomposition"]["halo_mode"] == "deep"
    widths = [[w / i["h"] for w in r["band_widths"]] for r in i["ranks_detail"]]
    print(f"\noverlap through a sill: band / sub-problem depths (h) per rank {widths}")
    assert all(b == pytest.approx(6.25) and sub > 12.5 + 1.0 for b, sub in widths)
    assert_identical(compare_runs(tmp_path / "n1", tmp_path / "n2"))


@mpi
@pytest.mark.mpi
def test_mirror_pressure_walls_match_one_rank(tmp_path):
    """Mirror-pressure walls (physics.boundary = "mdbc") read the fluid around their mirror points, like the
    wall-velocity pass: over the sill whose wall particles the slab face cuts, 2 ranks with the overlapped
    refresh and 3 ranks without it against 1 rank, bit for bit."""
    scene = _sill_scene(tmp_path, end=0.01, snapshots=0.005, physics={"boundary": "mdbc"})
    env = {"SCOURHPC_SLAB_INIT": "uniform", "SCOURHPC_BALANCE_EVERY": "0"}
    r1 = mpirun(1, tmp_path / "n1", [str(scene)], env)
    r2 = mpirun(2, tmp_path / "n2", [str(scene)], {**env, "SCOURHPC_HALO_OVERLAP": "on"})
    r3 = mpirun(3, tmp_path / "n3", [str(scene)], {**env, "SCOURHPC_HALO_OVERLAP": "off"})
    assert r1.returncode == 0 and r2.returncode == 0 and r3.returncode == 0, r1.stderr + r2.stderr + r3.stderr
    assert "mirror_boundary" in {e["name"] for e in run_json(tmp_path / "n1")["effects"]}
    for n in ("n2", "n3"):
        assert_identical(compare_runs(tmp_path / "n1", tmp_path / n), n)


@mpi
@pytest.mark.mpi
def test_shifting_matches_one_rank(tmp_path):
    """Particle shifting reads the neighbours' corrected state after the corrector: halos are refreshed there
    and made two supports deep (without the refresh the velocities differ by ~2e-3 after 100 steps)."""
    args = ["dambreak2d", "--end-time", "0.006", "--set", "output.snapshot_interval=0.003",
            "--set", "physics.shifting=true"]
    r1 = mpirun(1, tmp_path / "n1", args)
    r3 = mpirun(3, tmp_path / "n3", args)
    assert r1.returncode == 0 and r3.returncode == 0, r1.stderr + r3.stderr
    assert run_json(tmp_path / "n3")["decomposition"]["halo_depth"] >= 2
    assert_identical(compare_runs(tmp_path / "n1", tmp_path / "n3"))
    # issue 4: run.json's shifting log, reduced over the ranks (halo copies not counted), equals the 1-rank one
    l1, l3 = run_json(tmp_path / "n1")["shifting"], run_json(tmp_path / "n3")["shifting"]
    assert [e["time"] for e in l1] == [e["time"] for e in l3] and len(l1) >= 2
    for a, b in zip(l1[1:], l3[1:]):
        assert 0.0 < a["free_surface_fraction"] < 0.5 and a["max_shift"] > 0.0
        assert b["free_surface_fraction"] == pytest.approx(a["free_surface_fraction"], abs=2e-3)
        assert b["max_shift"] == pytest.approx(a["max_shift"], rel=1e-3)


@mpi
@pytest.mark.mpi
def test_parallel_run_directory_contract(dambreak_runs):
    from conftest import CHECKER as checker
    chk = subprocess.run([sys.executable, str(checker), str(dambreak_runs[3])], capture_output=True, text=True)
    assert chk.returncode == 0, chk.stdout + chk.stderr


CROSSING = """
[scene]
name = "crossing"
description = "a free block flying through two slab faces"
dim = 2
dx = 0.01
end_time = {end}
gravity = [0.0, 0.0]
[domain]
min = [0.0, -0.05]
max = [1.0, 0.15]
{periodic}
[phases.water]
kind = "liquid"
rho0 = 1000.0
viscosity = 1.0e-3
c0 = 100.0
[[fluid]]
phase = "water"
min = [0.04, 0.0]
max = [0.24, 0.1]
velocity = [40.0, 0.0]
[output]
gauge_interval = {gi}
snapshot_interval = {si}
"""


@mpi
@pytest.mark.mpi
def test_periodic_seam(tmp_path):
    """The same block through the periodic seam of a 1 m period: ranks 0 and 2 exchange halos and migrants
    across it."""
    scene = tmp_path / "seam.toml"
    scene.write_text(CROSSING.format(end=0.02, periodic='periodic = ["x"]', gi=0.002, si=0.01)
                     .replace("min = [0.04, 0.0]", "min = [0.7, 0.0]").replace("max = [0.24, 0.1]", "max = [0.9, 0.1]"))
    env = {"SCOURHPC_SLAB_INIT": "uniform", "SCOURHPC_BALANCE_EVERY": "0"}
    r1 = mpirun(1, tmp_path / "n1", [str(scene)], env)
    r3 = mpirun(3, tmp_path / "n3", [str(scene)], env)
    assert r1.returncode == 0 and r3.returncode == 0, r1.stderr + r3.stderr
    first, _ = by_id(snapshots(tmp_path / "n3")[0])
    last, _ = by_id(snapshots(tmp_path / "n3")[-1])
    assert np.all(last["position"][:, 0] < first["position"][:, 0])  # moved 0.8 m forward: all wrapped
    assert_identical(compare_runs(tmp_path / "n1", tmp_path / "n3"))
    halo = run_json(tmp_path / "n3")["decomposition"]["halo_particles_per_rank"]
    print(f"\nseam: mean halo particles per rank {halo}")
    # the ranks at the seam see it like any other face: infinite end slabs made their halos whole partner
    # slabs, over 10 times the middle rank's
    assert max(halo[0], halo[2]) < 2 * halo[1] + 20


@mpi
@pytest.mark.mpi
def test_rebalancing_evens_a_skewed_start(tmp_path, dambreak_runs):
    """Equal-width slabs put the whole water column in slab 0; rebalancing every 50 steps brings the count
    imbalance under 20 %, and moving the cuts changes no particle's state."""
    out = tmp_path / "skewed"
    r = mpirun(3, out, DAMBREAK, {"SCOURHPC_SLAB_INIT": "uniform", "SCOURHPC_BALANCE_EVERY": "50"})
    assert r.returncode == 0, r.stderr
    i = run_json(out)
    d, bal = i["decomposition"], i["balance"]
    assert d["imbalance_initial"] > 0.5, d
    assert len(bal) >= 3 and bal[0]["imbalance_before"] > 0.5
    for ev in bal:
        assert ev["count_imbalance_after"] <= 0.2, ev
        assert sum(ev["particles_after"]) == sum(ev["particles_before"]) == sum(i["particles"].values())
    assert d["imbalance_final"] <= 0.2
    print(f"\nimbalance: initial {d['imbalance_initial']:.3f}, after each rebalance "
          f"{[round(ev['count_imbalance_after'], 3) for ev in bal]}, final {d['imbalance_final']:.3f}")
    assert_identical(compare_runs(dambreak_runs[1], out))


@mpi
@pytest.mark.mpi
def test_time_weighted_rebalancing(tmp_path, dambreak_runs):
    """Cuts from measured compute time (noisy on shared CI cores, so only its bookkeeping and the unchanged
    physics are asserted here; the count-weighted test above checks the balance itself)."""
    out = tmp_path / "timed"
    r = mpirun(2, out, DAMBREAK, {"SCOURHPC_SLAB_INIT": "uniform", "SCOURHPC_BALANCE_EVERY": "60",
                                  "SCOURHPC_BALANCE_BY": "time"})
    assert r.returncode == 0, r.stderr
    bal = run_json(out)["balance"]
    assert len(bal) == 3 and all(ev["by"] == "time" and ev["imbalance_before"] >= 0 for ev in bal)
    assert bal[0]["particles_after"] != bal[0]["particles_before"]  # the skewed start did move
    assert_identical(compare_runs(dambreak_runs[1], out))


@mpi
@pytest.mark.mpi
@pytest.mark.parametrize("rank", [1, 0])
def test_rank_failure_stops_the_job(tmp_path, rank):
    out = tmp_path / "failed"
    t0 = time.monotonic()
    r = mpirun(2, out, DAMBREAK, {"SCOURHPC_FAULT_RANK": str(rank), "SCOURHPC_FAULT_STEP": "5"}, timeout=60)
    elapsed = time.monotonic() - t0
    assert r.returncode != 0
    assert elapsed < 30, elapsed
    assert "fault injected" in r.stderr
    i = run_json(out)
    assert i["status"] == "failed" and i["failed_rank"] == rank and "fault injected" in i["error"]
    assert i["steps"] <= 5


@mpi
@pytest.mark.mpi
def test_sediment_scene_matches_one_rank(tmp_path):
    """erodible_dambreak2d (coarse): halos carry the sediment fields (yielded flags, concentration, stresses)."""
    from references import assert_scene_mass

    from scourhpc.scene import load_scene

    # 0.012 s: ~70 steps since the scene's viscosity is bounded (issue 22; 0.004 s took 24)
    args = ["erodible_dambreak2d", "--end-time", "0.012", "--set", "scene.dx=0.02",
            "--set", "output.snapshot_interval=0.006", "--set", "output.profile_times=[0.0, 0.012]"]
    r1 = mpirun(1, tmp_path / "n1", args)
    assert r1.returncode == 0, r1.stdout + r1.stderr
    r2 = mpirun(2, tmp_path / "n2", args)
    assert r2.returncode == 0, r2.stdout + r2.stderr
    i1, i2 = run_json(tmp_path / "n1"), run_json(tmp_path / "n2")
    assert i2["ranks"] == 2 and i2["steps"] == i1["steps"] > 50
    assert i2["mass_final"] == i1["mass_final"]
    assert_scene_mass(i2, load_scene("erodible_dambreak2d", ["scene.dx=0.02"]))
    assert_identical(compare_runs(tmp_path / "n1", tmp_path / "n2"))
    fa, _ = by_id(snapshots(tmp_path / "n1")[-1])
    fb, _ = by_id(snapshots(tmp_path / "n2")[-1])
    assert sorted(fa) == sorted(fb)
    for k in fa:  # every snapshot field, the sediment ones (yielded, concentration, stresses) included
        assert np.array_equal(fa[k], fb[k]), k


@mpi
@pytest.mark.mpi
def test_two_ranks_resume_and_stop_signal_on_one_rank_are_bit_for_bit(tmp_path):
    """Issue 24 on 2 ranks: a run to T/2 resumed in place towards T, stopped there by a SIGUSR1 that reaches
    rank 1 alone at a random step (every rank stops after the same step: the stop is decided in the step's dt
    collective), and resumed again, ends with the snapshots and gauges of the run straight to T, bit for bit;
    the step numbers count on across both resumes."""
    import random

    coarse = ["dambreak2d", "--set", "scene.dx=0.006", "--set", "output.snapshot_interval=0.015"]
    full, run = tmp_path / "full", tmp_path / "run"
    r = mpirun(2, full, [*coarse, "--end-time", "0.03"])
    assert r.returncode == 0, r.stderr
    r = mpirun(2, run, [*coarse, "--end-time", "0.015"])
    assert r.returncode == 0, r.stderr
    n_half, n_full = run_json(run)["steps"], run_json(full)["steps"]
    k = random.randrange(n_half + 1, n_full - 2)
    r = mpirun(2, run, [*coarse, "--end-time", "0.03", "--resume", str(run)],
               {"SCOURHPC_FAULT": f"signal:{k}:1:SIGUSR1"})
    assert r.returncode == 4, r.stdout + r.stderr
    i = run_json(run)
    print(f"\nSIGUSR1 on rank 1 at step {k}: every rank stopped after step {i['interrupted']['step']}")
    assert i["status"] == "interrupted" and i["interrupted"]["signal"] == "SIGUSR1"
    assert k <= i["interrupted"]["step"] <= k + 1 and i["steps"] == i["interrupted"]["step"]
    assert "interrupted by SIGUSR1" in r.stderr and "Traceback" not in r.stderr
    r = mpirun(2, run, [str(run / "scene.toml"), "--resume", str(run)])
    assert r.returncode == 0, r.stderr
    assert run_json(run)["steps"] == n_full and run_json(run)["start_step"] == i["steps"]
    fa, aa = by_id(snapshots(full)[-1])
    fb, ab = by_id(snapshots(run)[-1])
    assert aa["step"] == ab["step"] == n_full and aa["time"] == ab["time"]
    assert sorted(fa) == sorted(fb) and all(np.array_equal(fa[name], fb[name]) for name in fa)
    assert all(v == 0.0 for v in compare_runs(full, run, skip=i["interrupted"]["snapshot"]).values())
    # an end time before the snapshot's: exit 2 on every rank, said once
    r = mpirun(2, run, [*coarse, "--end-time", "0.01", "--resume", str(run)])
    assert r.returncode == 2 and r.stderr.count("scourhpc: error:") == 1 and "--end-time after" in r.stderr, r.stderr
    # any other bad input too (a bad --set): one line, exit 2 on every rank
    r = mpirun(2, tmp_path / "bad_set", ["dambreak2d", "--set", "scene.dx=-1.0"])
    assert r.returncode == 2 and r.stderr.count("scourhpc: error:") == 1 and "scene.dx" in r.stderr, r.stderr

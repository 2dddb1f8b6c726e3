"""dambreak2d against Martin & Moyce (1952) n^2 = 2 and the Ritter bound (reference/), without and with
particle shifting (issue 4: eqs. 3.18-3.19 must keep the surge front within the same tolerance and must not eject
free-surface particles)."""

from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from scourhpc.io.snapshots import read_snapshot
from scourhpc.scene import load_scene
from scourhpc.solver import Solver

A = 0.05715
MM_CSV = Path(__file__).resolve().parents[1] / "reference/martin_moyce_1952/mm1952_n2_2_a2.25in.csv"
RAW_TOL = 0.15  # |Z_SPH / Z_MM - 1| at every data point T <= 3
FIT_TOL = 0.05  # the same after one fitted time offset |dT| <= 0.4


def _run(tmp_path_factory, name: str, extra: list[str]):
    scene = load_scene("dambreak2d", ["scene.end_time=0.17", "output.gauge_interval=0.0025", *extra])
    run = tmp_path_factory.mktemp(name) / "run"
    info = Solver(scene, "cpu").run(run, progress=False)
    assert info["status"] == "completed"
    ds = xr.open_dataset(run / "gauges.nc")
    T = ds.time.values * np.sqrt(2 * 9.81 / A)
    return T, ds.front_position.values / A, info, run, scene


@pytest.fixture(scope="module")
def front(tmp_path_factory):
    return _run(tmp_path_factory, "db", [])[:3]


@pytest.fixture(scope="module")
def shifted(tmp_path_factory):
    """Shifting on, a snapshot every 0.01 s (T = 0.19) for the ejection count."""
    return _run(tmp_path_factory, "db_shift", ["physics.shifting=true", "output.snapshot_interval=0.01"])


def _mm():
    return np.loadtxt(MM_CSV, delimiter=",", skiprows=1)  # in the repository: never skipped


def _mm_errors(T, Z):
    """(raw relative errors at the data points T <= 3, worst error after the best time offset, that offset)."""
    mm = _mm()
    mm = mm[mm[:, 0] <= 3.0]
    raw = np.interp(mm[:, 0], T, Z) / mm[:, 1] - 1
    shifts = np.linspace(-0.4, 0.4, 161)
    worst = [np.max(np.abs(np.interp(mm[:, 0] - s, T, Z) / mm[:, 1] - 1)) for s in shifts]
    k = int(np.argmin(worst))
    return raw, worst[k], shifts[k]


def test_front_below_ritter(front):
    T, Z, _ = front
    ok = np.isfinite(Z)
    assert ok.all()
    assert np.all(Z[ok] <= 1 + 2 * T[ok] + 0.05)  # Ritter: Z = 1 + 2T (the lattice front starts at 1 - dx/2a)


def test_front_against_martin_moyce(front):
    """Measured: unshifted, the SPH front leads the 1952 data by 8-14 % at T <= 3 (as most inviscid SPH and VoF
    fronts do: the experiment's release took a finite time). With one time offset fitted (|dT| <= 0.4, i.e.
    ~20 ms of release delay at a = 2.25 in) the front is within 5 % of every data point at T <= 3."""
    T, Z, _ = front
    raw, best, ds = _mm_errors(T, Z)
    assert np.all(np.abs(raw) < RAW_TOL), raw
    assert best < FIT_TOL, (best, ds)


def test_mass_exact(front):
    _, _, info = front
    assert info["mass_final"] == info["mass_initial"]


def test_shifted_front_against_martin_moyce(shifted):
    """Shifting on, the core's tolerance. Measured (dx = a/20, CPU): front errors at T = 0.83, 1.22, 2.00, 2.55 of
    +9.2, +13.8, +12.3, +10.5 % (unshifted +9.1, +13.7, +11.5, +9.9 %), within 1.7 % after dT = 0.20. Before the
    liquid's free-surface row was exempted from shifting (effects/shifting.py), the tip broke into loose particles
    running ahead and the errors were +11.4, +17.0, +18.6, +17.9 %."""
    T, Z, info, _, _ = shifted
    assert np.all(np.isfinite(Z)) and np.all(Z <= 1 + 2 * T + 0.05)  # Ritter
    raw, best, ds = _mm_errors(T, Z)
    assert np.all(np.abs(raw) < RAW_TOL), raw
    assert best < FIT_TOL, (best, ds)
    log = info["shifting"]
    assert log and max(e["max_shift_dx"] for e in log) > 1e-3 and log[-1]["applies"] == info["steps"]  # it acted


def _nearest_neighbour(x: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """Distance from each particle of `rows` to its nearest other particle of x (any kind), all pairs."""
    d2 = np.sum((x[rows, None, :] - x[None, :, :]) ** 2, axis=2)
    d2[np.arange(len(rows)), rows] = np.inf
    return np.sqrt(d2.min(axis=1))


def test_shifting_ejects_no_surface_particle(shifted):
    """Every 0.01 s to T = 3.15: no liquid particle whose nearest neighbour of any kind is beyond 2h (issue 4's
    ejection count), and, closer, none beyond h. Measured: zero beyond 2h throughout, the farthest nearest
    neighbour 0.74 h (unshifted also 0.74-0.82 h). Before the fix: zero beyond 2h too, but up to 10 particles
    beyond h (1.5 dx, the farthest at 1.49 h), the loose surge tip, which the front position counted."""
    _, _, _, run, scene = shifted
    snaps = sorted((run / "particles").glob("snap_*.h5"))
    assert len(snaps) >= 17
    worst = []
    for p in snaps:
        f, attrs = read_snapshot(p)
        liq = np.nonzero(f["phase"] == attrs["phase_names"].index("water"))[0]
        nn = _nearest_neighbour(f["position"], liq)
        assert np.sum(nn > 2 * scene.h) == 0
        worst.append(nn.max() / scene.h)
    assert max(worst) < 1.0, np.round(worst, 2)

"""dambreak2d against Martin & Moyce (1952) n^2 = 2 and the Ritter bound (../shared/reference)."""

import numpy as np
import pytest
import xarray as xr

from scourhpc.scene import load_scene
from scourhpc.solver import Solver

A = 0.05715


@pytest.fixture(scope="module")
def front(tmp_path_factory):
    scene = load_scene("dambreak2d", ["scene.end_time=0.17", "output.gauge_interval=0.0025"])
    run = tmp_path_factory.mktemp("db") / "run"
    info = Solver(scene, "cpu").run(run, progress=False)
    assert info["status"] == "completed"
    ds = xr.open_dataset(run / "gauges.nc")
    T = ds.time.values * np.sqrt(2 * 9.81 / A)
    return T, ds.front_position.values / A, info


def _mm(shared):
    return np.loadtxt(shared / "reference/martin_moyce_1952/mm1952_n2_2_a2.25in.csv", delimiter=",", skiprows=1)


def test_front_below_ritter(front):
    T, Z, _ = front
    ok = np.isfinite(Z)
    assert ok.all()
    assert np.all(Z[ok] <= 1 + 2 * T[ok] + 0.05)  # Ritter: Z = 1 + 2T (the lattice front starts at 1 - dx/2a)


def test_front_against_martin_moyce(front, shared):
    """Measured: unshifted, the SPH front leads the 1952 data by 8-14 % at T <= 3 (as most inviscid SPH and VoF
    fronts do: the experiment's release took a finite time). With one time offset fitted (|dT| <= 0.4, i.e.
    ~20 ms of release delay at a = 2.25 in) the front is within 5 % of every data point at T <= 3."""
    T, Z, _ = front
    mm = _mm(shared)
    mm = mm[mm[:, 0] <= 3.0]
    raw = np.interp(mm[:, 0], T, Z) / mm[:, 1] - 1
    assert np.all(np.abs(raw) < 0.15), raw
    shifts = np.linspace(-0.4, 0.4, 161)
    worst = [np.max(np.abs(np.interp(mm[:, 0] - s, T, Z) / mm[:, 1] - 1)) for s in shifts]
    assert min(worst) < 0.05, (min(worst), shifts[int(np.argmin(worst))])


def test_mass_exact(front):
    _, _, info = front
    assert info["mass_final"] == info["mass_initial"]

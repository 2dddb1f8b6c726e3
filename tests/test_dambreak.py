"""dambreak2d at its own dx = a / 20 with particle shifting against Martin & Moyce (1952) n^2 = 2 and the Ritter
bound (reference/; issue 4: eqs. 3.18-3.19 must keep the surge front within the tolerance of the unshifted front and
must not eject free-surface particles). The unshifted front is tests/stability/test_stab_water.py::test_dry_bed_front
(a / 8, the same bounds and more)."""

import numpy as np
import pytest
import xarray as xr
from references import front_errors

from scourhpc.io.snapshots import read_snapshot
from scourhpc.scene import load_scene
from scourhpc.solver import Solver

A = 0.05715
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
def shifted(tmp_path_factory):
    """Shifting on, a snapshot every 0.01 s (T = 0.19) for the ejection count."""
    return _run(tmp_path_factory, "db_shift", ["physics.shifting=true", "output.snapshot_interval=0.01"])


def test_shifted_front_against_martin_moyce(shifted):
    """Shifting on, the core's tolerance. Measured (dx = a/20, CPU): front errors at T = 0.83, 1.22, 2.00, 2.55 of
    +9.2, +13.8, +12.3, +10.5 % (unshifted +9.1, +13.7, +11.5, +9.9 %), within 1.7 % after dT = 0.20. Before the
    liquid's free-surface row was exempted from shifting (effects/shifting.py), the tip broke into loose particles
    running ahead and the errors were +11.4, +17.0, +18.6, +17.9 %."""
    T, Z, info, _, _ = shifted
    assert np.all(np.isfinite(Z)) and np.all(Z <= 1 + 2 * T + 0.05)  # Ritter
    raw, best, ds = front_errors(T, Z, 3.0)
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

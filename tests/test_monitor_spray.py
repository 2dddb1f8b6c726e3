"""The density band spares spray (monitor.py): a blob of a few particles outside the band is counted, a resolved
particle outside it still ends the run."""

import numpy as np
import pytest

from scourhpc.build import Particles
from scourhpc.monitor import Unstable
from scourhpc.scene import load_scene
from scourhpc.solver import Solver


def _with_blob(rho_blob: float, rho_bulk_one: float | None = None) -> tuple[Solver, int]:
    """hydrostatic2d's column with a three-particle blob of water in the air above it (densities set directly)."""
    s0 = Solver(load_scene("hydrostatic2d"), "cpu")
    p = s0.particles
    dx = s0.scene.dx
    water = s0.model.table.names.index("water")
    top = p.position[p.phase == water, 1].max()
    xb = np.array([[0.2, top + 8 * dx], [0.2 + dx, top + 8 * dx], [0.2, top + 9 * dx]])
    pos = np.r_[p.position, xb]
    rho = np.r_[p.density, np.full(3, rho_blob)]
    centre = int(np.argmin(np.linalg.norm(p.position - p.position[p.phase == water].mean(axis=0), axis=1)))
    if rho_bulk_one is not None:
        rho[centre] = rho_bulk_one
    n = len(pos)
    return Solver(s0.scene, "cpu", particles=Particles(
        position=pos, velocity=np.zeros((n, 2)), density=rho, phase=np.r_[p.phase, np.full(3, water)],
        id=np.arange(n), mirror=None if p.mirror is None else np.r_[p.mirror, np.zeros((3, 2))])), int(p.id[centre])


def test_spray_outside_the_band_is_counted_not_fatal():
    s, _ = _with_blob(1.2637 * 1000.0)
    h = s.state.host()
    x, water = h["position"], h["phase"] == s.model.table.names.index("water")
    r2 = np.sum((x[:, None, :] - x[None, :, :]) ** 2, axis=2)
    nb = np.sum((r2 < (2 * s.scene.h) ** 2) & water[None, :], axis=1) - 1  # water neighbours within 2h, float64
    # a full support on the lattice at h = 1.5 dx: 28 neighbours with the circle r = 2h = 3 dx, on which 4 lie
    # (24 strictly inside); spray has fewer than a quarter of one
    full = np.sum((r2 <= (2 * s.scene.h) ** 2 * (1 + 1e-9)) & water[None, :], axis=1) - 1
    assert full[water].max() == 28 and s.monitor.spray_neighbours == 28 // 4
    d = s.monitor.check()
    dev = np.abs(h["density"][water].astype(np.float64) / 1000.0 - 1.0)
    assert d["max_density_deviation"] == pytest.approx(dev.max(), rel=1e-6)  # the device reduction = numpy
    assert dev.max() > s.scene.stability.density_band  # the blob is outside the band
    out = dev > s.scene.stability.density_band
    assert np.sum(nb[water][out] < 7) == s.monitor.spray_out_of_band == 3  # the blob, and only it, is spray


def test_resolved_particle_outside_the_band_still_fails():
    s, pid = _with_blob(1.3 * 1000.0, rho_bulk_one=1.25 * 1000.0)
    with pytest.raises(Unstable) as e:
        s.monitor.check()
    diag = e.value.diagnostic
    assert diag["check"] == "density_band"
    assert "25.0 %" in diag["message"]  # the resolved particle's departure, not the blob's 30 %
    assert [w["id"] for w in diag["worst"]] == [pid]  # only the resolved particle is named

"""Periodic x: positions wrap into [0, L) of the exact float64 domain length (kernels/neighbours.py wrap_x).
Found by a 282 300-step H/40 Poiseuille run: with the float32 period (1.9e-10 m longer than L = 4 mm) a particle
wrapped to x = L + 1.5e-10 m and the monitor stopped the run for leaving through a closed side."""

import numpy as np
import pytest
import warp as wp

from scourhpc.kernels.neighbours import wrap_x
from scourhpc.model import Model
from scourhpc.scene import load_scene


@wp.kernel
def _wrap(x: wp.array(dtype=wp.vec3d), period: wp.float64, out: wp.array(dtype=wp.vec3d)):
    i = wp.tid()
    out[i] = wrap_x(x[i], period)


def test_wrap_stays_inside_the_period():
    L = 16 * 0.00025
    xs = np.array([-1e-19, -1e-12, 0.0, L, L + 1e-17, L - 1e-19, 3.5 * L, -2.25 * L, 0.5 * L])
    pts = np.zeros((len(xs), 3))
    pts[:, 0] = xs
    a = wp.array(pts, dtype=wp.vec3d, device="cpu")
    out = wp.zeros_like(a)
    wp.launch(_wrap, len(xs), inputs=[a, L], outputs=[out], device="cpu")
    w = out.numpy()[:, 0]
    assert np.all(w >= 0.0) and np.all(w < L), w
    # a wrap moves by whole periods only
    np.testing.assert_allclose(np.round((xs - w) / L), (xs - w) / L, atol=1e-9)


def test_model_period_is_the_float64_domain_length():
    """The integrator's period is the float64 nearest the domain length as the scene file writes it (not the
    float32 one), and the lattice closes over the seam: the last column's image lies one dx before the first."""
    import math
    import tomllib
    from fractions import Fraction
    from pathlib import Path

    from scourhpc.build import build_particles
    from scourhpc.phases import build_table

    scene = load_scene("poiseuille_bingham2d")
    m = Model(scene, "cpu")
    case = Path(__file__).resolve().parents[1] / "scourhpc" / "cases" / "poiseuille_bingham2d.toml"
    dom = tomllib.loads(case.read_text())["domain"]
    exact = Fraction(str(dom["max"][0])) - Fraction(str(dom["min"][0]))  # the decimal length, exactly
    assert abs(Fraction(m.period_x) - exact) <= Fraction(math.ulp(float(exact))) / 2
    assert m.period_x != float(np.float32(float(exact)))
    p = build_particles(scene, build_table(scene))
    x = np.unique(p.position[p.phase == m.table.names.index("slurry"), 0])
    assert len(x) * scene.dx == pytest.approx(m.period_x, rel=1e-12)
    assert x[0] + m.period_x - x[-1] == pytest.approx(scene.dx, rel=1e-9)

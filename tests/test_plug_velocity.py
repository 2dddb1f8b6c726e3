"""Un-yielded sediment moves as a rigid plug (kernels/interactions.py plug_velocity, section 3.4.3): a plug keeps
the velocity of its surroundings (du/dt = 0 and no strain: nothing yields, nothing changes)."""

import numpy as np

from scourhpc.build import Particles
from scourhpc.scene import validate
from scourhpc.solver import Solver


def _block() -> tuple[Solver, np.ndarray]:
    d = {
        "scene": {"name": "plug", "dim": 2, "dx": 0.01, "end_time": 1.0, "gravity": [0.0, 0.0]},
        "domain": {"min": [-0.1, -0.1], "max": [0.3, 0.2]},
        "phases": {"sand": {"kind": "sediment", "rho0": 1800.0, "viscosity": 1.0, "c0": 20.0, "cohesion": 1.0e4,
                            "friction_angle": 30.0, "hbp_m": 10.0, "hbp_n": 1.0}},
        "fluid": [{"phase": "sand", "min": [0.0, 0.0], "max": [0.1, 0.05]}],
        "physics": {"pore_pressure": False, "seepage": False, "suspension": False},
    }
    scene = validate(d)
    p = Solver(scene, "cpu").particles
    sand = p.phase == 0
    u = np.where(sand[:, None], [0.01, 0.0], 0.0)  # the whole block slides at 1 cm/s: no strain, no stress
    s = Solver(scene, "cpu", particles=Particles(position=p.position, velocity=u, density=p.density, phase=p.phase,
                                                 id=p.id, mirror=p.mirror))
    return s, sand


def _run(s: Solver, steps: int) -> dict:
    for _ in range(steps):
        s.step()
    h = s.state.host()
    return {k: h[k][np.argsort(h["id"])] for k in ("velocity", "position", "yielded", "phase")}


def test_a_plug_in_free_space_keeps_its_velocity():
    s, sand = _block()
    h = _run(s, 30)
    assert h["yielded"][sand].max() == 0.0  # rigid: nothing yields
    assert np.allclose(h["velocity"][sand], [0.01, 0.0], atol=1e-6)

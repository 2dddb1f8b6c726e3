"""Un-yielded sediment moves as a rigid plug (kernels/plugs.py plug_velocity, section 3.4.3): a plug keeps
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


def test_two_plugs_add_nothing_to_the_continuity_equation():
    """A plug does not deform, so a pair of plugs adds nothing to eq. 3.4 (in the paper plugs never move; here
    they are carried at their neighbours' mean velocity, a field that is not rigid). Under a compressive velocity
    field the rates pass matches a float64 continuity sum that leaves out plug-plug pairs only: yielded sediment
    compresses, a plug compresses by its yielded neighbours alone."""
    from scourhpc.effects.continuity import continuity_np
    from scourhpc.effects.kernel import grad_w_np
    from scourhpc.scene import load_scene

    scene = load_scene("sediment_collapse2d", ["scene.dx=0.01", "physics.delta_sph=0.0"])
    p = Solver(scene, "cpu").particles
    sand = p.phase == 0
    u = np.where(sand[:, None], -0.1 * (p.position - [0.1, 0.05]), 0.0)  # div u = -0.2 1/s in the sand
    s = Solver(scene, "cpu", particles=Particles(position=p.position, velocity=u, density=p.density, phase=p.phase,
                                                 id=p.id, mirror=p.mirror))
    st = s.state
    s.neighbours()
    n = st.n
    pos = st.posd.numpy()[:n, :2].astype(np.float64)
    vel = st.vel.numpy()[:n, :2].astype(np.float64)
    ph = st.phase.numpy()[:n]
    sed = ph == 0
    y = np.where(sed & (pos[:, 0] < 0.1), 0.0, 1.0)  # plugs in the back half, yielded sediment in front
    st.yielded.assign(np.concatenate([y, np.ones(len(st.yielded) - n)]).astype(np.float32))
    s._decide_yield = False  # keep the flags as set
    s.rates()
    drho = st.drho.numpy()[:n]
    rho = st.pos.numpy()[:n, 3].astype(np.float64)  # the densities the pass read (walls: from their mirror)
    mass = np.array([s.model.table.mass[k] for k in ph])
    plug = sed & (y < 0.5)
    h, r2h = scene.h, 2.0 * scene.h
    checked = 0
    for i in np.flatnonzero(sed):
        xij = pos[i] - pos
        r = np.linalg.norm(xij, axis=1)
        nb = (r < r2h) & (r > 0.0) & ~(plug[i] & plug)
        ref = continuity_np(rho[i], mass[nb] / rho[nb], vel[i] - vel[nb], grad_w_np(xij[nb], h, 2))
        assert abs(drho[i] - ref) <= 1e-4 * max(10.0, abs(ref)), (i, drho[i], ref)
        checked += 1
    inner = plug & (pos[:, 0] < 0.06) & (pos[:, 0] > 0.03) & (pos[:, 1] > 0.03) & (pos[:, 1] < 0.07)
    assert inner.any() and np.abs(drho[inner]).max() < 1e-6  # plugs among plugs: no compression
    front = sed & (y > 0.5) & (pos[:, 0] > 0.13) & (pos[:, 0] < 0.17) & (pos[:, 1] > 0.03) & (pos[:, 1] < 0.07)
    assert front.any() and np.allclose(drho[front], 0.2 * rho[front], rtol=0.05)  # -rho div u
    assert checked == sed.sum()

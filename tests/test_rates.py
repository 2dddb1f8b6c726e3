"""The generated interaction passes and one full step against the float64 reference in sph_reference.py."""

import numpy as np
import pytest
import sph_reference as ref

from scourhpc.build import Particles
from scourhpc.scene import apply_overrides, load_scene_dict, validate
from scourhpc.solver import Solver


def _box_scene(two_phases=False, **sets):
    d = {
        "scene": {"name": "box", "dim": 2, "dx": 0.01, "end_time": 0.01, "gravity": [0.0, -9.81]},
        "domain": {"min": [-0.06, -0.06], "max": [0.16, 0.16]},
        "phases": {"water": {"kind": "liquid", "rho0": 1000.0, "viscosity": 0.5, "c0": 20.0}},
        "fluid": [{"phase": "water", "min": [0.0, 0.0], "max": [0.1, 0.1]}],
        "walls": [{"type": "tank", "min": [0.0, 0.0], "max": [0.1, 0.12]}],
    }
    if two_phases:  # a heavier, ten times more viscous liquid under the water
        d["phases"]["oil"] = {"kind": "liquid", "rho0": 1500.0, "viscosity": 5.0, "c0": 20.0}
        d["fluid"] = [{"phase": "oil", "min": [0.0, 0.0], "max": [0.1, 0.05]},
                      {"phase": "water", "min": [0.0, 0.05], "max": [0.1, 0.1]}]
    return validate(apply_overrides(d, [f"{k}={v}" for k, v in sets.items()]))


def _perturbed(solver, seed=0):
    """Random velocities and densities on the fluid (walls keep u = 0): a non-trivial state to compare."""
    p = solver.particles
    rng = np.random.default_rng(seed)
    fluid = p.phase != solver.model.table.wall_index
    u = p.velocity.copy()
    u[fluid] = rng.normal(0, 0.5, (fluid.sum(), 2))
    rho = p.density * (1 + rng.uniform(-0.01, 0.01, p.n))
    rho[~fluid] = np.maximum(rho[~fluid], 1000.0)
    return Particles(position=p.position + rng.uniform(-1e-3, 1e-3, p.position.shape) * fluid[:, None],
                     velocity=u, density=rho, phase=p.phase, id=p.id, mirror=p.mirror)


def _to3(a):
    return np.c_[a, np.zeros(len(a))] if a.shape[1] == 2 else a


@pytest.mark.parametrize("viscosity,p_back,gc,ifv", [("laminar", 0.0, False, None), ("artificial", 0.0, False, None),
                                                    ("laminar", 500.0, False, None), ("laminar", 0.0, True, None),
                                                    ("laminar", 0.0, False, True), ("laminar", 0.0, True, True),
                                                    ("laminar", 0.0, False, False)])
def test_one_step_matches_float64_reference(viscosity, p_back, gc, ifv):
    """p_back: the background pressure of the momentum equation (effects/pressure.py), on the perturbed lattice
    where it acts (sum_j grad W_ij != 0); gc: the moment-corrected strain rate (effects/gradient_correction.py),
    which the free surface and corners of the box exercise (L_i far from I there); ifv: two liquid phases, with
    the interface viscosity (effects/interface_viscosity.py) or eq. 3.5 over every pair (False)."""
    sets = {"physics.viscosity": f'"{viscosity}"', "physics.artificial_alpha": 0.1,
            "physics.background_pressure": p_back, "physics.gradient_correction": str(gc).lower()}
    if ifv is not None:
        sets["physics.interface_viscosity"] = str(ifv).lower()
    scene = _box_scene(two_phases=ifv is not None, **sets)
    assert scene.physics.interface_viscosity is bool(ifv)
    s0 = Solver(scene, "cpu")
    parts = _perturbed(s0)
    s = Solver(scene, "cpu", particles=parts)
    s.step()
    h = s.state.host()
    order = np.argsort(h["id"])
    t = s.model.table
    kw = {"laminar": viscosity == "laminar", "alpha": 0.1 if viscosity == "artificial" else 0.0,
          "mirror": _to3(parts.mirror), "p_back": p_back, "gradient_correction": gc,
          "interface_viscosity": bool(ifv)}
    x1, u1, r1 = ref.step(_to3(parts.position), _to3(parts.velocity), parts.density, parts.phase, t, scene.h, 2,
                          scene.physics.delta_sph, [0.0, -9.81, 0.0], s.dt, **kw)
    # compare the changes over the step, which float32 must resolve to ~1e-4 of their size
    du_ref = u1[:, :2] - parts.velocity
    du = h["velocity"][order] - parts.velocity
    assert np.max(np.abs(du - du_ref)) < 2e-3 * np.max(np.abs(du_ref)) + 1e-6
    dr_ref = r1 - parts.density
    dr = h["density"][order] - parts.density
    assert np.max(np.abs(dr - dr_ref)) < 2e-3 * np.max(np.abs(dr_ref)) + 2e-4
    assert np.max(np.abs(h["position"][order] - x1[:, :2])) < 1e-6
    assert s.state.n == parts.n


def test_two_particle_momentum_exchange_conserves_momentum():
    d = {
        "scene": {"name": "pair", "dim": 3, "dx": 0.01, "end_time": 0.01, "gravity": [0.0, 0.0, 0.0]},
        "domain": {"min": [-0.05, -0.05, -0.05], "max": [0.05, 0.05, 0.05]},
        "phases": {"water": {"kind": "liquid", "rho0": 1000.0, "viscosity": 0.1, "c0": 20.0}},
        "fluid": [{"phase": "water", "min": [0.0, 0.0, 0.0], "max": [0.01, 0.01, 0.01]}],
    }
    scene = validate(d)
    pos = np.array([[0.001, 0.002, -0.001], [0.0115, 0.0042, 0.0031]])
    parts = Particles(position=pos, velocity=np.array([[0.3, -0.2, 0.1], [-0.4, 0.5, 0.2]]),
                      density=np.array([1003.0, 998.0]), phase=np.zeros(2, np.int32), id=np.arange(2, dtype=np.int32))
    s = Solver(scene, "cpu", particles=parts)
    s.neighbours()
    s.rates()
    acc = s.state.acc.numpy()[:2]
    assert np.linalg.norm(acc).max() > 1.0  # the pair interacts
    m = s.model.table.mass[0]
    assert np.allclose(m * acc[0] + m * acc[1], 0.0, atol=1e-6 * m * np.abs(acc).max())


def test_delta_sph_zero_for_uniform_density_and_diffusive():
    scene = _box_scene(**{"scene.gravity": "[0.0, 0.0]", "physics.viscosity": '"none"'})
    s0 = Solver(scene, "cpu")
    p = s0.particles
    uniform = Particles(position=p.position, velocity=np.zeros_like(p.velocity), density=np.full(p.n, 1000.0),
                        phase=p.phase, id=p.id)
    s = Solver(scene, "cpu", particles=uniform)
    s.neighbours()
    s.rates()
    assert np.max(np.abs(s.state.drho.numpy()[: s.state.n])) < 1e-6
    # a density bump at one fluid particle diffuses: it loses density, its neighbours gain
    rho = np.full(p.n, 1000.0)
    k = int(np.argmin(np.linalg.norm(p.position - [0.055, 0.055], axis=1)))
    rho[k] = 1010.0
    s = Solver(scene, "cpu", particles=Particles(p.position, np.zeros_like(p.velocity), rho, p.phase, p.id))
    s.neighbours()
    s.rates()
    ids = s.state.id.numpy()[: s.state.n]
    dr = s.state.drho.numpy()[: s.state.n]
    assert dr[ids == k][0] < 0
    assert dr[ids != k].max() > 0


def test_builtin_cases_build():
    for name in ("hydrostatic2d", "dambreak2d"):
        sc = validate(load_scene_dict(name))
        s = Solver(sc, "cpu")
        assert s.state.n == s.particles.n > 0


def test_les_viscosity_in_the_stress_pass():
    """Smagorinsky (eq. 3.14) inside the stress pass: in uniform shear u = (g y, 0) interior particles carry
    mu + rho (Cs dx)^2 |g|; off, they carry mu."""
    gamma = 40.0
    out = {}
    for les in (False, True):
        scene = _box_scene(**{"physics.les": str(les).lower(), "scene.gravity": "[0.0, 0.0]"})
        s0 = Solver(scene, "cpu")
        p = s0.particles
        u = np.zeros_like(p.velocity)
        u[:, 0] = gamma * p.position[:, 1]
        s = Solver(scene, "cpu", particles=Particles(p.position, u, np.full(p.n, 1000.0), p.phase, p.id, p.mirror))
        s.neighbours()
        s.rates()
        x = s.state.posd.numpy()[: s.state.n, :2]
        inner = np.all((x > 0.035) & (x < 0.065), axis=1)
        out[les] = s.state.mu_eff.numpy()[: s.state.n][inner]
    mu, cs_dx2 = 0.5, (0.12 * 0.01) ** 2
    assert np.allclose(out[False], mu, rtol=1e-6)
    assert np.allclose(out[True], mu + 1000.0 * cs_dx2 * gamma, rtol=2e-3)


def _wall_ghosts(scene, parts):
    """(solver's uvisc, reference ghost velocities) in id order, after one rates evaluation of `parts`."""
    s = Solver(scene, "cpu", particles=parts)
    s.neighbours()
    s.rates()
    n = s.state.n
    order = np.argsort(s.state.id.numpy()[:n])
    uv = s.state.uvisc.numpy()[:n][order, :2]
    ref_uv = ref.wall_ghost(_to3(parts.position), _to3(parts.velocity), parts.density, parts.phase, s.model.table,
                            scene.h, 2, _to3(parts.mirror))
    return uv, ref_uv, parts.phase == s.model.table.wall_index


def test_wall_ghost_velocity_matches_reference():
    """The mirror-ghost velocities of the walls (linear least-squares fit at the mirror point) against the
    float64 reference, on a perturbed state (random fluid velocities and positions)."""
    scene = _box_scene()
    parts = _perturbed(Solver(scene, "cpu"))
    uv, ref_uv, wall = _wall_ghosts(scene, parts)
    assert np.abs(ref_uv[wall]).max() > 0.1  # the walls see the fluid
    assert np.max(np.abs(uv[wall] - ref_uv[wall, :2])) < 1e-4 * np.abs(ref_uv[wall]).max()


def test_wall_ghost_is_exact_for_a_linear_shear():
    """In the shear u = (g y, 0) every wall ghost is 2 u_w - u(x_mirror) = -g y_mirror: the fit is exact for a
    linear field even where the mirror point sits at the edge of the fluid (the Shepard average it replaced
    read ~0.36 dx too far into the fluid there)."""
    scene = _box_scene(**{"scene.gravity": "[0.0, 0.0]"})
    p = Solver(scene, "cpu").particles
    gamma = 10.0
    u = np.zeros_like(p.velocity)
    fluid = p.phase == 0
    u[fluid, 0] = gamma * p.position[fluid, 1]
    uv, _, wall = _wall_ghosts(scene, Particles(p.position, u, np.full(p.n, 1000.0), p.phase, p.id, p.mirror))
    xm = p.position + p.mirror
    # walls beside a fluid region (not above its free surface at y = 0.1, where there is no fluid to fit)
    seen = wall & (xm[:, 1] < 0.1 - scene.h * 2)
    assert seen.sum() > 50
    assert np.max(np.abs(uv[seen, 0] + gamma * xm[seen, 1])) < 1e-3 * gamma * scene.dx
    assert np.max(np.abs(uv[seen, 1])) < 1e-6

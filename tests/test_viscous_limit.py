"""The viscous time-step limit (eq. 3.9) over un-yielded sediment (issue 3, item 6).

Un-yielded sediment does not move, but its apparent viscosity acts on a neighbour that does through the stress
form (eq. 3.5). The limit therefore counts a plug that has a moving neighbour taking its stress (yielded sediment;
without the interface-viscosity effect, any mobile particle), and leaves out plugs inside plugs. Before this
rule a bed with cohesion 1e5 Pa went unstable within 0.01 s (BENCHMARKS.md)."""

import numpy as np
import pytest

from scourhpc.scene import load_scene
from scourhpc.solver import Solver


def _stress_pass(scene_name: str, sets: list[str], mark):
    """One stress pass with hand-set yield flags: returns (host fields, nu_dt, mu_eff, support radius, table)."""
    s = Solver(load_scene(scene_name, sets), "cpu")
    st = s.state
    s.neighbours()
    pos = st.posd.numpy()[: st.n]
    phase = st.phase.numpy()[: st.n]
    y = mark(pos, phase, s.model.table)
    st.yielded.assign(np.concatenate([y, np.ones(len(st.yielded) - st.n)]).astype(np.float32))
    s._decide_yield = False  # keep the flags as set
    s.rates()
    n = st.n
    return pos, phase, st.nu_dt.numpy()[:n], st.mu_eff.numpy()[:n], st.rhod.numpy()[:n], 2.0 * s.model.scene.h, \
        s.model.table


def test_plug_next_to_a_yielded_particle_counts():
    """sediment_collapse2d, every particle un-yielded but one in the middle of the column: exactly the plugs
    within 2h of it (and it) report their viscosity to the limit."""
    k_holder = {}

    def mark(pos, phase, table):
        sand = phase == table.names.index("sand")
        d = np.linalg.norm(pos[:, :2] - [0.1, 0.05], axis=1)
        k = int(np.argmin(np.where(sand, d, np.inf)))
        k_holder["k"] = k
        y = np.zeros(len(pos))
        y[~sand] = 1.0
        y[k] = 1.0
        return y

    pos, phase, nu, mu, rho, r2h, table = _stress_pass("sediment_collapse2d", ["scene.dx=0.01"], mark)
    k = k_holder["k"]
    sand = phase == table.names.index("sand")
    r = np.linalg.norm(pos[:, :2] - pos[k, :2], axis=1)
    near = r < r2h
    clear = sand & (np.abs(r / r2h - 1) > 1e-3)  # lattice points exactly at 2h = 3 dx fall either way in float32
    counted = nu > 0
    assert counted[k]
    assert np.array_equal(counted[clear], near[clear]), np.flatnonzero(counted[clear] != near[clear])
    assert near[sand].sum() > 5  # a real neighbourhood, not only k
    np.testing.assert_allclose(nu[sand & near], (mu / rho)[sand & near], rtol=1e-5)


@pytest.mark.parametrize("ifv", [True, False])
def test_plug_under_water_counts_only_without_the_interface_viscosity(ifv):
    """erodible_dambreak2d with the whole bed un-yielded: the top plugs touch only water. With the interface
    viscosity the water meets them through the harmonic-mean pair, not their stress, so no plug counts; with
    eq. 3.5 over every pair the plugs under the water count."""

    def mark(pos, phase, table):
        y = np.ones(len(pos))
        y[phase == table.names.index("sediment")] = 0.0
        return y

    sets = ["scene.dx=0.04", "output.profile_dx=0.04", f"physics.interface_viscosity={str(ifv).lower()}"]
    pos, phase, nu, mu, rho, r2h, table = _stress_pass("erodible_dambreak2d", sets, mark)
    sed = phase == table.names.index("sediment")
    water = phase == table.names.index("water")
    wx = pos[water, :2]
    d_water = np.array([np.min(np.linalg.norm(wx - p, axis=1)) for p in pos[sed, :2]])
    under = d_water < r2h
    clear = np.abs(d_water / r2h - 1) > 1e-3
    assert under.sum() > 10
    if ifv:
        assert np.all(nu[sed] == 0.0)
    else:
        assert np.array_equal((nu[sed] > 0)[clear], under[clear])

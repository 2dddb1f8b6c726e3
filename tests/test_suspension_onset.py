"""Suspension that can start (issue 22 item 3, effects/suspension.py): the solids fraction (1 - n_r) c_v of the
top particle of a sheared-off layer over a flat bed falls below the 0.3 threshold for one and two yielded rows, and
that particle takes Vand's viscosity of the liquid; a thicker yielded layer stays a granular (HBP) flow. Through
the real stress pass, on the lattice of a flat bed under water."""

import numpy as np
import pytest
from test_interface_traction import BED, DX, MU_W, _scene

from scourhpc.effects.suspension import solids_fraction_np, vand_viscosity_np
from scourhpc.scene import validate
from scourhpc.solver import Solver

N_R = 0.42


def _layer(rows: int, porosity: float = N_R) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """conc (c_v of eq. 3.40 as printed) and mu_eff of the top row with its `rows` top rows yielded."""
    d = _scene(tau_y=1e3)
    d["phases"]["sediment"]["porosity"] = porosity
    s = Solver(validate(d), "cpu")
    s.neighbours()
    st = s.state
    h = st.host()
    y = h["position"][:, 1]
    sed = h["phase"] == 1
    flags = np.where(sed & (y < BED - rows * DX), 0.0, 1.0).astype(np.float32)
    flags = np.pad(flags, (0, st.capacity - st.n), constant_values=1.0)
    st.yielded.assign(flags)
    st.yield_next.assign(flags)
    s._decide_yield = False  # keep the flags: the predictor's evaluation
    s.rates()
    top = sed & (y > BED - DX)
    return st.conc.numpy()[: st.n][top], st.mu_eff.numpy()[: st.n][top], top


@pytest.mark.parametrize("rows, c_v, suspended", [(1, 5 / 25, True), (2, 10 / 25, True), (3, 15 / 25, False)])
def test_a_sheared_off_layer_suspends_when_thin(rows, c_v, suspended):
    conc, mu, top = _layer(rows)
    assert top.sum() == 20
    # eq. 3.40 on the lattice (2h = 3 dx: 25 neighbours; the rim at r = 2h exactly counts or not by round-off,
    # which adds one yielded neighbour: 6/26)
    assert np.all((np.abs(conc - c_v) < 1e-6) | (np.abs(conc - (5 * rows + 1) / 26) < 1e-6)), conc
    c_s = solids_fraction_np(conc, N_R)
    assert np.all((c_s < 0.3) == suspended)
    if suspended:  # Vand of the liquid's viscosity (no LES in this scene)
        np.testing.assert_allclose(mu, vand_viscosity_np(MU_W, c_s), rtol=1e-5)
    else:  # HBP at rest: the plateau m tau_y / 2 = 5000 Pa s, cut at mu_max = 50 Pa s
        np.testing.assert_allclose(mu, 50.0, rtol=1e-6)


def test_as_printed_two_rows_never_suspend():
    """With the fraction compared as printed (porosity -> 0, the solids filling the particle) the two rows stay
    above the threshold: the behaviour issue 22 found."""
    conc, mu, _ = _layer(2, porosity=1e-6)
    assert np.all(conc > 0.3) and np.allclose(mu, 50.0)

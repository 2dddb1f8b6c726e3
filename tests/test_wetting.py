"""Drained sediment and its wetting (effects/wetting.py, issue 26): a drained phase has no pore pressure and no
seepage; a drained particle becomes its saturated phase exactly where a liquid particle is within its support
(checked against a float64 distance search), and only there; scenes without `wets_to` compile no wetting."""

import copy

import numpy as np
import pytest

from scourhpc.effects.wetting import wet_phases_np
from scourhpc.params import SceneError
from scourhpc.plan import resolve
from scourhpc.scene import validate
from scourhpc.solver import Solver

DX = 0.01
H_OVER_DX = 1.6  # 2h = 3.2 dx: lattice distances 3 dx and sqrt(11) dx lie 0.2 and 0.12 dx from it (no ties)
SAND = dict(kind="sediment", rho0=1900.0, viscosity=0.01, c0=20.0, friction_angle=32.0, hbp_m=100.0, hbp_n=1.0,
            max_viscosity=50.0, porosity=0.42, permeability=0.01)


def _scene() -> dict:
    """A drained bed beside a saturated one; water over the saturated part, touching the drained part's side."""
    return {
        "scene": {"name": "wetting", "dim": 2, "dx": DX, "h_over_dx": H_OVER_DX, "end_time": 0.01,
                  "max_velocity": 1.0},
        "domain": {"min": [-0.05, -0.05], "max": [0.25, 0.2]},
        "phases": {
            "water": {"kind": "liquid", "rho0": 1000.0, "viscosity": 1e-3, "c0": 20.0},
            "sand": dict(SAND),
            "dry_sand": dict(SAND, saturated=False, wets_to="sand"),
        },
        "fluid": [{"phase": "sand", "min": [0.0, 0.0], "max": [0.1, 0.05]},
                  {"phase": "dry_sand", "min": [0.1, 0.0], "max": [0.2, 0.05]},
                  {"phase": "water", "min": [0.0, 0.05], "max": [0.1, 0.1]}],
        "walls": [{"type": "tank", "name": "box", "min": [0.0, 0.0], "max": [0.2, 0.15]}],
        "output": {"gauge_interval": 0.01, "snapshot_interval": 1.0},
        "physics": {"viscosity": "laminar", "delta_sph": 0.1},
    }


def test_a_drained_phase_has_no_pore_pressure_and_no_seepage():
    s = Solver(validate(_scene()), "cpu")
    t = s.model.table
    sand, dry = t.names.index("sand"), t.names.index("dry_sand")
    assert t.b_pore[sand] > 0 and t.darcy[sand] > 0  # the saturated bed: eq. 3.33, 3.37
    assert t.b_pore[dry] == 0.0 and t.darcy[dry] == 0.0
    assert t.wet_phase[dry] == sand and t.wet_phase[sand] == -1
    rows = s.model.rows.numpy()
    assert rows["b_floor"][dry] == 0.0 and rows["b_floor"][sand] > 0  # the tension floor: p >= 0 when drained


def test_drained_sand_wets_where_the_liquid_reaches_it():
    s = Solver(validate(_scene()), "cpu")
    h0 = s.state.host()
    x, ph = h0["position"], h0["phase"]
    names = s.model.table.names
    water, dry, sand = names.index("water"), names.index("dry_sand"), names.index("sand")
    s.step()
    h1 = s.state.host()
    by_id = np.empty(len(ph), np.int32)  # the cell sort reorders the particles: compare by id
    by_id[h1["id"]] = h1["phase"]
    # float64 reference: a drained particle with a water particle within 2h (the step moves them < 1e-4 dx)
    d2 = ((x[ph == dry, None, :] - x[None, ph == water, :]) ** 2).sum(-1)
    near = (d2 < (2 * H_OVER_DX * DX) ** 2).any(axis=1)
    expect = np.where(near, sand, dry)
    assert 0 < near.sum() < (ph == dry).sum()  # the corner of the drained bed, not all of it
    np.testing.assert_array_equal(by_id[h0["id"][ph == dry]], expect)
    # nothing else changed phase
    np.testing.assert_array_equal(by_id[h0["id"][ph != dry]], ph[ph != dry])


def test_wet_phases_reference():
    phase = np.array([0, 1, 2, 2, 3], np.int32)
    wet_phase = np.array([-1, -1, 1, -1])
    np.testing.assert_array_equal(wet_phases_np(phase, wet_phase, np.array([1.0, 1.0, 1.0, 0.0, 1.0])),
                                  [0, 1, 1, 2, 3])


def test_no_wets_to_compiles_no_wetting():
    d = _scene()
    del d["phases"]["dry_sand"]["wets_to"]
    plan, effects = resolve(validate(d))
    assert not plan.wetting and "drained" in [e.name for e in effects]
    s = Solver(validate(d), "cpu")
    assert s.state.wet.shape[0] == 1  # a placeholder: the field is not allocated
    plan2, _ = resolve(validate(_scene()))
    assert plan2.wetting


@pytest.mark.parametrize("change, words", [
    (lambda d: d["phases"]["dry_sand"].update(rho0=1500.0), "same value"),
    (lambda d: d["phases"]["dry_sand"].update(wets_to="water"), "not a saturated sediment phase"),
    (lambda d: d["phases"]["dry_sand"].update(saturated=True), "a saturated phase does not wet"),
    (lambda d: d["physics"].update(viscosity="artificial"), "laminar"),
])
def test_bad_wetting_is_named(change, words):
    d = copy.deepcopy(_scene())
    change(d)
    with pytest.raises(SceneError, match=words):
        validate(d)

"""The parameter registry (scourhpc/params): one declaration per key, and everything derived from it agrees."""

from __future__ import annotations

import dataclasses
import tomllib
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from scourhpc import params
from scourhpc.cli import main
from scourhpc.phases import build_table
from scourhpc.scene import SceneError, case_names, load_scene, load_scene_dict, types, validate
from scourhpc.sweep.spec import ALIASES, key_units, parse_sweep

ROOT = Path(__file__).resolve().parents[1]


def _leaf_keys(d: dict) -> list[str]:
    """Every key a scene file sets, as a concrete dotted name (phases.water.rho0, fluid.0.max)."""
    out = []
    for top, v in d.items():
        if top == "phases":
            out += [f"phases.{name}.{k}" for name, t in v.items() for k in t]
        elif isinstance(v, list):
            out += [f"{top}.{i}.{k}" for i, t in enumerate(v) for k in t]
        else:
            out += [f"{top}.{k}" for k in v]
    return out


@pytest.mark.parametrize("case", case_names())
def test_every_key_of_the_built_in_cases_is_declared(case):
    d = tomllib.loads((resources.files("scourhpc.cases") / f"{case}.toml").read_text())
    missing = [k for k in _leaf_keys(d) if params.lookup(k) is None]
    assert not missing, f"{case}: keys not declared in scourhpc/params: {missing}"


def test_each_declaration_lands_in_a_field():
    classes = {c.__name__: c for c in (types.Scene, types.Phase, types.Block, types.Wall, types.Gauge, types.Probe,
                                       types.Section, types.WallProbe, types.Output, types.Physics, types.Stability)}
    for p in params.PARAMS:
        cls, fld = p.lands.split(".", 1)
        assert fld.split("[")[0] in {f.name for f in dataclasses.fields(classes[cls])}, p.key
        if p.column:
            tables = {c.table for c in params.TABLE_COLUMNS}
            assert set(p.column.split(", ")) <= tables, p.key
    for c in params.COLUMNS:
        if c.key:
            assert params.BY_KEY[f"phases.*.{c.key}"].column == c.table, c.row


def test_phase_row_is_the_declared_columns_in_order():
    import warp as wp

    from scourhpc.kernels.rows import PhaseRow

    wtype = {float: wp.float32, int: wp.int32}
    assert [(k, v.type) for k, v in PhaseRow.vars.items()] == [(c.row, wtype[c.dtype]) for c in params.ROW_FIELDS]
    # the kernels index these by name: a rename or a reorder here is a kernel change, not a registry edit
    assert list(PhaseRow.vars) == [
        "rho0", "b", "gamma", "c0", "mass", "mu", "mobile", "rho_min", "delta", "kind", "sed", "alpha_dp",
        "kappa_dp", "hbp_m", "hbp_n", "b_pore", "gamma_pore", "darcy", "c_threshold", "mu_liquid", "les",
        "skel_floor", "b_floor", "mu_max", "porosity", "wet_phase"]


def test_the_phase_table_takes_declared_values_and_fills():
    t = build_table(load_scene("erodible_dambreak2d"))
    assert {c.table for c in params.TABLE_COLUMNS} <= set(vars(t))
    water, sed, wall = 0, 1, t.wall_index
    sc = load_scene_dict("erodible_dambreak2d")["phases"]["sediment"]
    assert t.hbp_m[sed] == sc["hbp_m"] and t.hbp_n[sed] == sc["hbp_n"] and t.mu_max[sed] == sc["max_viscosity"]
    for c in params.TABLE_COLUMNS:  # the rows a sediment column does not apply to keep the declared fill
        if c.key and params.BY_KEY[f"phases.*.{c.key}"].only == "sediment":
            assert getattr(t, c.table)[water] == c.fill == getattr(t, c.table)[wall], c.table
    # a phase built in Python, never validated from a file, still meets the declared bounds
    s = load_scene("erodible_dambreak2d")
    s.phases[1].suspension_threshold = 0.5
    with pytest.raises(SceneError, match=r"phases.sediment.suspension_threshold = 0.5: must lie in \(0, 0.3\]"):
        build_table(s)


@pytest.mark.parametrize("key,value,message", [
    ("phases.sand.porosity", "1.2", "phases.sand.porosity = 1.2: must lie in (0, 1)"),
    ("phases.sand.suspension_threshold", "0.4", "phases.sand.suspension_threshold = 0.4: must lie in (0, 0.3]"),
    ("scene.courant", "0", "scene.courant = 0.0: must be > 0"),
    ("stability.check_every", "0", "stability.check_every = 0: must be >= 1 step"),
    ("walls.0.layers", "-1", "walls[0].layers = -1: must be >= 0"),
])
def test_a_violated_bound_names_the_key_and_exits_2(key, value, message, capsys):
    assert main(["check", "sediment_collapse2d", "--set", f"{key}={value}"]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


@pytest.mark.parametrize("key,value,hint", [
    ("scene.courrant", "0.3", "scene.courrant: unknown key (did you mean 'courant'?)"),
    ("phases.sand.hbpm", "10.0", "phases.sand.hbpm: unknown key (did you mean 'hbp_m'?)"),
    ("physics.delta_spf", "0.1", "physics.delta_spf: unknown key (did you mean 'delta_sph'?)"),
    ("fluid.0.maxx", "[0.1, 0.1]", "fluid[0].maxx: unknown key (did you mean 'max'?)"),
])
def test_unknown_keys_get_a_did_you_mean(key, value, hint, capsys):
    assert main(["check", "sediment_collapse2d", "--set", f"{key}={value}"]) == 2
    assert hint in capsys.readouterr().err


def test_unknown_table_and_misplaced_sediment_key():
    with pytest.raises(SceneError, match="did you mean 'hbp_m'. It applies only to kind = \"sediment\" phases"):
        load_scene("dambreak2d", ["phases.water.hbpm=1.0"])
    with pytest.raises(SceneError, match="phases.watr.kind: missing; add it to .phases.watr. .or did you mean "
                                         "phase 'water'"):
        load_scene("dambreak2d", ["phases.watr.rho0=1.0"])
    with pytest.raises(SceneError, match="no such phase .did you mean 'water'.."):
        load_scene("dambreak2d", ['fluid.0.phase="watr"'])
    d = load_scene_dict("dambreak2d")
    with pytest.raises(SceneError, match=r"physic: unknown table \(did you mean 'physics'\?\)"):
        validate({**d, "physic": {}})
    d["phases"]["water"]["hbp_m"] = 10.0
    with pytest.raises(SceneError, match="phases.water.hbp_m: unknown key for a liquid phase; it applies only to "
                                         "kind = \"sediment\""):
        validate(d)


def test_sweep_units_and_short_names_come_from_the_registry():
    for p in params.PARAMS:
        concrete = p.key.replace("*", "sand").replace("[]", ".0")
        assert key_units(concrete) == p.units, p.key
    assert {a: (t, u) for a, (t, u, _) in ALIASES.items()} == {
        p.alias: (p.key.replace("*", "{phase}"), p.units) for p in params.PARAMS if p.alias}
    assert set(ALIASES) == {"m", "n", "c", "dx"}
    assert key_units("phases.sand.permeability") == "m s-1"  # the hydraulic conductivity of eq. 3.37


def test_sweep_refuses_undeclared_and_structural_keys():
    from scourhpc.sweep.spec import SweepError

    def spec(parameters: dict, sets: dict | None = None):
        return parse_sweep({"sweep": {"name": "t", "base": "dambreak2d"}, "parameters": parameters,
                            "set": sets or {}})

    with pytest.raises(SweepError, match=r"'phases.water.viscosty' is not a scene key \(did you mean "
                                         r"'phases.water.viscosity'\?\)"):
        spec({"phases.water.viscosty": [1e-3]})
    with pytest.raises(SweepError, match="'scene.dim' cannot be swept"):
        spec({"scene.dim": [2, 3]})
    with pytest.raises(SweepError, match=r"\[set\] 'output.gauge_intervall'"):
        spec({"dx": [0.01]}, {"output": {"gauge_intervall": 0.1}})
    assert spec({"physics.boundary": ["dbc", "mdbc"]}).parameters[0].key == "physics.boundary"


def test_shipped_reference_is_current():
    shipped = (ROOT / "SCENE_KEYS.md").read_text()
    assert shipped == params.reference_markdown(), (
        "SCENE_KEYS.md is stale: regenerate it with `python -c \"import scourhpc.params as p; "
        "open('SCENE_KEYS.md', 'w').write(p.reference_markdown())\"` from the repository root")


def test_reference_lists_every_key_once():
    text = params.reference_markdown()
    for p in params.PARAMS:
        assert f"| `{p.name}` | {p.default_text().replace('|', chr(92) + '|')} |" in text, p.key
    assert np.isclose(params.VAND_MAX, 0.3)


def test_keys_command_prints_the_reference_and_filters_it(capsys):
    from scourhpc.cli import main
    from scourhpc.params import reference_markdown

    assert main(["keys"]) == 0
    assert capsys.readouterr().out.strip() == reference_markdown().strip()
    assert main(["keys", "hbp_m"]) == 0
    out = capsys.readouterr().out
    assert "## [phases.<name>]" in out and "| `hbp_m` |" in out and "| `dx` |" not in out
    assert main(["keys", "no_such_key"]) == 2

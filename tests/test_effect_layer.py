"""The effect layer (effects/layer.py, registry.py): the State's arrays, travelling, halo and snapshot fields come
from the effects a plan switches on; the passes bind their launch arguments to them by name."""

from scourhpc.effects.registry import DECLARATIONS, field_set
from scourhpc.kernels.passes import make_passes
from scourhpc.plan import resolve
from scourhpc.scene import load_scene


def _fields(name):
    return field_set(resolve(load_scene(name))[0])


def test_a_water_scene_carries_no_sediment_fields():
    f = _fields("dambreak2d")
    assert {"tau_a", "tau_b", "mu_eff", "uvisc"} <= f.full  # the stress form
    # 1-element placeholders: the sediment's fields, the yield flags (all 1 without a yield criterion) and the
    # density's step-start copy (only the mirror-pressure walls overwrite rhod within a step)
    assert not {"conc", "anchor", "anchor_next", "tau_if", "yielded", "yield_next", "rhod0"} & f.full
    assert f.travel == ("posd", "rhod", "pos", "vel", "phase", "id", "mirror")
    assert f.refresh == ("pos", "vel", "acc")
    assert set(f.post_stress) == {"tau_a", "tau_b", "mu_eff"}
    # written within a step before they are read: the State's step arena
    assert {x.name for x in f.step} == {"vel0", "acc", "drho", "tau_a", "tau_b", "nu_dt", "uvisc", "mu_eff"}
    assert [s.key for s in f.snapshots] == ["position", "velocity", "density", "pressure", "phase", "id",
                                            "wall_mirror"]


def test_a_sediment_scene_adds_what_its_effects_declare():
    f = _fields("erodible_dambreak2d")
    assert {"conc", "anchor", "anchor_next", "tau_if"} <= f.full
    assert f.travel[-2:] == ("conc", "anchor")
    assert f.refresh == ("pos", "vel", "yielded", "acc", "anchor")
    assert set(f.post_stress) == {"tau_a", "tau_b", "yielded", "conc", "mu_eff"}  # the MPI exchange mode's copies
    assert {"yielded", "concentration", "plug_anchor"} <= {s.key for s in f.snapshots}


def test_an_artificial_viscosity_plan_has_no_stress_arrays():
    plan = resolve(load_scene("dambreak2d", ['physics.viscosity="artificial"']))[0]
    f = field_set(plan)
    assert not {"tau_a", "tau_b", "mu_eff", "uvisc", "nu_dt"} & f.full
    assert make_passes(plan).stress is None


def test_every_kernel_parameter_names_a_declared_field_or_a_model_constant():
    """Launches bind by name (kernels/passes.py launch): a parameter must be a declared field, a constant of the
    Model or the cell list, or a value the evaluation passes (decide)."""
    declared = {f.name for d in DECLARATIONS for f in d.fields}
    # decide, and the rates pass's halo skip (halos, ghost: kernels/evaluate.py), are passed by the evaluation
    known = declared | {"starts", "grid", "sim", "rows", "jtab", "decide", "halos", "ghost"}
    passes = make_passes(resolve(load_scene("erodible_dambreak2d"))[0])
    for k in (passes.wall_ghosts, passes.stress, passes.rates, passes.plug_anchor, passes.plug_velocity):
        for a in k.adj.args:
            names = set(k.scour_structs[a.label].vars) if a.label in getattr(k, "scour_structs", {}) else {a.label}
            assert names <= known, (k.key, names - known)


def test_plans_that_differ_in_one_effect_compile_to_different_modules():
    """Warp loads a compiled module by its hash. The effects' terms are closures over plan flags; with generic
    (typing.Any) arguments their flags did not reach the hash, and the rates pass of a two-phase plan with the
    interface viscosity was loaded from the cache of the plan without it (its viscous branch missing)."""
    import dataclasses

    plan = resolve(load_scene("erodible_dambreak2d"))[0]
    other = dataclasses.replace(plan, interface_viscosity=False)
    for name in ("rates", "stress"):
        a, b = getattr(make_passes(plan), name), getattr(make_passes(other), name)
        assert a.module.get_module_hash() != b.module.get_module_hash(), name

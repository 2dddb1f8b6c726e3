"""TOML dict -> validated Scene. Each key's type, default and bounds come from its declaration in
scourhpc/params (through Table.take); what is checked here is what relates keys to each other. Every problem
is one SceneError naming the key and the fix."""

from __future__ import annotations

import copy
import math
from typing import Any

from scourhpc.params import SEDIMENT_EFFECTS, TOP_KEYS, SceneError, did_you_mean
from scourhpc.scene.blocks import AXES, check_sizes, fluid_blocks, sampling, wall_probes, walls_of
from scourhpc.scene.table import Table, box
from scourhpc.scene.types import Output, Phase, Physics, Scene, Section, Stability


def _fields(t: Table, ctx: dict[str, Any], kind: str = "") -> dict[str, Any]:
    """Every declared key of the table that applies (to a phase of `kind`), by the dataclass field it lands in;
    each value joins `ctx` under its key's name, for the defaults derived from it."""
    out = {}
    for name, p in t.params.items():
        if p.only and p.only != kind:
            continue
        out[p.lands.split(".", 1)[1]] = ctx[name] = t.take(name)
    return out


def _phases(top: Table) -> list[Phase]:
    ptab = top.get("phases", dict)
    if not ptab:
        raise SceneError("phases: no phase declared; add e.g. [phases.water] with kind = \"liquid\"")
    phases = []
    for i, (pname, pd) in enumerate(ptab.items()):
        t = Table(pd, f"phases.{pname}", "phases.*")
        if "kind" not in pd:  # a misspelt phase name in --set makes a new phase with only that key
            others = [n for n in ptab if n != pname]
            raise SceneError(f"phases.{pname}.kind: missing; add it to [phases.{pname}]"
                             f"{did_you_mean(pname, others).replace('did you mean', 'or did you mean phase')}")
        kind = t.take("kind")
        ph = Phase(name=pname, index=i, **_fields(t, {}, kind))
        t.done(kind)
        phases.append(ph)
    _wetting(phases)
    return phases


def _wetting(phases: list[Phase]) -> None:
    """A drained phase's `wets_to` names a saturated sediment phase that a wetted particle can become without a
    jump: the same mass (rho0) and equation of state (c0, gamma)."""
    by = {p.name: p for p in phases}
    for p in phases:
        if p.kind != "sediment" or not p.wets_to:
            continue
        w = by.get(p.wets_to)
        if p.saturated:
            raise SceneError(f"phases.{p.name}.wets_to: a saturated phase does not wet; set phases.{p.name}.saturated"
                             " = false (drained sand) or remove wets_to")
        if w is None or w.kind != "sediment" or not w.saturated:
            names = [q.name for q in phases if q.kind == "sediment" and q.saturated]
            known = ", ".join(names) or "none"
            raise SceneError(f"phases.{p.name}.wets_to = '{p.wets_to}': not a saturated sediment phase"
                             f"{did_you_mean(p.wets_to, names)}; saturated sediment phases: {known}")
        for key in ("rho0", "c0", "gamma"):
            if getattr(p, key) != getattr(w, key):
                raise SceneError(f"phases.{p.name}.{key} = {getattr(p, key)} differs from phases.{w.name}.{key} = "
                                 f"{getattr(w, key)}: a particle keeps its mass and pressure when it wets, so give "
                                 "both phases the same value")


def _physics(top: Table, phases: list[Phase], has_sed: bool) -> Physics:
    t = Table(top.get("physics", dict, {}), "physics", ctx={"has_sediment": has_sed, "n_phases": len(phases)})
    f = _fields(t, t.ctx)
    t.done()
    sed = {k: f.pop(f"sediment['{k}']") for k in SEDIMENT_EFFECTS}
    for k, v in sed.items():
        if v and not has_sed:
            raise SceneError(f"physics.{k} = true: this scene has no sediment phase to apply it to; remove the key "
                             "or add a [phases.<name>] with kind = \"sediment\"")
    physics = Physics(sediment=sed, **f)
    if physics.interface_viscosity and not (len(phases) > 1 and physics.viscosity == "laminar"):
        raise SceneError("physics.interface_viscosity = true couples two phases in the stress form; it needs two or "
                         "more [phases] and physics.viscosity = \"laminar\" (or remove the key)")
    for p in phases:
        if p.kind == "sediment" and sed["seepage"] and p.permeability == 0.0 and p.d50 == 0.0:
            raise SceneError(f"phases.{p.name}: physics.seepage needs a permeability (hydraulic conductivity, m/s) "
                             "or a d50 (m); give one, or set physics.seepage = false")
    if has_sed and (sed["rheology"] or sed["yield"]) and physics.viscosity != "laminar":
        raise SceneError("physics.viscosity: the sediment rheology needs the stress form; set it to \"laminar\"")
    if any(p.wets_to for p in phases) and physics.viscosity != "laminar":
        raise SceneError("phases.*.wets_to: wetting is decided in the stress pass of the stress form; set "
                         "physics.viscosity = \"laminar\" (or remove wets_to)")
    if physics.gradient_correction and physics.viscosity != "laminar":
        raise SceneError("physics.gradient_correction = true corrects the strain rate of the stress form; it needs "
                         "physics.viscosity = \"laminar\"")
    if physics.les and physics.viscosity != "laminar":
        raise SceneError("physics.les = true needs physics.viscosity = \"laminar\" (LES adds to the stress form)")
    return physics


def _check_bed_map(out: Output, dim: int, phases: list[Phase], dlo, dhi) -> None:
    """output.bed_map needs a horizontal plane (3-D), a bed (a sediment phase) and times (output.profile_times);
    its ranges lie in the domain, lower end first."""
    if not out.bed_map:
        return
    if dim != 3:
        raise SceneError("output.bed_map = true maps the bed over the horizontal plane of a 3-D scene; this scene "
                         "is 2-D (its bed is in profiles.nc): set output.bed_map = false")
    if not any(p.kind == "sediment" for p in phases):
        raise SceneError("output.bed_map = true maps a sediment bed; the scene has no sediment phase: set "
                         "output.bed_map = false")
    if not out.profile_times:
        raise SceneError("output.bed_map = true samples at output.profile_times, which is empty; give the times, "
                         "e.g. output.profile_times = [0.0, ...] (the first is the reference bed of bed_change)")
    for k, ax in ((0, "x"), (1, "y"), (2, "z")):
        r = getattr(out, f"bed_map_{ax}")
        if r is None:
            continue
        if not r[0] < r[1]:
            raise SceneError(f"output.bed_map_{ax} = {list(r)}: give [{ax}0, {ax}1] with {ax}0 < {ax}1")
        if r[0] < dlo[k] or r[1] > dhi[k]:
            raise SceneError(f"output.bed_map_{ax} = {list(r)}: must lie in the domain's [{dlo[k]}, {dhi[k]}]")


def validate(d: dict) -> Scene:
    top = Table(d, "")
    for k in d:
        if k not in TOP_KEYS:
            raise SceneError(f"{k}: unknown table{did_you_mean(k, TOP_KEYS)} (known: {', '.join(TOP_KEYS)})")
    ctx: dict[str, Any] = {}
    s = Table(top.get("scene", dict), "scene", ctx=ctx)
    sc = _fields(s, ctx)
    s.done()
    dim, dx, end_time = sc["dim"], sc["dx"], sc["end_time"]
    ctx["h"] = sc["h_over_dx"] * dx

    dom = Table(top.get("domain", dict), "domain", ctx=ctx)
    dlo, dhi = box(dom, "domain")
    periodic = tuple(dom.take("periodic"))
    for ax in periodic:
        if ax not in AXES[: dim - 1]:
            raise SceneError(f"domain.periodic: '{ax}' is not a horizontal axis; use one of {list(AXES[:dim-1])}")
    open_sides = tuple(dom.take("open"))
    sides_ok = [f"{a}{sgn}" for a in AXES[:dim] for sgn in "-+"]
    for sd in open_sides:
        if sd not in sides_ok:
            raise SceneError(f"domain.open: '{sd}' is not a side; use {', '.join(sides_ok)}")
    dom.done()
    tol = 1e-9 * max(1.0, max(abs(x) for x in dlo + dhi))

    phases = _phases(top)
    fluid = fluid_blocks(top, ctx, [p.name for p in phases], dlo, dhi, tol)
    walls = walls_of(top, ctx, sides_ok, fluid, dlo, dhi, tol)
    gauges, probes, sections = sampling(top, ctx, dlo, dhi, tol)

    o = Table(top.get("output", dict, {}), "output", ctx=ctx)
    out = Output(**_fields(o, ctx))
    out.profile_times = tuple(out.profile_times)
    o.done()
    for tp in out.profile_times:
        if not isinstance(tp, int | float) or not 0 <= tp <= end_time:
            raise SceneError(f"output.profile_times: {tp!r} must be a time in [0, scene.end_time = {end_time}]; to "
                             "stop a scene early use `scourhpc run --end-time T`, which skips the profile times past T")
    _check_bed_map(out, dim, phases, dlo, dhi)
    if out.profile_times and not sections:
        sections = [Section(name="centre", y=math.nan if dim == 2 else 0.5 * (dlo[1] + dhi[1]))]

    physics = _physics(top, phases, any(p.kind == "sediment" for p in phases))
    if sc["integrator"] == "leapfrog" and (physics.sediment["yield"] or physics.sediment["rheology"]):
        raise SceneError("scene.integrator = \"leapfrog\" is for scenes without the sediment's yield criterion and "
                         "rheology (their decision reads the predictor's accelerations); use the default "
                         "\"predictor_corrector\", or set physics.yield = false and physics.rheology = false")
    st = Table(top.get("stability", dict, {}), "stability", ctx=ctx)
    stab = Stability(**_fields(st, ctx))
    st.done()

    probes_w = wall_probes(top, ctx, dlo, dhi, walls, out.gauge_interval, tol)
    check_sizes(dim, dx, sc["h_over_dx"], dlo, dhi, fluid, walls)
    return Scene(**sc, domain_min=dlo, domain_max=dhi, periodic=periodic, open_sides=open_sides, phases=phases,
                 fluid=fluid, walls=walls, gauges=gauges, probes=probes, sections=sections, output=out,
                 physics=physics, stability=stab, wall_probes=probes_w, raw=copy.deepcopy(d))


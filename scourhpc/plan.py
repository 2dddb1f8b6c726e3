"""The effect plan: which physical effects a scene needs, and why. Resolved once from the scene; its
compile-time switches (`Plan`) select the code generated into the interaction passes, so an absent effect is
neither compiled nor executed."""

from __future__ import annotations

from dataclasses import dataclass, fields

from scourhpc.scene import Scene


@dataclass(frozen=True)
class Plan:
    """Compile-time switches of the generated passes (hashable: one compiled variant per distinct plan)."""

    dim: int
    laminar: bool  # Newtonian stress form, eqs. 3.11-3.13 (adds the velocity-gradient pass)
    artificial: bool  # Monaghan artificial viscosity
    delta_sph: bool  # eqs. 3.15-3.17
    delta_hydrostatic: bool  # Fourtakas et al. (2019) hydrostatic correction of the delta-SPH term
    gravity: bool
    periodic_x: bool
    les: bool = False  # Smagorinsky, eq. 3.14
    sediment: bool = False  # a sediment phase with its constitutive law (HBP, eq. 3.35, or Newtonian)
    yield_dp: bool = False  # Drucker-Prager yield, eqs. 3.28-3.30 (unyielded: du/dt = 0)
    pore_pressure: bool = False  # eqs. 3.31-3.34
    rheology: bool = False  # HBP, eq. 3.35
    seepage: bool = False  # eqs. 3.36-3.39
    suspension: bool = False  # eqs. 3.40-3.42
    shifting: bool = False  # Lind/Skillen shifting with the Mokos free-surface treatment, eqs. 3.18-3.19
    background_pressure: bool = False  # a constant p_b added to p in the momentum (eq. 3.5), confined flows
    gradient_correction: bool = False  # velocity gradient of eq. 3.12 corrected by the kernel moment matrix
    interface_viscosity: bool = False  # harmonic-mean viscosity for pairs of two phases (effects/interface_viscosity)
    mirror_boundary: bool = False  # walls take the fluid pressure at their mirror points (effects/mirror_boundary)
    wetting: bool = False  # drained sediment becomes saturated where liquid reaches it (effects/wetting.py)
    leapfrog: bool = False  # one evaluation per step (kernels/leapfrog.py) instead of the predictor-corrector

    @property
    def needs_stress_pass(self) -> bool:
        return self.laminar

    @property
    def interface_traction(self) -> bool:
        """The flow's traction yields the bed's surface (effects/interface_traction.py): where the interface pairs
        carry the shear between phases and the sediment has a yield criterion."""
        return self.interface_viscosity and self.yield_dp


@dataclass
class Effect:
    name: str
    module: str  # the scourhpc.effects module implementing it
    reason: str
    params: dict


def resolve(scene: Scene) -> tuple[Plan, list[Effect]]:
    ph = scene.physics
    effects = [
        Effect("kernel", "kernel", "always: Wendland C2, eq. 2.2", {"h": scene.h, "support": 2 * scene.h}),
        Effect("continuity", "continuity", "always: eq. 3.4", {}),
        Effect("eos", "eos", "always: Tait, eqs. 3.6-3.8, per phase", {}),
        Effect("pressure", "pressure", "always: stress-form momentum, eq. 3.5", {}),
    ]
    mdbc = bool(scene.walls) and ph.boundary == "mdbc"
    if scene.walls and not mdbc:
        effects.append(Effect("boundary", "boundary", f"implied by {len(scene.walls)} wall(s): DBC, section 3.2.2",
                              {"walls": [w.name for w in scene.walls]}))
    if mdbc:
        effects.append(Effect("mirror_boundary", "mirror_boundary", "declared physics.boundary = \"mdbc\": wall "
                              "pressure from the fluid at the mirror points (English et al. 2021)",
                              {"walls": [w.name for w in scene.walls]}))
    gravity = any(g != 0.0 for g in scene.gravity)
    if gravity:
        effects.append(Effect("gravity", "-", "implied by scene.gravity", {"g": list(scene.gravity)}))
    laminar = ph.viscosity == "laminar"
    artificial = ph.viscosity == "artificial"
    if laminar:
        effects.append(Effect("viscosity", "viscosity", "declared physics.viscosity = \"laminar\": eqs. 3.11-3.13",
                              {p.name: p.viscosity for p in scene.phases}))
    if artificial:
        effects.append(Effect("artificial_viscosity", "artificial_viscosity",
                              "declared physics.viscosity = \"artificial\"", {"alpha": ph.artificial_alpha}))
    delta = ph.delta_sph > 0.0
    if delta:
        effects.append(Effect("delta_sph", "delta_sph", "declared physics.delta_sph > 0: eqs. 3.15-3.17, per phase"
                              f" ({ph.delta_sph_variant})", {"delta": ph.delta_sph, "variant": ph.delta_sph_variant}))
    periodic = "x" in scene.periodic
    if periodic:
        effects.append(Effect("periodic_x", "-", "declared domain.periodic = [\"x\"]",
                              {"length": scene.domain_max[0] - scene.domain_min[0]}))
    sed = scene.has_sediment
    sf = ph.sediment
    names = ", ".join(p.name for p in scene.phases if p.kind == "sediment")
    for key, module, what in (("yield", "yield_dp", "Drucker-Prager yield, eqs. 3.28-3.30"),
                              ("pore_pressure", "pore_pressure", "skeleton and pore pressure, eqs. 3.31-3.34"),
                              ("rheology", "rheology", "Herschel-Bulkley-Papanastasiou, eq. 3.35"),
                              ("seepage", "seepage", "Darcy seepage at the yield surface, eqs. 3.36-3.39"),
                              ("suspension", "suspension", "Vand suspension viscosity, eqs. 3.40-3.42")):
        if sf.get(key):
            declared = key in (scene.raw.get("physics") or {})
            why = "declared" if declared else f"implied by sediment phase(s) {names}"
            effects.append(Effect(key, module, f"{why}: {what}", {}))
    if ph.shifting:
        effects.append(Effect("shifting", "shifting", "declared physics.shifting = true: eqs. 3.18-3.19 with the "
                              "free-surface treatment (Mokos 2014)", {"A": ph.shifting_a}))
    if ph.background_pressure > 0.0:
        effects.append(Effect("background_pressure", "pressure", "declared physics.background_pressure > 0: "
                              "p + p_b in eq. 3.5 keeps the total stress compressive (no tensile instability)",
                              {"p_b": ph.background_pressure}))
    if ph.gradient_correction:
        effects.append(Effect("gradient_correction", "gradient_correction", "declared physics.gradient_correction ="
                              " true: strain rate (3.12) exact for linear fields (kernel moment matrix)", {}))
    if ph.interface_viscosity:
        why = "declared" if "interface_viscosity" in (scene.raw.get("physics") or {}) else \
            "implied by the mobile phases " + ", ".join(p.name for p in scene.phases) + " in the stress form"
        effects.append(Effect("interface_viscosity", "interface_viscosity", f"{why}: harmonic-mean viscosity "
                              "across phase interfaces (continuous shear stress; eq. 3.5 within each phase)", {}))
    if ph.interface_viscosity and sf.get("yield"):
        effects.append(Effect("interface_traction", "interface_traction", "implied by interface_viscosity with the "
                              "yield criterion: the other phase's traction on a surface particle against tau_y "
                              "(eq. 3.21)", {}))
    drained = [p for p in scene.phases if p.kind == "sediment" and not p.saturated]
    wetting = any(p.wets_to for p in drained) and ph.viscosity == "laminar"
    if drained:
        effects.append(Effect("drained", "wetting", "declared saturated = false for " + ", ".join(
            p.name for p in drained) + ": no pore water, p_pw = 0 (eq. 3.31: the skeleton carries the load)", {}))
    if wetting:
        effects.append(Effect("wetting", "wetting", "declared wets_to: a drained particle becomes " + ", ".join(
            f"{p.wets_to} ({p.name})" for p in drained if p.wets_to) + " once liquid is within its support", {}))
    if scene.integrator == "leapfrog":
        effects.append(Effect("leapfrog", "-", "declared scene.integrator = \"leapfrog\": kick-drift-kick, one "
                              "evaluation per step (kernels/leapfrog.py)", {}))
    if ph.les:
        effects.append(Effect("les", "les", "declared physics.les = true: Smagorinsky, eq. 3.14", {"cs": ph.les_cs}))
    plan = Plan(les=ph.les, shifting=ph.shifting, sediment=sed, yield_dp=bool(sf.get("yield")),
                pore_pressure=bool(sf.get("pore_pressure")),
                rheology=bool(sf.get("rheology")), seepage=bool(sf.get("seepage")),
                suspension=bool(sf.get("suspension")), dim=scene.dim, laminar=laminar, artificial=artificial,
                delta_sph=delta,
                delta_hydrostatic=delta and ph.delta_sph_variant == "fourtakas" and gravity, gravity=gravity,
                periodic_x=periodic, background_pressure=ph.background_pressure > 0.0,
                gradient_correction=ph.gradient_correction, interface_viscosity=ph.interface_viscosity,
                mirror_boundary=mdbc, wetting=wetting, leapfrog=scene.integrator == "leapfrog")
    return plan, effects


def plan_flags(plan: Plan) -> dict[str, object]:
    return {f.name: getattr(plan, f.name) for f in fields(plan)}

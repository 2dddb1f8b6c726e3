"""The validated scene: dataclasses filled by scourhpc/scene/validate.py. Coordinates are SI metres with the
vertical axis last (y in 2-D, z in 3-D). Each field's key, default, units and check are declared once in
scourhpc/params; a field's comment says only what the declaration cannot."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from scourhpc.params import BY_KEY


def _default(name: str) -> Any:
    return BY_KEY[f"phases.*.{name}"].default


@dataclass
class Phase:
    name: str
    kind: str  # "liquid" | "sediment" | "wall" (walls are added by the builder, not declared)
    index: int
    rho0: float
    viscosity: float  # dynamic viscosity mu [Pa s] (apparent viscosity for sediment, eq. 3.35)
    gamma: float
    c0: float | None  # None = "auto" (eq. 3.8)
    # sediment only (section 3.4); defaults, units and meaning: scourhpc/params/phase_keys.py
    cohesion: float = _default("cohesion")
    friction_angle: float = _default("friction_angle")
    hbp_m: float = _default("hbp_m")
    hbp_n: float = _default("hbp_n")
    max_viscosity: float | None = _default("max_viscosity")
    porosity: float = _default("porosity")
    permeability: float = _default("permeability")
    d50: float = _default("d50")
    suspension_threshold: float = _default("suspension_threshold")
    yield_stress: float | None = _default("yield_stress")
    yield_fit: str = _default("yield_fit")
    saturated: bool = _default("saturated")
    wets_to: str = _default("wets_to")


@dataclass
class Block:
    phase: str
    shape: str  # "box" | "sphere" (a disc in 2-D)
    min: tuple[float, ...] = ()
    max: tuple[float, ...] = ()
    center: tuple[float, ...] = ()
    radius: float = 0.0
    velocity: tuple[float, ...] = ()


@dataclass
class Wall:
    type: str  # "tank" (walls around an inner box) | "box" (solid obstacle)
    min: tuple[float, ...]
    max: tuple[float, ...]
    sides: tuple[str, ...]  # tank faces present, e.g. ("x-", "x+", "y-")
    layers: int  # 0 = enough to cover the kernel support
    name: str = ""
    velocity: tuple[float, ...] = ()  # prescribed (a moving box: a lifted gate); () or zeros = at rest
    active: bool = True  # inactive walls are dropped at validation: every Wall of a Scene is built


@dataclass
class Gauge:
    name: str
    position: tuple[float, ...]  # horizontal coordinates: (x,) in 2-D, (x, y) in 3-D


@dataclass
class Probe:
    name: str
    position: tuple[float, ...]


@dataclass
class WallProbe:
    """A pressure sensor on a wall face (recorders.py WallSensors): the fluid's pressure extrapolated to the face,
    averaged over a disc (3-D) or a segment (2-D) of the sensor's diameter."""
    name: str
    position: tuple[float, ...]  # centre of the sensor, on the wall face
    normal: tuple[float, ...]  # unit normal of the face, pointing into the fluid
    diameter: float  # [m]; 0 = a point sensor
    interval: float  # [s] between samples (its own rate, independent of output.gauge_interval)
    filter_window: float  # [s] of the centred moving average written beside the raw trace; 0 = none
    offset: float  # [m] from the face to the sample points along the normal


@dataclass
class Section:
    name: str
    y: float  # cross-stream position (NaN in 2-D)


@dataclass
class Output:
    gauge_interval: float
    snapshot_interval: float
    profile_times: tuple[float, ...]
    profile_dx: float  # spacing of the profile x grid (0 = dx)
    profile_x: tuple[float, float] | None  # x range of profiles (None = domain)
    bed_map: bool  # write bed.nc (scourhpc/bedmap.py)
    bed_map_dx: float
    bed_map_x: tuple[float, float] | None  # None = domain
    bed_map_y: tuple[float, float] | None  # None = domain
    bed_map_z: tuple[float, float] | None  # None = domain bottom to the highest block top + 4 h
    log_interval: float
    front: bool  # write front_position
    gauge_mode: str  # water level on a line: "column" | "highest" | "depth" (levels.py)


@dataclass
class Physics:
    viscosity: str  # "laminar" | "artificial" | "none"
    artificial_alpha: float
    delta_sph: float  # delta_d of eq. 3.16; 0 switches the effect off
    delta_sph_variant: str  # "fourtakas" (hydrostatic-corrected, default) | "molteni" (eq. 3.17 as printed)
    les: bool
    shifting: bool
    shifting_a: float
    les_cs: float  # Smagorinsky constant (eq. 3.14)
    background_pressure: float  # [Pa] added to p in the momentum equation only (eq. 3.5); 0 = off
    gradient_correction: bool  # strain rate from the moment-corrected velocity gradient (Bonet & Lok 1999)
    interface_viscosity: bool  # harmonic-mean viscosity across phase interfaces (effects/interface_viscosity.py)
    boundary: str  # "dbc" (dynamic boundary particles, paper) | "mdbc" (mirror pressure, effects/mirror_boundary.py)
    sediment: dict[str, bool]  # yield, pore_pressure, rheology, seepage, suspension


@dataclass
class Stability:
    check_every: int  # steps between monitor checks
    density_band: float  # allowed |rho / rho0 - 1| of moving particles
    dt_floor: float  # absolute floor [s]; 0 = 1e-3 of the first step's dt
    energy_growth: float  # allowed growth of kinetic + potential energy, relative to the kinetic energy scale


@dataclass
class Scene:
    name: str
    description: str
    dim: int
    dx: float
    h_over_dx: float
    end_time: float
    gravity: tuple[float, ...]
    courant: float
    integrator: str
    viscous_number: float
    max_velocity: float | None
    domain_min: tuple[float, ...]
    domain_max: tuple[float, ...]
    periodic: tuple[str, ...]
    open_sides: tuple[str, ...]
    phases: list[Phase]
    fluid: list[Block]
    walls: list[Wall]
    gauges: list[Gauge]
    probes: list[Probe]
    sections: list[Section]
    output: Output
    physics: Physics
    stability: Stability = None
    wall_probes: list[WallProbe] = field(default_factory=list)
    raw: dict[str, Any] = field(repr=False, default_factory=dict)

    @property
    def h(self) -> float:
        return self.h_over_dx * self.dx

    @property
    def vertical(self) -> int:
        return self.dim - 1

    def phase(self, name: str) -> Phase:
        for p in self.phases:
            if p.name == name:
                return p
        raise KeyError(name)

    @property
    def has_sediment(self) -> bool:
        return any(p.kind == "sediment" for p in self.phases)

"""Scene files: TOML -> validated dataclasses.

Every problem is reported as one `SceneError` naming the key and the fix; the CLI turns it into exit code 2.
Coordinates are SI metres with the vertical axis last (y in 2-D, z in 3-D).
"""

from __future__ import annotations

import copy
import math
import re
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

AXES = "xyz"


class SceneError(ValueError):
    """Bad scene input: the message names the key and how to fix it."""


# ----------------------------------------------------------------------------------------------- dataclasses
@dataclass
class Phase:
    name: str
    kind: str  # "liquid" | "sediment" | "wall" (walls are added by the builder, not declared)
    index: int
    rho0: float
    viscosity: float  # dynamic viscosity mu [Pa s] (apparent viscosity for sediment, eq. 3.35)
    gamma: float
    c0: float | None  # None = "auto" (eq. 3.8)
    # sediment only (section 3.4)
    cohesion: float = 0.0  # c [Pa]
    friction_angle: float = 0.0  # phi [deg]
    hbp_m: float = 100.0  # Papanastasiou exponential growth m [s]
    hbp_n: float = 1.0  # power-law index n
    max_viscosity: float | None = None  # mu_max [Pa s]: cap of the HBP apparent viscosity (None: uncapped)
    porosity: float = 0.4  # n_r
    permeability: float = 0.0  # k [m/s] hydraulic conductivity (eq. 3.37); 0 = from d50
    d50: float = 0.0  # median grain size [m], for the permeability correlation
    suspension_threshold: float = 0.3  # c_v threshold of eq. 3.42
    yield_stress: float | None = None  # constant tau_y [Pa] instead of Drucker-Prager (HBP/Bingham benchmarks)
    yield_fit: str = "compression"  # DP cone fitted to Mohr-Coulomb: "compression" (eq. 3.29) | "plane_strain"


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
    log_interval: float
    front: bool  # write front_position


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


# --------------------------------------------------------------------------------------- loading helpers
def case_names() -> list[str]:
    return sorted(p.name[:-5] for p in resources.files("scourhpc.cases").iterdir() if p.name.endswith(".toml"))


def case_text(name: str) -> str:
    path = resources.files("scourhpc.cases") / f"{name}.toml"
    if not path.is_file():
        raise SceneError(f"no built-in scene '{name}': choose one of {', '.join(case_names())} or give a path")
    return path.read_text()


def load_scene_dict(name_or_path: str) -> dict:
    """Raw TOML dict of a built-in case (by name) or of a file."""
    p = Path(name_or_path)
    if p.is_dir():
        inside = p / "scene.toml"
        hint = f"give {inside}" if inside.is_file() else "give a .toml file or a built-in scene name (scourhpc cases)"
        raise SceneError(f"scene '{name_or_path}' is a directory, not a scene file; {hint}")
    if p.suffix == ".toml" or p.exists():
        if not p.is_file():
            raise SceneError(f"scene file '{name_or_path}' does not exist")
        try:
            text = p.read_text()
        except (OSError, UnicodeDecodeError) as e:
            raise SceneError(f"scene file '{name_or_path}': cannot read it ({getattr(e, 'strerror', None) or e})") \
                from None
    else:
        text = case_text(name_or_path)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise SceneError(f"{name_or_path}: not valid TOML ({e})") from None


def _parse_value(key: str, text: str) -> Any:
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        pass
    # the README promises TOML literals: a bare word silently taken as a string would hide a typo like `ture`
    if re.fullmatch(r"[A-Za-z_][\w.+:/ -]*", text):
        raise SceneError(f"--set {key}={text}: '{text}' is not a TOML value; strings need quotes, e.g. "
                         f"--set {key}='\"{text}\"'")
    raise SceneError(f"--set {key}={text}: not a TOML value (a number, true/false, \"string\" or [list])")


def apply_overrides(d: dict, sets: list[str]) -> dict:
    """Apply `a.b.c=value` overrides (value a TOML literal); a numeric part indexes an array of tables
    (`fluid.0.max` is the first [[fluid]]). Returns a new dict."""
    out = copy.deepcopy(d)
    for s in sets:
        if "=" not in s:
            raise SceneError(f"--set '{s}': expected KEY=VALUE, e.g. scene.dx=0.01")
        key, text = s.split("=", 1)
        key = key.strip()
        parts = key.split(".")
        if not key or not all(part.strip() for part in parts):
            raise SceneError(f"--set '{s}': the key has an empty part; expected KEY=VALUE, e.g. scene.dx=0.01")
        parts = [part.strip() for part in parts]
        value = _parse_value(key, text.strip())
        node: Any = out
        for depth, part in enumerate(parts):
            here = ".".join(parts[:depth])
            last = depth == len(parts) - 1
            if isinstance(node, list):
                if not part.isdigit() or int(part) >= len(node):
                    n = len(node)
                    which = f"indices 0..{n - 1}" if n else "none to index"
                    raise SceneError(f"--set {key}: {here} is an array of {n} table(s) ({which}); "
                                     f"'{part}' is not one of its indices")
                k: Any = int(part)
            elif isinstance(node, dict):
                k = part
            else:
                raise SceneError(f"--set {key}: {here} is a value ({node!r}), not a table; set {here} itself")
            if last:
                node[k] = value
                break
            nxt = node[k] if isinstance(node, list) else node.get(k)
            if nxt is None:
                nxt = node[k] = {}
            node = nxt
    return out


def load_scene(name_or_path: str, sets: list[str] | None = None) -> Scene:
    return validate(apply_overrides(load_scene_dict(name_or_path), sets or []))


# ------------------------------------------------------------------------------------------- validation
class _Table:
    """Typed access to one TOML table that reports unknown keys and wrong types by their full name."""

    def __init__(self, d: Any, where: str):
        if not isinstance(d, dict):
            raise SceneError(f"{where}: expected a table, got {type(d).__name__}")
        self.d, self.where, self.used = d, where, set()

    def key(self, k: str) -> str:
        return f"{self.where}.{k}" if self.where else k

    def get(self, k: str, kind: type | tuple, default: Any = ..., *, choices: tuple | None = None) -> Any:
        self.used.add(k)
        if k not in self.d:
            if default is ...:
                raise SceneError(f"{self.key(k)}: missing; add it to [{self.where}]")
            return default
        v = self.d[k]
        kinds = kind if isinstance(kind, tuple) else (kind,)
        if float in kinds and isinstance(v, int) and not isinstance(v, bool):
            v = float(v)
        if isinstance(v, bool) and bool not in kinds:
            raise SceneError(f"{self.key(k)}: expected {_kname(kinds)}, got a boolean")
        if not isinstance(v, kinds):
            raise SceneError(f"{self.key(k)}: expected {_kname(kinds)}, got {type(v).__name__} {v!r}")
        if choices is not None and v not in choices:
            raise SceneError(f"{self.key(k)}: '{v}' is not one of {', '.join(map(str, choices))}")
        return v

    def positive(self, k: str, default: Any = ..., *, allow_zero: bool = False) -> float:
        v = self.get(k, float, default)
        if v is None:
            return v
        if not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
            need = ">= 0" if allow_zero else "> 0"
            raise SceneError(f"{self.key(k)} = {v}: must be {need}")
        return v

    def vector(self, k: str, n: int, default: Any = ...) -> tuple[float, ...]:
        v = self.get(k, list, default)
        if v is default and not isinstance(v, list):
            return v
        if len(v) != n or not all(isinstance(x, int | float) and not isinstance(x, bool) for x in v):
            raise SceneError(f"{self.key(k)}: expected a list of {n} numbers (one per axis), got {v!r}")
        if not all(math.isfinite(x) for x in v):
            raise SceneError(f"{self.key(k)}: values must be finite, got {v!r}")
        return tuple(float(x) for x in v)

    def done(self) -> None:
        unknown = sorted(set(self.d) - self.used)
        if unknown:
            known = ", ".join(sorted(self.used))
            raise SceneError(f"{self.key(unknown[0])}: unknown key (known keys here: {known})")


def _kname(kinds: tuple) -> str:
    names = {float: "a number", int: "an integer", str: "a string", bool: "true/false", list: "a list",
             dict: "a table"}
    return " or ".join(names.get(k, k.__name__) for k in kinds)


def _box(t: _Table, dim: int, what: str) -> tuple[tuple[float, ...], tuple[float, ...]]:
    lo, hi = t.vector("min", dim), t.vector("max", dim)
    for a in range(dim):
        if hi[a] <= lo[a]:
            raise SceneError(f"{t.key('max')}: {what} max[{a}] = {hi[a]} must exceed min[{a}] = {lo[a]}")
    return lo, hi


def _inside(lo, hi, dlo, dhi, tol: float) -> bool:
    return all(lo[a] >= dlo[a] - tol and hi[a] <= dhi[a] + tol for a in range(len(lo)))


TOP_KEYS = ("scene", "domain", "phases", "fluid", "walls", "gauges", "probes", "wall_probes", "sections", "output",
            "physics", "stability")
SEDIMENT_EFFECTS = ("yield", "pore_pressure", "rheology", "seepage", "suspension")


MAX_COUNT = 2**31 - 1  # particle ids and cell indices are int32


def _check_sizes(dim: int, dx: float, h_over_dx: float, dlo, dhi, fluid: list[Block], walls: list[Wall]) -> None:
    """Refuse scenes whose particles or cells overflow int32 before anything is allocated (a typo in dx or in
    the domain would otherwise hang `check` building billions of particles)."""
    def cells(lo, hi) -> float:
        return math.prod(max(hi[a] - lo[a], 0.0) / dx for a in range(dim))

    n = sum(cells(b.min, b.max) * (math.pi / 4 if b.shape == "sphere" else 1.0) for b in fluid)
    for w in walls:
        t = (w.layers or math.ceil(2.0 * h_over_dx)) * dx
        lo = [w.min[a] - (t if f"{AXES[a]}-" in w.sides else 0.0) for a in range(dim)]
        hi = [w.max[a] + (t if f"{AXES[a]}+" in w.sides else 0.0) for a in range(dim)]
        n += cells(lo, hi) - (cells(w.min, w.max) if w.type == "tank" else 0.0)
    if n > MAX_COUNT:
        raise SceneError(f"scene.dx = {dx:g}: the scene would hold ~{n:.3g} particles, more than the {MAX_COUNT} "
                         "a run can index; increase scene.dx or shrink the fluid blocks and walls")
    h = h_over_dx * dx
    ncell = math.prod(math.ceil((dhi[a] - dlo[a]) / h) for a in range(dim))
    if ncell > MAX_COUNT:
        raise SceneError(f"domain: {ncell:.3g} cells of h = {h:g} m, more than the {MAX_COUNT} a run can index; "
                         "shrink [domain] to the walls and fluid, or increase scene.dx")


def validate(d: dict) -> Scene:  # noqa: C901 - one linear pass over the file's tables
    top = _Table(d, "")
    for k in d:
        if k not in TOP_KEYS:
            raise SceneError(f"{k}: unknown table (known: {', '.join(TOP_KEYS)})")
    s = _Table(top.get("scene", dict), "scene")
    name = s.get("name", str)
    description = s.get("description", str, "")
    dim = s.get("dim", int, choices=(2, 3))
    dx = s.positive("dx")
    h_over_dx = s.positive("h_over_dx", 1.5)
    if not 1.0 <= h_over_dx <= 3.0:
        raise SceneError(f"scene.h_over_dx = {h_over_dx}: use a value in [1, 3] (1.2-2 is usual)")
    end_time = s.positive("end_time")
    gdefault = [0.0] * (dim - 1) + [-9.81]
    gravity = s.vector("gravity", dim, gdefault) if "gravity" in s.d else tuple(gdefault)
    s.used.add("gravity")
    courant = s.positive("courant", 0.3)
    if courant > 1.0:
        raise SceneError(f"scene.courant = {courant}: must be <= 1 (0.3 is the paper's value)")
    viscous_number = s.positive("viscous_number", 0.125)
    vmax = s.get("max_velocity", (float, str), "auto")
    if isinstance(vmax, str):
        if vmax != "auto":
            raise SceneError(f"scene.max_velocity = '{vmax}': give a speed in m/s or \"auto\"")
        vmax = None
    elif vmax <= 0:
        raise SceneError(f"scene.max_velocity = {vmax}: must be > 0")
    s.done()

    dom = _Table(top.get("domain", dict), "domain")
    dlo, dhi = _box(dom, dim, "domain")
    periodic = tuple(dom.get("periodic", list, []))
    for ax in periodic:
        if ax not in AXES[: dim - 1]:
            raise SceneError(f"domain.periodic: '{ax}' is not a horizontal axis; use one of {list(AXES[:dim-1])}")
    open_sides = tuple(dom.get("open", list, []))
    sides_ok = [f"{a}{sgn}" for a in AXES[:dim] for sgn in "-+"]
    for sd in open_sides:
        if sd not in sides_ok:
            raise SceneError(f"domain.open: '{sd}' is not a side; use {', '.join(sides_ok)}")
    dom.done()
    tol = 1e-9 * max(1.0, max(abs(x) for x in dlo + dhi))

    # phases
    ptab = top.get("phases", dict)
    if not ptab:
        raise SceneError("phases: no phase declared; add e.g. [phases.water] with kind = \"liquid\"")
    phases: list[Phase] = []
    for i, (pname, pd) in enumerate(ptab.items()):
        t = _Table(pd, f"phases.{pname}")
        kind = t.get("kind", str, choices=("liquid", "sediment"))
        rho0 = t.positive("rho0")
        mu = t.positive("viscosity", allow_zero=True)
        gamma = t.get("gamma", float, 7.0)
        if not 1.0 <= gamma <= 7.0:
            raise SceneError(f"phases.{pname}.gamma = {gamma}: the polytropic index must lie in [1, 7]")
        c0 = t.get("c0", (float, str), "auto")
        if isinstance(c0, str):
            if c0 != "auto":
                raise SceneError(f"phases.{pname}.c0 = '{c0}': give a speed in m/s or \"auto\" (eq. 3.8)")
            c0 = None
        elif c0 <= 0:
            raise SceneError(f"phases.{pname}.c0 = {c0}: the speed of sound must be > 0")
        ph = Phase(name=pname, kind=kind, index=i, rho0=rho0, viscosity=mu, gamma=gamma, c0=c0)
        if kind == "sediment":
            ph.cohesion = t.positive("cohesion", 0.0, allow_zero=True)
            ph.yield_stress = t.get("yield_stress", float, None)
            if ph.yield_stress is not None and ph.yield_stress < 0:
                raise SceneError(f"phases.{pname}.yield_stress = {ph.yield_stress}: must be >= 0 Pa")
            ph.friction_angle = t.get("friction_angle", float, 30.0)
            if not 0.0 < ph.friction_angle < 90.0:
                raise SceneError(f"phases.{pname}.friction_angle = {ph.friction_angle}: must lie in (0, 90) deg")
            ph.yield_fit = t.get("yield_fit", str, "compression", choices=("compression", "plane_strain"))
            ph.hbp_m = t.positive("hbp_m", 100.0)
            ph.hbp_n = t.positive("hbp_n", 1.0)
            ph.max_viscosity = t.get("max_viscosity", float, None)
            if ph.max_viscosity is not None and not ph.max_viscosity > 0.0:
                raise SceneError(f"phases.{pname}.max_viscosity = {ph.max_viscosity}: the cap of the apparent "
                                 "viscosity must be > 0 Pa s (or remove the key for no cap)")
            ph.porosity = t.get("porosity", float, 0.4)
            if not 0.0 < ph.porosity < 1.0:
                raise SceneError(f"phases.{pname}.porosity = {ph.porosity}: must lie in (0, 1)")
            ph.permeability = t.positive("permeability", 0.0, allow_zero=True)
            ph.d50 = t.positive("d50", 0.0, allow_zero=True)
            ph.suspension_threshold = t.get("suspension_threshold", float, 0.3)
            if not 0.0 < ph.suspension_threshold <= 0.3:
                raise SceneError(
                    f"phases.{pname}.suspension_threshold = {ph.suspension_threshold}: must lie in (0, 0.3], "
                    "the validity range of Vand's law (eq. 3.42)")
        t.done()
        phases.append(ph)
    if not any(p.kind == "liquid" for p in phases) and not any(p.kind == "sediment" for p in phases):
        raise SceneError("phases: declare at least one liquid or sediment phase")
    pnames = [p.name for p in phases]

    def vel(t: _Table) -> tuple[float, ...]:
        return t.vector("velocity", dim, [0.0] * dim) if "velocity" in t.d else (0.0,) * dim

    fluid: list[Block] = []
    flist = top.get("fluid", list, [])
    if not flist:
        raise SceneError("fluid: no fluid block; add a [[fluid]] table with phase, min and max")
    for i, fd in enumerate(flist):
        t = _Table(fd, f"fluid[{i}]")
        phase = t.get("phase", str)
        if phase not in pnames:
            raise SceneError(f"fluid[{i}].phase = '{phase}': no such phase; declared: {', '.join(pnames)}")
        shape = t.get("shape", str, "box", choices=("box", "sphere"))
        if shape == "box":
            lo, hi = _box(t, dim, "fluid block")
            b = Block(phase=phase, shape=shape, min=lo, max=hi, velocity=vel(t))
        else:
            c = t.vector("center", dim)
            r = t.positive("radius")
            b = Block(phase=phase, shape=shape, center=c, radius=r, velocity=vel(t),
                      min=tuple(x - r for x in c), max=tuple(x + r for x in c))
        t.used.add("velocity")
        t.done()
        if not _inside(b.min, b.max, dlo, dhi, tol):
            raise SceneError(f"fluid[{i}]: block {b.min}..{b.max} lies outside the domain {dlo}..{dhi}; "
                             "enlarge [domain] or move the block")
        if 2.0 * min(b.max[a] - b.min[a] for a in range(dim)) < dx:
            raise SceneError(f"fluid[{i}]: block thinner than dx/2 = {dx/2}; enlarge it or reduce scene.dx")
        fluid.append(b)

    walls: list[Wall] = []
    for i, wd in enumerate(top.get("walls", list, [])):
        t = _Table(wd, f"walls[{i}]")
        wtype = t.get("type", str, choices=("tank", "box"))
        lo, hi = _box(t, dim, "wall")
        sides_default = [f"{a}{sgn}" for a in AXES[: dim - 1] for sgn in "-+"] + [f"{AXES[dim-1]}-"]
        sides = tuple(t.get("sides", list, sides_default)) if wtype == "tank" else ()
        for sd in sides:
            if sd not in sides_ok:
                raise SceneError(f"walls[{i}].sides: '{sd}' is not a side; use {', '.join(sides_ok)}")
        layers = t.get("layers", int, 0)
        if layers < 0:
            raise SceneError(f"walls[{i}].layers = {layers}: must be >= 0 (0 = cover the kernel support)")
        wname = t.get("name", str, f"{wtype}{i}")
        t.done()
        w = Wall(type=wtype, min=lo, max=hi, sides=sides, layers=layers, name=wname)
        nl = layers or math.ceil(2.0 * h_over_dx)
        t_lo = tuple(lo[a] - (nl * dx if f"{AXES[a]}-" in sides else 0.0) for a in range(dim))
        t_hi = tuple(hi[a] + (nl * dx if f"{AXES[a]}+" in sides else 0.0) for a in range(dim))
        if not _inside(t_lo, t_hi, dlo, dhi, tol + dx * 0.5):
            raise SceneError(f"walls[{i}] ({wname}): its particles (with {nl} layers of dx) reach outside the "
                             f"domain {dlo}..{dhi}; enlarge [domain]")
        walls.append(w)
    # fluid must not overlap solid walls: tank walls lie outside the inner box, box obstacles inside theirs
    for i, b in enumerate(fluid):
        for w in walls:
            if w.type == "box":
                overlap = all(b.min[a] < w.max[a] - 1e-12 and b.max[a] > w.min[a] + 1e-12 for a in range(dim))
                if overlap and b.shape == "box":
                    raise SceneError(f"fluid[{i}] overlaps the solid box '{w.name}'; the fluid is cut around "
                                     "obstacles only if you split the block: move or split fluid[{i}]")
            else:
                for a in range(dim):
                    lo_side, hi_side = f"{AXES[a]}-", f"{AXES[a]}+"
                    if (lo_side in w.sides and b.min[a] < w.min[a] - 1e-9) or (
                            hi_side in w.sides and b.max[a] > w.max[a] + 1e-9):
                        raise SceneError(f"fluid[{i}] crosses the wall of tank '{w.name}' on side "
                                         f"{lo_side if b.min[a] < w.min[a] else hi_side}; keep fluid inside "
                                         f"{w.min}..{w.max}")

    gauges = []
    for i, gd in enumerate(top.get("gauges", list, [])):
        t = _Table(gd, f"gauges[{i}]")
        g = Gauge(name=t.get("name", str, f"G{i+1}"), position=t.vector("position", dim - 1))
        t.done()
        gauges.append(g)
    probes = []
    for i, pd in enumerate(top.get("probes", list, [])):
        t = _Table(pd, f"probes[{i}]")
        p = Probe(name=t.get("name", str, f"P{i+1}"), position=t.vector("position", dim))
        t.done()
        if not _inside(p.position, p.position, dlo, dhi, tol):
            raise SceneError(f"probes[{i}] ({p.name}) at {p.position} is outside the domain; move it")
        probes.append(p)
    for what, items in (("gauges", gauges), ("probes", probes)):
        names = [x.name for x in items]
        if len(set(names)) != len(names):
            raise SceneError(f"{what}: names must be unique, got {names}")
    sections = []
    for i, sd in enumerate(top.get("sections", list, [])):
        t = _Table(sd, f"sections[{i}]")
        y = t.get("y", float, math.nan if dim == 2 else ...)
        sections.append(Section(name=t.get("name", str, f"S{i+1}"), y=y))
        t.done()

    o = _Table(top.get("output", dict, {}), "output")
    out = Output(
        gauge_interval=o.positive("gauge_interval", end_time / 100),
        snapshot_interval=o.positive("snapshot_interval", end_time / 10),
        profile_times=tuple(o.get("profile_times", list, [])),
        profile_dx=o.positive("profile_dx", 0.0, allow_zero=True),
        profile_x=None,
        log_interval=o.positive("log_interval", 5.0),
        front=o.get("front_position", bool, False),
    )
    if "profile_x" in o.d:
        out.profile_x = o.vector("profile_x", 2)
    o.used.add("profile_x")
    o.done()
    for tp in out.profile_times:
        if not isinstance(tp, int | float) or not 0 <= tp <= end_time:
            raise SceneError(f"output.profile_times: {tp!r} must be a time in [0, scene.end_time = {end_time}]; to "
                             "stop a scene early use `scourhpc run --end-time T`, which skips the profile times past T")
    if out.profile_times and not sections:
        sections = [Section(name="centre", y=math.nan if dim == 2 else 0.5 * (dlo[1] + dhi[1]))]

    has_sed = any(p.kind == "sediment" for p in phases)
    ph = _Table(top.get("physics", dict, {}), "physics")
    sed_flags = {}
    for k in SEDIMENT_EFFECTS:
        v = ph.get(k, bool, has_sed)
        if v and not has_sed:
            raise SceneError(f"physics.{k} = true: this scene has no sediment phase to apply it to; remove the key "
                             "or add a [phases.<name>] with kind = \"sediment\"")
        sed_flags[k] = v
    visc = ph.get("viscosity", str, "laminar", choices=("laminar", "artificial", "none"))
    multi = len(phases) > 1 and visc == "laminar"
    interface = ph.get("interface_viscosity", bool, multi)
    if interface and not multi:
        raise SceneError("physics.interface_viscosity = true couples two phases in the stress form; it needs two or "
                         "more [phases] and physics.viscosity = \"laminar\" (or remove the key)")
    physics = Physics(
        viscosity=visc,
        artificial_alpha=ph.positive("artificial_alpha", 0.01),
        delta_sph=ph.positive("delta_sph", 0.1, allow_zero=True),
        delta_sph_variant=ph.get("delta_sph_variant", str, "fourtakas", choices=("fourtakas", "molteni")),
        les=ph.get("les", bool, False),
        shifting=ph.get("shifting", bool, False),
        shifting_a=ph.positive("shifting_a", 2.0),
        les_cs=ph.positive("les_cs", 0.12),
        background_pressure=ph.positive("background_pressure", 0.0, allow_zero=True),
        gradient_correction=ph.get("gradient_correction", bool, False),
        interface_viscosity=interface,
        boundary=ph.get("boundary", str, "dbc", choices=("dbc", "mdbc")),
        sediment=sed_flags,
    )
    ph.done()
    for p in phases:
        if p.kind == "sediment" and sed_flags["seepage"] and p.permeability == 0.0 and p.d50 == 0.0:
            raise SceneError(f"phases.{p.name}: physics.seepage needs a permeability (hydraulic conductivity, m/s) "
                             "or a "
                             "d50 (m); give one, or set physics.seepage = false")
    if has_sed and (sed_flags["rheology"] or sed_flags["yield"]) and physics.viscosity != "laminar":
        raise SceneError("physics.viscosity: the sediment rheology needs the stress form; set it to \"laminar\"")
    if physics.gradient_correction and physics.viscosity != "laminar":
        raise SceneError("physics.gradient_correction = true corrects the strain rate of the stress form; it needs "
                         "physics.viscosity = \"laminar\"")
    if physics.les and physics.viscosity != "laminar":
        raise SceneError("physics.les = true needs physics.viscosity = \"laminar\" (LES adds to the stress form)")

    st = _Table(top.get("stability", dict, {}), "stability")
    stab = Stability(check_every=st.get("check_every", int, 20), density_band=st.positive("density_band", 0.2),
                     dt_floor=st.positive("dt_floor", 0.0, allow_zero=True),
                     energy_growth=st.positive("energy_growth", 0.5))
    st.done()
    if stab.check_every < 1:
        raise SceneError(f"stability.check_every = {stab.check_every}: must be >= 1 step")

    wall_probes = _wall_probes(top, dim, dx, h_over_dx, dlo, dhi, walls, out.gauge_interval, tol)
    _check_sizes(dim, dx, h_over_dx, dlo, dhi, fluid, walls)
    return Scene(wall_probes=wall_probes, stability=stab, name=name, description=description, dim=dim, dx=dx,
                 h_over_dx=h_over_dx,
                 end_time=end_time,
                 gravity=gravity, courant=courant, viscous_number=viscous_number, max_velocity=vmax,
                 domain_min=dlo, domain_max=dhi, periodic=periodic, open_sides=open_sides, phases=phases,
                 fluid=fluid, walls=walls, gauges=gauges, probes=probes, sections=sections, output=out,
                 physics=physics, raw=copy.deepcopy(d))


def wall_faces(walls: list[Wall], dim: int) -> list[tuple[str, int, float, tuple[float, ...], tuple[float, ...], int]]:
    """The faces the fluid sees: (wall name, axis, plane coordinate, face min, face max, sign of the normal into
    the fluid). A tank's side faces inwards, a solid box's faces outwards."""
    faces = []
    for w in walls:
        for a in range(dim):
            for sgn, end in (("-", w.min[a]), ("+", w.max[a])):
                if w.type == "tank" and f"{AXES[a]}{sgn}" not in w.sides:
                    continue
                into = (1 if sgn == "-" else -1) * (1 if w.type == "tank" else -1)
                faces.append((w.name, a, end, w.min, w.max, into))
    return faces


def _wall_probes(top: _Table, dim: int, dx: float, h_over_dx: float, dlo, dhi, walls: list[Wall],
                 gauge_interval: float, tol: float) -> list[WallProbe]:
    """[[wall_probes]]: each must sit on a wall face (within dx/2 of its plane, inside its extent) with its
    normal pointing into the fluid, so a typo in a coordinate is an error here, not a trace of zeros."""
    out: list[WallProbe] = []
    faces = wall_faces(walls, dim)
    for i, wd in enumerate(top.get("wall_probes", list, [])):
        t = _Table(wd, f"wall_probes[{i}]")
        name = t.get("name", str, f"W{i+1}")
        where = f"wall_probes[{i}]"
        pos = t.vector("position", dim)
        nrm = t.vector("normal", dim)
        diameter = t.positive("diameter", 0.0, allow_zero=True)
        interval = t.positive("interval", gauge_interval)
        window = t.positive("filter_window", 0.0, allow_zero=True)
        offset = t.positive("offset", h_over_dx * dx)
        t.done()
        norm = math.sqrt(sum(x * x for x in nrm))
        if norm == 0.0:
            raise SceneError(f"{where}.normal = {list(nrm)} ({name}): the zero vector has no direction; give the "
                             "face's normal pointing into the fluid, e.g. [-1.0, 0.0] on a downstream wall")
        nrm = tuple(x / norm for x in nrm)
        if not _inside(pos, pos, dlo, dhi, tol):
            raise SceneError(f"{where}.position = {list(pos)} ({name}) is outside the domain {dlo}..{dhi}; move it "
                             "onto a wall face")
        on = [f for f in faces if abs(pos[f[1]] - f[2]) <= 0.5 * dx + tol
              and all(f[3][b] - tol <= pos[b] <= f[4][b] + tol for b in range(dim) if b != f[1])]
        if not on:
            raise SceneError(f"{where}.position = {list(pos)} ({name}) is on no wall face (none within dx/2 = "
                             f"{0.5 * dx:g} m); put it on a face of a [[walls]] entry, e.g. x = the tank's max[0] "
                             "for its x+ side")
        half = 0.5 * diameter
        if not any(all(f[3][b] - tol <= pos[b] - half and pos[b] + half <= f[4][b] + tol for b in range(dim)
                       if b != f[1]) for f in on):
            raise SceneError(f"{where}.diameter = {diameter:g} m ({name}): the sensor reaches past the edge of its "
                             "face; move its centre at least diameter/2 from the edge or make it smaller")
        if not any(nrm[f[1]] * f[5] > 0.9 for f in on):
            want = ", ".join(f"{'+' if f[5] > 0 else '-'}{AXES[f[1]]} ({f[0]})" for f in on)
            raise SceneError(f"{where}.normal = {list(nrm)} ({name}) does not point into the fluid from its face; use "
                             f"the unit vector along {want}")
        if window and window < 2.0 * interval:
            raise SceneError(f"{where}.filter_window = {window:g} s ({name}) averages fewer than 2 samples of interval "
                             f"{interval:g} s; make it >= {2.0 * interval:g} s or 0 (no filtered trace)")
        tip = tuple(pos[a] + nrm[a] * offset for a in range(dim))
        if not _inside(tip, tip, dlo, dhi, tol):
            raise SceneError(f"{where}.offset = {offset:g} m ({name}) puts its sample points outside the domain; "
                             "reduce it")
        out.append(WallProbe(name=name, position=pos, normal=nrm, diameter=diameter, interval=interval,
                             filter_window=window, offset=offset))
    names = [w.name for w in out]
    if len(set(names)) != len(names):
        raise SceneError(f"wall_probes: names must be unique, got {names}")
    return out

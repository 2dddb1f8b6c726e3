"""The arrays of tables of a scene: fluid blocks, walls, gauges, probes, sections and wall probes, with the
checks that place them in the domain and against each other."""

from __future__ import annotations

import math
from typing import Any

from scourhpc.params import SceneError, did_you_mean
from scourhpc.scene.table import Table, box, inside
from scourhpc.scene.types import Block, Gauge, Probe, Section, Wall, WallProbe

AXES = "xyz"


def _tables(top: Table, name: str) -> list:
    return top.get(name, list, [])


def fluid_blocks(top: Table, ctx: dict[str, Any], pnames: list[str], dlo, dhi, tol: float) -> list[Block]:
    dim, dx = ctx["dim"], ctx["dx"]
    fluid: list[Block] = []
    flist = _tables(top, "fluid")
    if not flist:
        raise SceneError("fluid: no fluid block; add a [[fluid]] table with phase, min and max")
    for i, fd in enumerate(flist):
        t = Table(fd, f"fluid[{i}]", "fluid[]", ctx)
        phase = t.take("phase")
        if phase not in pnames:
            raise SceneError(f"fluid[{i}].phase = '{phase}': no such phase{did_you_mean(phase, pnames)}; declared: "
                             f"{', '.join(pnames)}")
        shape = t.take("shape")
        if shape == "box":
            lo, hi = box(t, "fluid block")
            b = Block(phase=phase, shape=shape, min=lo, max=hi, velocity=t.take("velocity"))
        else:
            c, r = t.take("center"), t.take("radius")
            b = Block(phase=phase, shape=shape, center=c, radius=r, velocity=t.take("velocity"),
                      min=tuple(x - r for x in c), max=tuple(x + r for x in c))
        t.done()
        if not inside(b.min, b.max, dlo, dhi, tol):
            raise SceneError(f"fluid[{i}]: block {b.min}..{b.max} lies outside the domain {dlo}..{dhi}; "
                             "enlarge [domain] or move the block")
        if 2.0 * min(b.max[a] - b.min[a] for a in range(dim)) < dx:
            raise SceneError(f"fluid[{i}]: block thinner than dx/2 = {dx/2}; enlarge it or reduce scene.dx")
        fluid.append(b)
    return fluid


def walls_of(top: Table, ctx: dict[str, Any], sides_ok: list[str], fluid: list[Block], dlo, dhi,
             tol: float) -> list[Wall]:
    dim, dx, h_over_dx = ctx["dim"], ctx["dx"], ctx["h_over_dx"]
    walls: list[Wall] = []
    for i, wd in enumerate(_tables(top, "walls")):
        t = Table(wd, f"walls[{i}]", "walls[]", {**ctx, "index": i})
        wtype = t.ctx["type"] = t.take("type")
        lo, hi = box(t, "wall")
        sides = tuple(t.take("sides")) if wtype == "tank" else ()
        for sd in sides:
            if sd not in sides_ok:
                raise SceneError(f"walls[{i}].sides: '{sd}' is not a side; use {', '.join(sides_ok)}")
        layers, wname = t.take("layers"), t.take("name")
        velocity, active = tuple(t.take("velocity")), t.take("active")
        t.done()
        if not active:
            continue
        if wtype == "tank" and any(v != 0.0 for v in velocity):
            raise SceneError(f"walls[{i}] ({wname}): a tank does not move; give the velocity to a box wall (a gate)")
        w = Wall(type=wtype, min=lo, max=hi, sides=sides, layers=layers, name=wname, velocity=velocity)
        nl = layers or math.ceil(2.0 * h_over_dx)
        t_lo = tuple(lo[a] - (nl * dx if f"{AXES[a]}-" in sides else 0.0) for a in range(dim))
        t_hi = tuple(hi[a] + (nl * dx if f"{AXES[a]}+" in sides else 0.0) for a in range(dim))
        if not inside(t_lo, t_hi, dlo, dhi, tol + dx * 0.5):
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
                    # a side's wall lies over the tank's extent on the other axes: a block beside the tank (a
                    # reservoir joining a flume) does not cross it
                    if not all(b.min[o] < w.max[o] - 1e-9 and b.max[o] > w.min[o] + 1e-9
                               for o in range(dim) if o != a):
                        continue
                    lo_side, hi_side = f"{AXES[a]}-", f"{AXES[a]}+"
                    if (lo_side in w.sides and b.min[a] < w.min[a] - 1e-9) or (
                            hi_side in w.sides and b.max[a] > w.max[a] + 1e-9):
                        raise SceneError(f"fluid[{i}] crosses the wall of tank '{w.name}' on side "
                                         f"{lo_side if b.min[a] < w.min[a] else hi_side}; keep fluid inside "
                                         f"{w.min}..{w.max}")
    return walls


def sampling(top: Table, ctx: dict[str, Any], dlo, dhi,
             tol: float) -> tuple[list[Gauge], list[Probe], list[Section]]:
    gauges = []
    for i, gd in enumerate(_tables(top, "gauges")):
        t = Table(gd, f"gauges[{i}]", "gauges[]", {**ctx, "index": i})
        gauges.append(Gauge(name=t.take("name"), position=t.take("position")))
        t.done()
    probes = []
    for i, pd in enumerate(_tables(top, "probes")):
        t = Table(pd, f"probes[{i}]", "probes[]", {**ctx, "index": i})
        p = Probe(name=t.take("name"), position=t.take("position"))
        t.done()
        if not inside(p.position, p.position, dlo, dhi, tol):
            raise SceneError(f"probes[{i}] ({p.name}) at {p.position} is outside the domain; move it")
        probes.append(p)
    for what, items in (("gauges", gauges), ("probes", probes)):
        names = [x.name for x in items]
        if len(set(names)) != len(names):
            raise SceneError(f"{what}: names must be unique, got {names}")
    sections = []
    for i, sd in enumerate(_tables(top, "sections")):
        t = Table(sd, f"sections[{i}]", "sections[]", {**ctx, "index": i})
        y = t.take("y")
        sections.append(Section(name=t.take("name"), y=y))
        t.done()
    return gauges, probes, sections


MAX_COUNT = 2**31 - 1  # particle ids and cell indices are int32


def check_sizes(dim: int, dx: float, h_over_dx: float, dlo, dhi, fluid: list[Block], walls: list[Wall]) -> None:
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


def wall_probes(top: Table, ctx: dict[str, Any], dlo, dhi, walls: list[Wall], gauge_interval: float,
                tol: float) -> list[WallProbe]:
    """[[wall_probes]]: each must sit on a wall face (within dx/2 of its plane, inside its extent) with its
    normal pointing into the fluid, so a typo in a coordinate is an error here, not a trace of zeros."""
    dim, dx = ctx["dim"], ctx["dx"]
    ctx = {**ctx, "gauge_interval": gauge_interval}
    out: list[WallProbe] = []
    faces = wall_faces(walls, dim)
    for i, wd in enumerate(top.get("wall_probes", list, [])):
        t = Table(wd, f"wall_probes[{i}]", "wall_probes[]", {**ctx, "index": i})
        name = t.take("name")
        where = f"wall_probes[{i}]"
        pos, nrm, diameter = t.take("position"), t.take("normal"), t.take("diameter")
        interval, window, offset = t.take("interval"), t.take("filter_window"), t.take("offset")
        t.done()
        norm = math.sqrt(sum(x * x for x in nrm))
        if norm == 0.0:
            raise SceneError(f"{where}.normal = {list(nrm)} ({name}): the zero vector has no direction; give the "
                             "face's normal pointing into the fluid, e.g. [-1.0, 0.0] on a downstream wall")
        nrm = tuple(x / norm for x in nrm)
        if not inside(pos, pos, dlo, dhi, tol):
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
        if not inside(tip, tip, dlo, dhi, tol):
            raise SceneError(f"{where}.offset = {offset:g} m ({name}) puts its sample points outside the domain; "
                             "reduce it")
        out.append(WallProbe(name=name, position=pos, normal=nrm, diameter=diameter, interval=interval,
                             filter_window=window, offset=offset))
    names = [w.name for w in out]
    if len(set(names)) != len(names):
        raise SceneError(f"wall_probes: names must be unique, got {names}")
    return out

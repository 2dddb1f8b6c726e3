"""Keys of the arrays of tables: [[fluid]], [[walls]], [[gauges]], [[probes]], [[sections]], [[wall_probes]]."""

from __future__ import annotations

import math

from scourhpc.params.core import NON_NEGATIVE, POSITIVE, REQUIRED, Derived, Param, Range


def _sides(c: dict) -> list[str]:
    dim = c["dim"]
    return [f"{a}{sgn}" for a in "xyz"[: dim - 1] for sgn in "-+"] + [f"{'xyz'[dim - 1]}-"]


def _named(prefix: str) -> Derived:
    return Derived(f"{prefix}<n> (n from 1)", lambda c: f"{prefix}{c['index'] + 1}")


BLOCKS: list[Param] = [
    Param("fluid[].phase", str, REQUIRED, "", "the phase the block is filled with", "Block.phase", sweep=False),
    Param("fluid[].shape", str, "box", "", "box, or sphere (a disc in 2-D)", "Block.shape",
          choices=("box", "sphere"), sweep=False),
    Param("fluid[].min", list, REQUIRED, "m", "lower corner (box)", "Block.min", length="dim"),
    Param("fluid[].max", list, REQUIRED, "m", "upper corner (box)", "Block.max", length="dim"),
    Param("fluid[].center", list, REQUIRED, "m", "centre (sphere)", "Block.center", length="dim"),
    Param("fluid[].radius", float, REQUIRED, "m", "radius (sphere)", "Block.radius", POSITIVE),
    Param("fluid[].velocity", list, Derived("zero", lambda c: (0.0,) * c["dim"]), "m s-1", "initial velocity",
          "Block.velocity", length="dim"),
    Param("walls[].type", str, REQUIRED, "", "tank (walls around an inner box) or box (solid obstacle)",
          "Wall.type", choices=("tank", "box"), sweep=False),
    Param("walls[].min", list, REQUIRED, "m", "lower corner of the tank's inside or of the box", "Wall.min",
          length="dim"),
    Param("walls[].max", list, REQUIRED, "m", "upper corner", "Wall.max", length="dim"),
    Param("walls[].sides", list, Derived("all but the top", _sides), "", "tank faces present, e.g. [\"x-\", \"y-\"]",
          "Wall.sides", sweep=False),
    Param("walls[].layers", int, 0, "1", "particle layers of a tank (0 = enough to cover the kernel support); of a "
          "box: 0 = solid, n = a shell of n layers", "Wall.layers",
          Range(0, say="must be >= 0 (0 = cover the kernel support)")),
    Param("walls[].velocity", list, Derived("zero", lambda c: (0.0,) * c["dim"]), "m s-1",
          "prescribed velocity of a box wall from t = 0 (a gate lifted at that speed); its particles leave the run "
          "once past the domain", "Wall.velocity", length="dim"),
    Param("walls[].active", bool, True, "", "false: the wall is not built (a gate that `--set walls.<n>.active=true` "
          "puts in)", "Wall.active", sweep=False),
    Param("walls[].name", str, Derived("<type><index> (index from 0)", lambda c: f"{c['type']}{c['index']}"), "",
          "name in outputs and messages", "Wall.name", sweep=False),
    Param("gauges[].name", str, _named("G"), "", "name of the water-level gauge", "Gauge.name", sweep=False),
    Param("gauges[].position", list, REQUIRED, "m", "horizontal position: (x) in 2-D, (x, y) in 3-D",
          "Gauge.position", length="dim-1"),
    Param("probes[].name", str, _named("P"), "", "name of the pressure/velocity probe", "Probe.name", sweep=False),
    Param("probes[].position", list, REQUIRED, "m", "position in the fluid", "Probe.position", length="dim"),
    Param("sections[].y", float, Derived("none in 2-D; required in 3-D",
                                         lambda c: math.nan if c["dim"] == 2 else REQUIRED),
          "m", "cross-stream position of the profile section", "Section.y"),
    Param("sections[].name", str, _named("S"), "", "name of the profile section", "Section.name", sweep=False),
    Param("wall_probes[].name", str, _named("W"), "", "name of the wall pressure sensor", "WallProbe.name",
          sweep=False),
    Param("wall_probes[].position", list, REQUIRED, "m", "centre of the sensor, on a wall face",
          "WallProbe.position", length="dim"),
    Param("wall_probes[].normal", list, REQUIRED, "1", "normal of the face, pointing into the fluid",
          "WallProbe.normal", length="dim"),
    Param("wall_probes[].diameter", float, 0.0, "m", "sensor diameter; 0 = a point sensor", "WallProbe.diameter",
          NON_NEGATIVE),
    Param("wall_probes[].interval", float, Derived("output.gauge_interval", lambda c: c["gauge_interval"]), "s",
          "time between samples", "WallProbe.interval", POSITIVE),
    Param("wall_probes[].filter_window", float, 0.0, "s", "centred moving average beside the raw trace; 0 = none",
          "WallProbe.filter_window", NON_NEGATIVE),
    Param("wall_probes[].offset", float, Derived("h", lambda c: c["h"]), "m",
          "distance from the face to the sample points along the normal", "WallProbe.offset", POSITIVE),
]

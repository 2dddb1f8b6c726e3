"""The values of one swept parameter: a list, {values}, {range, num[, spacing]} or {start, stop, step}."""

from __future__ import annotations

import math
from typing import Any

from scourhpc.sweep.errors import SweepError


def expand_values(where: str, spec: Any) -> list:
    """Values of one parameter from a list, {values}, {range, num[, spacing]} or {start, stop, step}."""
    if isinstance(spec, list):
        vals = spec
    elif isinstance(spec, dict):
        forms = [k for k in ("values", "range", "start") if k in spec]
        if len(forms) != 1:
            raise SweepError(f"{where}: give exactly one of 'values', 'range' (with 'num') or "
                             f"'start'/'stop'/'step'")
        form = forms[0]
        if form == "values":
            vals = spec["values"]
            if not isinstance(vals, list):
                vals = [vals]
        elif form == "range":
            vals = _linspace(where, spec)
        else:
            vals = _arange(where, spec)
    else:
        vals = [spec]
    if not vals:
        raise SweepError(f"{where}: no values")
    for v in vals:
        if isinstance(v, dict | list):
            raise SweepError(f"{where}: values must be numbers, strings or booleans, got {v!r}")
        if isinstance(v, float) and not math.isfinite(v):
            raise SweepError(f"{where}: value {v!r} is not finite")
    if len(set(map(repr, vals))) != len(vals):
        raise SweepError(f"{where}: repeated values {vals!r}")
    # one type per parameter, so a coordinate is homogeneous (ints mix into floats)
    kinds = {"num" if isinstance(v, int | float) and not isinstance(v, bool) else type(v).__name__
             for v in vals}
    if len(kinds) > 1:
        raise SweepError(f"{where}: mixed value types {vals!r}")
    if kinds == {"num"} and any(isinstance(v, float) for v in vals):
        vals = [float(v) for v in vals]
    return list(vals)


def _num(where: str, spec: dict, key: str) -> float:
    v = spec.get(key)
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise SweepError(f"{where}: '{key}' must be a finite number, got {v!r}")
    return float(v)


def _linspace(where: str, spec: dict) -> list[float]:
    # inclusive of both ends, like numpy.linspace/geomspace
    rng = spec["range"]
    if not (isinstance(rng, list) and len(rng) == 2):
        raise SweepError(f"{where}: 'range' must be [first, last]")
    a, b = _num(where, {"a": rng[0]}, "a"), _num(where, {"b": rng[1]}, "b")
    num = spec.get("num")
    if isinstance(num, bool) or not isinstance(num, int) or num < 1:
        raise SweepError(f"{where}: 'range' needs an integer 'num' >= 1, got {num!r}")
    spacing = spec.get("spacing", "linear")
    if num == 1:
        return [a]
    if spacing == "linear":
        vals = [a + (b - a) * i / (num - 1) for i in range(num)]
    elif spacing == "log":
        if a <= 0 or b <= 0:
            raise SweepError(f"{where}: log spacing needs positive ends")
        vals = [a * (b / a) ** (i / (num - 1)) for i in range(num)]
    else:
        raise SweepError(f"{where}: spacing must be 'linear' or 'log', got {spacing!r}")
    vals[-1] = b
    return [_tidy(v) for v in vals]


def _arange(where: str, spec: dict) -> list[float]:
    # stop is included when it lies on the step (within rounding), unlike numpy.arange
    for k in ("stop", "step"):
        if k not in spec:
            raise SweepError(f"{where}: 'start' needs 'stop' and 'step'")
    start, stop, step = (_num(where, spec, k) for k in ("start", "stop", "step"))
    if step == 0 or (stop - start) * step < 0:
        raise SweepError(f"{where}: step {step} does not lead from {start} to {stop}")
    count = int(math.floor((stop - start) / step + 1e-9)) + 1
    if count > 10000:
        raise SweepError(f"{where}: {count} values; that is too many for a sweep")
    vals = [_tidy(start + i * step) for i in range(count)]
    if all(isinstance(spec[k], int) for k in ("start", "stop", "step")):
        return [int(v) for v in vals]
    return vals


def _tidy(v: float) -> float:
    # 0.1 + 2*0.1 -> 0.3, so member names and coordinates read as written
    return float(f"{v:.12g}")

"""Typed access to one TOML table, driven by the parameter registry: the type, default, bounds and choices of
each key come from its declaration (scourhpc/params), and a key that is not declared is refused with a
did-you-mean."""

from __future__ import annotations

import math
from typing import Any

from scourhpc.params import REQUIRED, Derived, Param, SceneError, did_you_mean, table_params
from scourhpc.params.core import kind_name


class Table:
    """One table of a scene file. `where` is its concrete name (scene, phases.water, fluid[0]), `pattern` its
    declared form (scene, phases.*, fluid[]); `ctx` holds the values defaults are derived from."""

    def __init__(self, d: Any, where: str, pattern: str | None = None, ctx: dict[str, Any] | None = None):
        if not isinstance(d, dict):
            raise SceneError(f"{where}: expected a table, got {type(d).__name__}")
        self.d, self.where, self.used = d, where, set()
        self.params: dict[str, Param] = table_params(pattern or where)
        self.ctx = ctx if ctx is not None else {}

    def key(self, k: str) -> str:
        return f"{self.where}.{k}" if self.where else k

    def has(self, k: str) -> bool:
        return k in self.d

    def take(self, k: str) -> Any:
        """The checked value of declared key `k`, or its default."""
        p = self.params[k]
        self.used.add(k)
        if k not in self.d:
            d = p.default.fn(self.ctx) if isinstance(p.default, Derived) else p.default
            if d is REQUIRED:
                raise SceneError(f"{self.key(k)}: missing; add it to [{self.where}]")
            if isinstance(d, list):  # a fresh copy: the declaration's default is shared
                return tuple(d) if p.length else list(d)
            return d
        v = p.check(self.key(k), self.d[k])
        if p.length and v is not None:
            n = {"dim": self.ctx.get("dim"), "dim-1": self.ctx.get("dim", 0) - 1}.get(p.length) or int(p.length)
            if len(v) != n or not all(isinstance(x, int | float) and not isinstance(x, bool) for x in v):
                raise SceneError(f"{self.key(k)}: expected a list of {n} numbers (one per axis), got {v!r}")
            if not all(math.isfinite(x) for x in v):
                raise SceneError(f"{self.key(k)}: values must be finite, got {v!r}")
            v = tuple(float(x) for x in v)
        return v

    def get(self, k: str, kind: type | tuple, default: Any = ...) -> Any:
        """An undeclared entry of a free-form table (only the top level: its tables by name)."""
        self.used.add(k)
        if k not in self.d:
            if default is ...:
                raise SceneError(f"{self.key(k)}: missing; add it to [{self.where}]")
            return default
        v = self.d[k]
        kinds = kind if isinstance(kind, tuple) else (kind,)
        if not isinstance(v, kinds):
            raise SceneError(f"{self.key(k)}: expected {kind_name(kinds)}, got {type(v).__name__} {v!r}")
        return v

    def done(self, kind: str = "") -> None:
        """Refuse what was not taken: an undeclared key (with a did-you-mean), or a declared one that does not
        apply here (a sediment key in a liquid phase)."""
        unknown = sorted(set(self.d) - self.used)
        if not unknown:
            return
        k = unknown[0]
        p = self.params.get(k)
        if p is not None and p.only and p.only != kind:
            raise SceneError(f"{self.key(k)}: unknown key for a {kind or 'this'} phase; it applies only to kind = "
                             f"\"{p.only}\" phases: remove it or change the kind")
        known = ", ".join(sorted(self.used))
        hint = did_you_mean(k, sorted(self.params))
        close = hint.split("'")[1] if hint else ""
        if close and self.params[close].only not in ("", kind):
            hint = f"{hint[:-1]} It applies only to kind = \"{self.params[close].only}\" phases)"
        raise SceneError(f"{self.key(k)}: unknown key{hint} (known keys here: {known})")


def box(t: Table, what: str) -> tuple[tuple[float, ...], tuple[float, ...]]:
    lo, hi = t.take("min"), t.take("max")
    for a in range(len(lo)):
        if hi[a] <= lo[a]:
            raise SceneError(f"{t.key('max')}: {what} max[{a}] = {hi[a]} must exceed min[{a}] = {lo[a]}")
    return lo, hi


def inside(lo, hi, dlo, dhi, tol: float) -> bool:
    return all(lo[a] >= dlo[a] - tol and hi[a] <= dhi[a] + tol for a in range(len(lo)))

"""The declaration types of the parameter registry: one `Param` per scene key, one `Column` per phase-table
column / PhaseRow field. Pure Python (no Warp), so scene validation and sweep parsing stay light."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any


class SceneError(ValueError):
    """Bad scene input: the message names the key and how to fix it (the CLI turns it into exit code 2)."""


class _Required:
    def __repr__(self) -> str:
        return "REQUIRED"


REQUIRED: Any = _Required()  # a key without a default must be given


@dataclass(frozen=True)
class Derived:
    """A default that follows from other keys: `rule` says how (for the reference), `fn(ctx)` computes it from
    the values validated so far (ctx: dict of e.g. dim, dx, end_time)."""
    rule: str
    fn: Callable[[dict[str, Any]], Any]


@dataclass(frozen=True)
class Range:
    """Bounds of a number; None = unbounded on that side. `say` replaces the generic "must ..." text."""
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    say: str = ""

    def ok(self, v: float) -> bool:
        if isinstance(v, float) and not math.isfinite(v):
            return False
        if self.lo is not None and (v < self.lo or (self.lo_open and v == self.lo)):
            return False
        return self.hi is None or not (v > self.hi or (self.hi_open and v == self.hi))

    def text(self) -> str:
        if self.say:
            return self.say
        if self.lo is not None and self.hi is not None:
            return f"must lie in {'(' if self.lo_open else '['}{self.lo:g}, {self.hi:g}{')' if self.hi_open else ']'}"
        if self.lo is not None:
            return f"must be {'>' if self.lo_open else '>='} {self.lo:g}"
        return f"must be {'<' if self.hi_open else '<='} {self.hi:g}"


POSITIVE = Range(0.0, lo_open=True)
NON_NEGATIVE = Range(0.0)

KIND_NAMES = {float: "a number", int: "an integer", str: "a string", bool: "true/false", list: "a list",
              dict: "a table"}


def kind_name(kinds: tuple[type, ...]) -> str:
    return " or ".join(KIND_NAMES.get(k, k.__name__) for k in kinds)


@dataclass(frozen=True)
class Param:
    """One scene key, declared once.

    key: dotted, with `*` for a phase name (`phases.*.hbp_m`) and `[]` for an array of tables (`fluid[].min`).
    kind: accepted TOML type(s); float accepts integers. `words`: strings accepted beside a number (c0 = "auto",
    which validates to None). `length`: a list of that many numbers ("dim" = one per axis, "dim-1" horizontal).
    lands: the dataclass field it fills (`Phase.hbp_m`); column: the phase-table column (and PhaseRow field)
    its value reaches, where one does. only: the phase kind it applies to. alias: the sweep's short name.
    """
    key: str
    kind: type | tuple[type, ...]
    default: Any
    units: str
    doc: str
    lands: str
    bounds: Range | tuple[Range, ...] | None = None  # checked in order: the first one violated is said
    choices: tuple | None = None
    words: tuple[str, ...] = ()  # strings meaning "none given" (validate to None): "auto"
    say_words: str = ""  # the fix when a string is not one of `words`
    length: str = ""
    column: str = ""
    only: str = ""
    sweep: bool = True
    alias: str = ""
    eq: str = ""  # the paper's equation or section

    @property
    def name(self) -> str:
        """The key's last part: the name inside its table."""
        return self.key.rsplit(".", 1)[-1]

    @property
    def table(self) -> str:
        """The table pattern the key lives in: scene, phases.*, fluid[]."""
        return self.key.rsplit(".", 1)[0]

    @property
    def ranges(self) -> tuple[Range, ...]:
        b = self.bounds
        return () if b is None else (b,) if isinstance(b, Range) else b

    @property
    def kinds(self) -> tuple[type, ...]:
        k = self.kind if isinstance(self.kind, tuple) else (self.kind,)
        return k + ((str,) if self.words and str not in k else ())

    def check(self, where: str, v: Any) -> Any:
        """The value `v` given for this key at `where` (its full dotted name), checked and normalised."""
        kinds = self.kinds
        if float in kinds and isinstance(v, int) and not isinstance(v, bool):
            v = float(v)
        if isinstance(v, bool) and bool not in kinds:
            raise SceneError(f"{where}: expected {kind_name(kinds)}, got a boolean")
        if not isinstance(v, kinds):
            raise SceneError(f"{where}: expected {kind_name(kinds)}, got {type(v).__name__} {v!r}")
        if isinstance(v, str) and self.words:
            if v not in self.words:
                raise SceneError(f"{where} = '{v}': {self.say_words}")
            return None
        if self.choices is not None and v not in self.choices:
            raise SceneError(f"{where}: '{v}' is not one of {', '.join(map(str, self.choices))}")
        if isinstance(v, int | float):
            for r in self.ranges:
                if not r.ok(v):
                    raise SceneError(f"{where} = {v}: {r.text()}")
        return v

    def default_text(self) -> str:
        d = self.default
        if d is REQUIRED:
            return "required"
        if isinstance(d, Derived):
            return d.rule
        if d is None:
            return f'"{self.words[0]}"' if self.words else "none"
        if isinstance(d, bool):
            return "true" if d else "false"
        if isinstance(d, str):
            return f'"{d}"'
        return repr(d)


@dataclass(frozen=True)
class Column:
    """One column of the phase table (scourhpc/phases.py), in PhaseRow order when `row` is set.

    row: the PhaseRow field (kernels/rows.py), "" for a host-only column; table: the PhaseTable attribute
    ("" for a row-only field computed from the effect plan); dtype: float or int; fill: the value of rows it
    does not apply to; key: the phase key (Param.name) whose value sediment/liquid rows take.
    """
    row: str
    table: str
    dtype: type
    fill: float
    doc: str
    units: str = "1"
    key: str = ""
    eq: str = ""

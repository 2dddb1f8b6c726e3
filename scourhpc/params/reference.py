"""The scene-key reference (SCENE_KEYS.md at the repository root), generated from the registry."""

from __future__ import annotations

from scourhpc.params.columns import COLUMNS
from scourhpc.params.core import Param
from scourhpc.params.registry import PARAMS, TOP_KEYS

_TITLES = {"scene": "[scene]", "domain": "[domain]", "phases": "[phases.<name>]", "fluid": "[[fluid]]",
           "walls": "[[walls]]", "gauges": "[[gauges]]", "probes": "[[probes]]", "wall_probes": "[[wall_probes]]",
           "sections": "[[sections]]", "output": "[output]", "physics": "[physics]", "stability": "[stability]"}


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def _interval(p: Param) -> str:
    """The intersection of a key's ranges in interval notation ('' for none)."""
    if not p.ranges:
        return ""
    lo = max((r for r in p.ranges if r.lo is not None), key=lambda r: (r.lo, r.lo_open), default=None)
    hi = min((r for r in p.ranges if r.hi is not None), key=lambda r: (r.hi, not r.hi_open), default=None)
    left = f"{'(' if lo.lo_open else '['}{lo.lo:g}" if lo else "(-inf"
    right = f"{hi.hi:g}{')' if hi.hi_open else ']'}" if hi else "inf)"
    return f"{left}, {right}"


def _row(p: Param) -> str:
    check = _interval(p)
    if p.choices:
        check = ", ".join(f"`{c}`" if isinstance(c, str) else str(c) for c in p.choices)
    if p.length:
        check = f"{p.length} numbers" if p.length != "2" else "2 numbers"
    doc = p.doc + (f" ({p.eq})" if p.eq else "") + ("; sediment only" if p.only else "")
    lands = f"`{p.lands}`" + (f" → column `{p.column}`" if p.column else "")
    return (f"| `{p.name}` | {_cell(p.default_text())} | {p.units} | {_cell(check)} | {_cell(doc)} | {lands} | "
            f"{'yes' + (f' (`{p.alias}`)' if p.alias else '') if p.sweep else 'no'} |")


def reference_markdown() -> str:
    """Every scene key: default, SI units, check, meaning, where it lands, whether a sweep may vary it; then the
    phase table's columns (the PhaseRow fields)."""
    out = ["# Scene keys", "",
           "Generated from the parameter registry (`scourhpc/params/`); do not edit by hand. Regenerate with",
           "`python -c \"import scourhpc.params as p; open('SCENE_KEYS.md', 'w').write(p.reference_markdown())\"`.",
           "", "Units are SI (`1`: dimensionless). Equation numbers are Fourtakas & Rogers (2016). A sweep varies a",
           "key by its dotted name (`phases.water.viscosity`, `fluid.0.max`) or by its short name in brackets.", ""]
    for top in TOP_KEYS:
        params = [p for p in PARAMS if p.key.split(".")[0].split("[")[0] == top]
        out += [f"## {_TITLES[top]}", "", "| key | default | units | check | meaning | lands in | sweep |",
                "|---|---|---|---|---|---|---|", *(_row(p) for p in params), ""]
    out += ["## Phase table columns", "",
            "One row per declared phase, then the walls; the kernels read them as the `PhaseRow` struct",
            "(`scourhpc/kernels/rows.py`), whose fields are the rows below in this order.", "",
            "| PhaseRow field | table column | units | other rows | meaning | from key |", "|---|---|---|---|---|---|"]
    for c in COLUMNS:
        doc = c.doc + (f" ({c.eq})" if c.eq else "")
        out.append(f"| `{c.row}` | {f'`{c.table}`' if c.table else '(row only)'} | {c.units} | {c.fill:g} | "
                   f"{_cell(doc)} | {f'`{c.key}`' if c.key else ''} |")
    return "\n".join(out) + "\n"

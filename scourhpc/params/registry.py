"""The registry: every declared key, found by its dotted name, with the did-you-mean of a misspelt one."""

from __future__ import annotations

import difflib
import re

from scourhpc.params.block_keys import BLOCKS
from scourhpc.params.core import Param
from scourhpc.params.phase_keys import PHASE
from scourhpc.params.scene_keys import SCENE

PARAMS: list[Param] = SCENE + PHASE + BLOCKS
BY_KEY: dict[str, Param] = {p.key: p for p in PARAMS}
assert len(BY_KEY) == len(PARAMS), "a key is declared twice"

# the file's top-level tables, in the order a scene file lists them
TOP_KEYS = ("scene", "domain", "phases", "fluid", "walls", "gauges", "probes", "wall_probes", "sections", "output",
            "physics", "stability")
ARRAYS = frozenset(t for t in TOP_KEYS if f"{t}[]" in {p.table for p in PARAMS})


def table_params(table: str) -> dict[str, Param]:
    """The keys of one table pattern (`scene`, `phases.*`, `fluid[]`), by name, in declaration order."""
    return {p.name: p for p in PARAMS if p.table == table}


def pattern(key: str) -> str:
    """The declared form of a concrete dotted key: phases.water.rho0 -> phases.*.rho0, fluid.0.max and
    fluid[0].max -> fluid[].max."""
    key = re.sub(r"\[\d+\]", ".0", key)
    parts = key.split(".")
    if parts[0] == "phases" and len(parts) == 3:
        return f"phases.*.{parts[2]}"
    if parts[0] in ARRAYS and len(parts) == 3 and parts[1].isdigit():
        return f"{parts[0]}[].{parts[2]}"
    return key


def lookup(key: str) -> Param | None:
    """The declaration of a concrete dotted key, or None."""
    return BY_KEY.get(pattern(key))


def did_you_mean(word: str, candidates: list[str] | tuple[str, ...]) -> str:
    """' (did you mean 'x'?)' for the closest candidate, '' when none is close."""
    close = difflib.get_close_matches(word, list(candidates), n=1, cutoff=0.6)
    return f" (did you mean '{close[0]}'?)" if close else ""


def suggest(key: str) -> str:
    """The did-you-mean of an undeclared concrete key, spelt back in its concrete form (phases.water.hbpm ->
    'phases.water.hbp_m')."""
    pat = pattern(key)
    parts = key.split(".")
    head, _, last = pat.rpartition(".")
    names = [p.name for p in PARAMS if p.table == head]
    if names:
        close = difflib.get_close_matches(last, names, n=1, cutoff=0.6)
        return f" (did you mean '{'.'.join(parts[:-1] + close[:1])}'?)" if close else ""
    return did_you_mean(key, [p.key for p in PARAMS if "*" not in p.key and "[]" not in p.key])


def units(key: str) -> str:
    """SI units of a concrete dotted key ('' where it has none or is undeclared)."""
    p = lookup(key)
    return p.units if p is not None else ""


def aliases() -> dict[str, Param]:
    """The sweep's short names (m, n, c, dx) and the keys they stand for."""
    return {p.alias: p for p in PARAMS if p.alias}

"""The parameter registry: every scene and phase key declared once (default, SI units, check, meaning, where it
lands, whether a sweep may vary it). Scene validation (scourhpc/scene), the phase table (scourhpc/phases.py), the
PhaseRow struct (scourhpc/kernels/rows.py), the sweep's units and short names (scourhpc/sweep/spec.py) and the
reference SCENE_KEYS.md (`reference_markdown()`) are derived from it. Pure Python: no Warp import."""

from scourhpc.params.columns import COLUMNS, NO_CAP, ROW_FIELDS, TABLE_COLUMNS
from scourhpc.params.core import NON_NEGATIVE, POSITIVE, REQUIRED, Column, Derived, Param, Range, SceneError
from scourhpc.params.phase_keys import VAND_MAX
from scourhpc.params.reference import reference_markdown
from scourhpc.params.registry import (
    BY_KEY,
    PARAMS,
    TOP_KEYS,
    aliases,
    did_you_mean,
    lookup,
    pattern,
    suggest,
    table_params,
    units,
)
from scourhpc.params.scene_keys import SEDIMENT_EFFECTS

__all__ = ["BY_KEY", "COLUMNS", "NON_NEGATIVE", "NO_CAP", "PARAMS", "POSITIVE", "REQUIRED", "ROW_FIELDS",
           "SEDIMENT_EFFECTS", "TABLE_COLUMNS", "TOP_KEYS", "VAND_MAX", "Column", "Derived", "Param", "Range",
           "SceneError", "aliases", "did_you_mean", "lookup", "pattern", "reference_markdown", "suggest",
           "table_params", "units"]

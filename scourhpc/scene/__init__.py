"""Scene files: TOML -> validated dataclasses.

Every key is declared once in scourhpc/params (default, units, check, meaning); every problem is reported as
one `SceneError` naming the key and the fix, and the CLI turns it into exit code 2. Coordinates are SI metres
with the vertical axis last (y in 2-D, z in 3-D).

  files.py     reading built-in cases and files; `set_key`, the one dotted-key setter (--set, sweeps, tests)
  types.py     the dataclasses
  table.py     typed, registry-driven access to one TOML table
  validate.py  the scene-wide tables and the checks between keys
  blocks.py    the arrays of tables (fluid, walls, gauges, probes, sections, wall probes)
"""

from scourhpc.params import SEDIMENT_EFFECTS, TOP_KEYS, SceneError
from scourhpc.scene.blocks import AXES, MAX_COUNT, wall_faces
from scourhpc.scene.files import DELETE, apply_overrides, case_names, case_text, load_scene_dict, set_key
from scourhpc.scene.types import (
    Block,
    Gauge,
    Output,
    Phase,
    Physics,
    Probe,
    Scene,
    Section,
    Stability,
    Wall,
    WallProbe,
)
from scourhpc.scene.validate import validate


def load_scene(name_or_path: str, sets: list[str] | None = None) -> Scene:
    return validate(apply_overrides(load_scene_dict(name_or_path), sets or []))


__all__ = ["AXES", "DELETE", "MAX_COUNT", "SEDIMENT_EFFECTS", "TOP_KEYS", "Block", "Gauge", "Output", "Phase",
           "Physics", "Probe", "Scene", "SceneError", "Section", "Stability", "Wall", "WallProbe",
           "apply_overrides", "case_names", "case_text", "load_scene", "load_scene_dict", "set_key", "validate",
           "wall_faces"]

"""Reading scene files and changing them by dotted key: the one setter that `--set`, sweeps and tests use."""

from __future__ import annotations

import copy
import re
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

from scourhpc.params import SceneError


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


DELETE: Any = object()  # set_key(d, key, DELETE) removes the key


def set_key(d: dict, key: str, value: Any, *, strict: bool = False, label: str | None = None) -> None:
    """Set the dotted `key` of the raw scene dict `d` in place; a numeric part indexes an array of tables
    (`fluid.0.max` is the first [[fluid]]); missing tables are created. `strict` (sweeps, whose members must
    differ from their base only in values): the phases and arrays named must exist in `d`, and a table is not
    replaced by a value. `label` starts the messages (default: the key)."""
    label = label or key
    parts = key.split(".")
    node: Any = d
    for depth, part in enumerate(parts):
        here = ".".join(parts[:depth])
        last = depth == len(parts) - 1
        if isinstance(node, list):
            if not part.isdigit() or int(part) >= len(node):
                n = len(node)
                which = f"indices 0..{n - 1}" if n else "none to index"
                raise SceneError(f"{label}: {here} is an array of {n} table(s) ({which}); "
                                 f"'{part}' is not one of its indices")
            k: Any = int(part)
        elif isinstance(node, dict):
            k = part
        else:
            raise SceneError(f"{label}: {here} is a value ({node!r}), not a table; set {here} itself")
        if last:
            old = node[k] if isinstance(node, list) else node.get(k)
            if strict and (isinstance(old, dict) or (isinstance(old, list) and any(isinstance(x, dict)
                                                                                      for x in old))):
                raise SceneError(f"{label}: is a table in the base scene, not a value")
            if value is DELETE and isinstance(node, dict):
                node.pop(k, None)
            elif value is DELETE:
                node.pop(k)
            else:
                node[k] = value
            return
        nxt = node[k] if isinstance(node, list) else node.get(k)
        if nxt is None:
            if strict and depth == 1 and parts[0] == "phases":
                have = ", ".join(sorted(node)) or "none"
                raise SceneError(f"{label}: the base scene has no phase {part!r} (phases: {have})")
            if strict and parts[depth + 1].isdigit():
                raise SceneError(f"{label}: the base scene has no array {'.'.join(parts[:depth + 1])!r}")
            nxt = node[k] = {}
        node = nxt


def apply_overrides(d: dict, sets: list[str]) -> dict:
    """Apply `a.b.c=value` overrides (value a TOML literal) to a copy of `d` (set_key). Returns the copy."""
    out = copy.deepcopy(d)
    for s in sets:
        if "=" not in s:
            raise SceneError(f"--set '{s}': expected KEY=VALUE, e.g. scene.dx=0.01")
        key, text = s.split("=", 1)
        key = key.strip()
        parts = key.split(".")
        if not key or not all(part.strip() for part in parts):
            raise SceneError(f"--set '{s}': the key has an empty part; expected KEY=VALUE, e.g. scene.dx=0.01")
        set_key(out, ".".join(part.strip() for part in parts), _parse_value(key, text.strip()), label=f"--set {key}")
    return out

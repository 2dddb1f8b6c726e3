"""Expand a sweep into members, name them from their parameters, and write their scenes.

Each member gets a folder `<sweep_out>/<member>/` holding `scene.toml` (the base scene with the member's
overrides, complete enough to rerun by hand), `member.json` (its parameters, for collect) and, once run,
the run directory contents (run.json, gauges.nc, profiles.nc, ...).
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import os
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import tomli_w

from scourhpc.scene import SceneError, load_scene_dict, set_key
from scourhpc.sweep.spec import SweepError, SweepSpec

MAX_NAME = 120
# run.json statuses that the solver writes; anything else (or no run.json) means "run it (again)"
DONE = "completed"


@dataclass
class Member:
    name: str
    params: dict[str, Any]          # dimension name -> value
    index: dict[str, int]           # dimension name -> position along that dimension
    sets: dict[str, Any]            # dotted scene key -> value (fixed sets, end_time and swept keys)
    ranks: int
    device: str
    extra: dict[str, Any] = field(default_factory=dict)

    def dir(self, out: Path) -> Path:
        return Path(out) / self.name


def format_value(v: Any) -> str:
    """Compact, lossless text of a parameter value for member names (0.002, 1e-06, 10, cuda-0)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        s = repr(v)
        return s[:-2] if s.endswith(".0") else s
    return str(v)


def sanitize(text: str) -> str:
    # keep names shell-, scheduler- and filesystem-safe without quoting
    return re.sub(r"[^A-Za-z0-9.+=_-]", "-", text)


def member_name(params: dict[str, Any]) -> str:
    name = sanitize("_".join(f"{k}={format_value(v)}" for k, v in params.items()))
    if len(name) > MAX_NAME:
        digest = hashlib.sha1(name.encode()).hexdigest()[:10]
        name = f"{name[:MAX_NAME - 11]}~{digest}"
    return name


def expand(spec: SweepSpec) -> list[Member]:
    """Members of the sweep, in order (grid: last parameter fastest; zip: element-wise)."""
    params = spec.parameters
    if spec.combine == "grid":
        combos = list(itertools.product(*[range(len(p.values)) for p in params]))
    else:
        combos = [tuple(i for _ in params) for i in range(len(params[0].values))]
    members: list[Member] = []
    names: dict[str, dict] = {}
    for idx in combos:
        values = {p.name: p.values[i] for p, i in zip(params, idx, strict=True)}
        sets: dict[str, Any] = dict(spec.sets)
        if spec.end_time is not None:
            sets["scene.end_time"] = spec.end_time
        ranks, device = spec.ranks, spec.device
        for p in params:
            if p.key == "ranks":
                ranks = values[p.name]
            elif p.key == "device":
                device = values[p.name]
            else:
                sets[p.key] = values[p.name]
        name = member_name(values)
        if name in names:
            raise SweepError(f"members {names[name]} and {values} get the same folder name {name!r}")
        names[name] = values
        members.append(Member(name=name, params=values,
                              index={p.name: i for p, i in zip(params, idx, strict=True)},
                              sets=sets, ranks=ranks, device=device))
    return members


def load_base(spec: SweepSpec) -> dict:
    """Raw TOML dict of the base scene (a file read here, a built-in name through scourhpc.scene)."""
    if os.path.isabs(spec.base):
        with open(spec.base, "rb") as f:
            try:
                return tomllib.load(f)
            except tomllib.TOMLDecodeError as e:
                raise SweepError(f"base scene {spec.base}: invalid TOML: {e}") from None
    try:
        return load_scene_dict(spec.base)
    except Exception as e:  # SceneError or a missing case; the message names it
        raise SweepError(f"base {spec.base!r}: {e}") from None


def member_scene(base: dict, member: Member) -> dict:
    """The base scene with the member's values (strict: a member differs from its base only in values)."""
    d = copy.deepcopy(base)
    for k, v in member.sets.items():
        try:
            set_key(d, k, v, strict=True)
        except SceneError as e:
            raise SweepError(str(e)) from None
    return d


def scene_text(scene: dict) -> str:
    return tomli_w.dumps(scene)


def atomic_write(path: Path, text: str) -> None:
    """`text` to `path` by the package's one atomic writer (scourhpc/io/atomic.py), imported on first use:
    scourhpc.io loads netCDF and HDF5 (~1.5 s) that planning a sweep does not need."""
    from scourhpc.io.atomic import write_text_atomic

    write_text_atomic(path, text)


def member_info(spec: SweepSpec, member: Member, scene_sha: str) -> dict:
    return {
        "sweep": spec.name,
        "member": member.name,
        "combine": spec.combine,
        "params": member.params,
        "index": member.index,
        "ranks": member.ranks,
        "device": member.device,
        "scene_sha256": scene_sha,
        "dims": [{"name": p.name, "key": p.key, "values": list(p.values), "units": p.units,
                  "long_name": p.long_name} for p in spec.parameters],
    }


def read_json(path: Path) -> dict | None:
    try:
        with open(path) as f:
            d = json.load(f)
        return d if isinstance(d, dict) else None
    except (OSError, ValueError):
        return None


def run_status(member_dir: Path) -> str:
    """Status of a member folder: run.json's status ('completed', 'failed', 'unstable', 'running', ...),
    'missing' without run.json, or 'stale' if it completed before its scene.toml was last rewritten.

    prepare() rewrites scene.toml only when its content changes, so a scene newer than run.json means the
    outputs belong to other settings (keep mtimes when copying sweep folders: cp -p, rsync -a).
    """
    d = Path(member_dir)
    path = d / "run.json"
    if not path.exists():
        return "missing"
    meta = read_json(path)
    if meta is None:
        return "unreadable"
    status = str(meta.get("status", "unknown"))
    scene = d / "scene.toml"
    if status == DONE and scene.exists() and scene.stat().st_mtime_ns > path.stat().st_mtime_ns:
        return "stale"
    return status


def is_done(member_dir: Path) -> bool:
    return run_status(member_dir) == DONE


@dataclass
class Prepared:
    member: Member
    dir: Path
    state: str       # "completed" (skip), "pending" (never run), "rerun" (failed/incomplete/stale)
    previous: str    # run_status() before this sweep invocation

    @property
    def to_run(self) -> bool:
        return self.state != "completed"


def prepare(spec: SweepSpec, out: Path, members: list[Member] | None = None,
            base: dict | None = None) -> list[Prepared]:
    """Write each member's scene.toml and member.json (only when they change) and decide what to run.

    A completed member whose scene changed since it ran (e.g. the sweep's fixed settings were edited) is
    'stale' (see run_status) and runs again.
    """
    out = Path(out)
    members = expand(spec) if members is None else members
    base = load_base(spec) if base is None else base
    out.mkdir(parents=True, exist_ok=True)
    prepared: list[Prepared] = []
    for m in members:
        d = m.dir(out)
        d.mkdir(exist_ok=True)
        text = scene_text(member_scene(base, m))
        sha = hashlib.sha256(text.encode()).hexdigest()
        scene_path = d / "scene.toml"
        old_text = scene_path.read_text() if scene_path.exists() else None
        if old_text != text:
            atomic_write(scene_path, text)
        info = member_info(spec, m, sha)
        info_text = json.dumps(info, indent=1, sort_keys=True) + "\n"
        info_path = d / "member.json"
        if not info_path.exists() or info_path.read_text() != info_text:
            atomic_write(info_path, info_text)
        status = run_status(d)
        state = {"completed": "completed", "missing": "pending"}.get(status, "rerun")
        prepared.append(Prepared(member=m, dir=d, state=state, previous=status))
    write_sweep_json(spec, out, members)
    return prepared


def write_sweep_json(spec: SweepSpec, out: Path, members: list[Member]) -> None:
    info = {
        "name": spec.name,
        "source": spec.source,
        "base": spec.base,
        "combine": spec.combine,
        "ranks": spec.ranks,
        "device": spec.device,
        "walltime": spec.walltime,
        "end_time": spec.end_time,
        "set": spec.sets,
        "dims": [{"name": p.name, "key": p.key, "values": list(p.values), "units": p.units,
                  "long_name": p.long_name} for p in spec.parameters],
        "members": [m.name for m in members],
        # so collect places a member whose folder was deleted, too
        "member_params": {m.name: m.params for m in members},
    }
    atomic_write(Path(out) / "sweep.json", json.dumps(info, indent=1) + "\n")

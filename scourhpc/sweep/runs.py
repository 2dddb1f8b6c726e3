"""Member run directories as `scourhpc collect` reads them: which folders are members, each member's status
(from run.json, or the sweep's attempt.json where a run never wrote one), parameters and output datasets."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import xarray as xr

from scourhpc.sweep.members import read_json, run_status
from scourhpc.sweep.spec import SweepError, name_from_key


@dataclass
class MemberRun:
    name: str
    dir: Path
    status: str
    params: dict[str, Any] = field(default_factory=dict)
    meta: dict = field(default_factory=dict)
    attempt: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)       # member.json
    gauges: xr.Dataset | None = None
    profiles: xr.Dataset | None = None

    @property
    def ok(self) -> bool:
        return self.status == "completed"


def member_dirs(paths: list[Path]) -> tuple[list[Path], dict | None]:
    """Member folders from the arguments: run directories, or sweep folders (holding sweep.json)."""
    dirs: list[Path] = []
    sweep_info = None
    for p in paths:
        p = Path(p)
        if (p / "sweep.json").is_file():
            info = read_json(p / "sweep.json") or {}
            sweep_info = sweep_info or info
            names = info.get("members", [])
            dirs.extend(p / n for n in names)
        elif p.is_dir() and ((p / "run.json").exists() or (p / "member.json").exists()
                             or (p / "scene.toml").exists()):
            dirs.append(p)
        elif p.is_dir():
            raise SweepError(f"{p}: neither a run directory (run.json) nor a sweep folder (sweep.json)")
        else:
            raise SweepError(f"{p}: no such directory")
    seen: set[Path] = set()
    unique = []
    for d in dirs:
        r = d.resolve()
        if r not in seen:
            seen.add(r)
            unique.append(d)
    if not unique:
        raise SweepError("nothing to collect")
    return unique, sweep_info


def lookup(d: dict, key: str) -> Any:
    node: Any = d
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            return None
        node = node[part]
    return node


def scene_of(run: MemberRun) -> dict:
    for k in ("scene", "resolved_scene"):
        if isinstance(run.meta.get(k), dict):
            return run.meta[k]
    path = run.dir / "scene.toml"
    if path.exists():
        import tomllib

        with open(path, "rb") as f:
            return tomllib.load(f)
    return {}


def parse_param_options(opts: list[str]) -> list[tuple[str, str]]:
    """--param NAME=KEY (or just KEY) for run directories not made by `scourhpc sweep`."""
    out = []
    for o in opts:
        name, sep, key = o.partition("=")
        if not sep:
            key, name = o, name_from_key(o) if "." in o else o
        if not key or not name.isidentifier():
            raise SweepError(f"--param {o!r}: expected NAME=scene.key (e.g. dx=scene.dx)")
        out.append((name, key))
    return out


def _open(path: Path) -> xr.Dataset | None:
    if not path.exists():
        return None
    with xr.open_dataset(path) as ds:
        return ds.load()


def load_member(d: Path) -> MemberRun:
    run = MemberRun(name=d.name, dir=d, status=run_status(d))
    run.meta = read_json(d / "run.json") or {}
    run.attempt = read_json(d / "attempt.json") or {}
    run.info = read_json(d / "member.json") or {}
    run.params = dict(run.info.get("params", {}))
    if run.status in ("missing", "running") and run.attempt:
        # no run.json (bad input is refused before a run starts), or one left at 'running' by a run that
        # was stopped: say what the sweep's attempt saw
        st, rc = run.attempt.get("status"), run.attempt.get("exit_code")
        if st in ("timeout", "interrupted"):
            run.status = st
        elif st == "running":
            run.status = "incomplete"
        elif rc not in (None, 0) or run.status == "running":
            run.status = "failed"
    if run.ok:
        try:
            run.gauges = _open(d / "gauges.nc")
            run.profiles = _open(d / "profiles.nc")
        except (OSError, ValueError) as e:
            run.status = f"unreadable outputs ({e})"
    return run

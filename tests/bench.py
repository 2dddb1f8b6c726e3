"""The scripts of workflows/bench and postproc that tests exercise, imported as modules in one place (neither
directory is a package: the scripts run by path). What the tests need from them (droplet_metrics, impact_time,
deposit_metrics, the interface-drag force, the erosion metrics) belongs in the package; until it moves there, this
is the one way in, and it leaves sys.path alone."""

from __future__ import annotations

import functools
import importlib.util
import sys
from pathlib import Path
from types import ModuleType

REPO = Path(__file__).resolve().parents[1]
BENCH = REPO / "workflows" / "bench"
POSTPROC = REPO / "postproc"


@functools.cache
def _load(path: Path, name: str) -> ModuleType:
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise ImportError(f"no script {path}")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod  # dataclasses and pickling look their module up by name
    spec.loader.exec_module(mod)
    return mod


def bench_module(name: str) -> ModuleType:
    """workflows/bench/<name>.py as the module `bench_<name>` (loaded once)."""
    return _load(BENCH / f"{name}.py", f"bench_{name}")


def postproc_module(name: str) -> ModuleType:
    """postproc/<name>.py as the module `postproc_<name>` (loaded once)."""
    return _load(POSTPROC / f"{name}.py", f"postproc_{name}")

"""``run.json``: what ran, where, with which versions, and how it ended."""

from __future__ import annotations

import importlib
import importlib.metadata
import importlib.util
import os
import platform
import socket
import sys
from pathlib import Path
from typing import Any

from scourhpc.io.atomic import write_json_atomic

RUN_JSON = "run.json"
STATUSES = ("running", "completed", "failed", "unstable", "interrupted")  # interrupted: resumable
# Keys the solver fills in; present from the start so a crashed run still documents what it was.
REQUIRED_KEYS = (
    "status",
    "ranks",
    "steps",
    "simulated_time",
    "wall_time",
    "time_per_pass",
    "particles",
    "devices",
    "scene",
    "versions",
)


def _unavailable(exc: BaseException) -> str:
    return f"unavailable: {type(exc).__name__}: {exc}".strip()


def _dist_version(dist: str) -> str:
    try:
        return importlib.metadata.version(dist)
    except Exception as exc:  # any failure is a fact to record, not a reason to stop the run
        return _unavailable(exc)


def _module_version(module: str) -> str:
    try:
        return str(importlib.import_module(module).__version__)
    except Exception as exc:
        return _unavailable(exc)


def _mpi_library_version() -> str:
    try:
        if importlib.util.find_spec("mpi4py") is None:
            return "unavailable: mpi4py not installed"
        from mpi4py import MPI

        return MPI.Get_library_version().strip().splitlines()[0].strip()
    except Exception as exc:
        return _unavailable(exc)


def versions() -> dict[str, str]:
    """Versions of scourhpc, its dependencies, the MPI library, Python and the host.

    Warp's version comes from package metadata so that asking does not initialise Warp (and CUDA).
    """
    import scourhpc

    return {
        "scourhpc": scourhpc.__version__,
        "warp": _dist_version("warp-lang"),
        "numpy": _module_version("numpy"),
        "h5py": _module_version("h5py"),
        "xarray": _module_version("xarray"),
        "netCDF4": _module_version("netCDF4"),
        "mpi4py": _module_version("mpi4py"),
        "mpi_library": _mpi_library_version(),
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "hostname": socket.gethostname(),
    }


class RunInfo:
    """The contents of ``run_dir/run.json``; ``write()`` replaces the file atomically."""

    def __init__(self, run_dir: str | os.PathLike[str], base: dict[str, Any]) -> None:
        self.run_dir = Path(run_dir)
        self.path = self.run_dir / RUN_JSON
        self.data: dict[str, Any] = {
            "status": "running",
            "ranks": 1,
            "steps": 0,
            "simulated_time": 0.0,
            "wall_time": 0.0,
            "time_per_pass": {},
            "particles": {},
            "devices": [],
            "scene": {},
            "versions": {},
        }
        self.data.update(base)

    def update(self, **kw: Any) -> None:
        if "status" in kw and kw["status"] not in STATUSES:
            raise ValueError(f"RunInfo: status {kw['status']!r} is not one of {STATUSES}")
        self.data.update(kw)

    def __getitem__(self, key: str) -> Any:
        return self.data[key]

    def write(self) -> str:
        self.run_dir.mkdir(parents=True, exist_ok=True)
        write_json_atomic(self.path, self.data)
        return str(self.path)

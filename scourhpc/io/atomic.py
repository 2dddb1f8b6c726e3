"""Atomic file replacement, so a crash or a full disk never leaves a truncated output behind."""

from __future__ import annotations

import contextlib
import json
import math
import os
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np

_WRITE_MODES = {"w", "wb", "x", "xb", "wt", "xt"}


def _fsync_dir(directory: str) -> None:
    # The rename itself is only durable once the directory entry is on disk; not every OS allows this.
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike[str], mode: str = "wb") -> Iterator[str]:
    """Yield a temporary path beside ``path``; on success move it onto ``path``.

    The temporary file ``.<basename>.tmp-<pid>`` is created empty (opened with ``mode``, which must be a write
    mode) so the caller may reopen it by path: netCDF and HDF5 libraries want a path, not a file object. On
    success it is fsynced and ``os.replace``d onto ``path``; on any exception it is removed and the exception
    re-raised, leaving a previous ``path`` untouched.
    """
    if mode not in _WRITE_MODES:
        raise ValueError(f"atomic_write: mode {mode!r} is not a write mode (one of {sorted(_WRITE_MODES)})")
    target = os.path.abspath(os.fspath(path))
    directory, base = os.path.split(target)
    os.makedirs(directory, exist_ok=True)
    tmp = os.path.join(directory, f".{base}.tmp-{os.getpid()}")
    try:
        # "x" would refuse a stale temp of a crashed process with a recycled pid; truncating it is correct.
        with open(tmp, mode.replace("x", "w")):
            pass
        yield tmp
        with open(tmp, "rb") as f:
            os.fsync(f.fileno())
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.remove(tmp)
        raise
    _fsync_dir(directory)


def to_jsonable(obj: Any) -> Any:
    """Convert numpy scalars/arrays, paths, sets and non-finite floats to plain JSON values, recursively."""
    if isinstance(obj, Mapping):
        return {str(to_jsonable(k)) if not isinstance(k, str) else k: to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple | set | frozenset):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return to_jsonable(obj.item())
    if isinstance(obj, bool | int | str) or obj is None:
        return obj
    if isinstance(obj, float):
        # Strict JSON has no NaN/Infinity; null keeps run.json readable by every parser.
        return obj if math.isfinite(obj) else None
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    return str(obj)


def write_json_atomic(path: str | os.PathLike[str], obj: Any) -> None:
    """Write ``obj`` as indented JSON (key order kept) atomically; numpy values become plain Python values."""
    write_text_atomic(path, json.dumps(to_jsonable(obj), indent=2, sort_keys=False, default=str, allow_nan=False)
                      + "\n")


def write_text_atomic(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically: a reader, or an interrupted writer, never sees half a file."""
    with atomic_write(path, "w") as tmp:
        Path(tmp).write_text(text, encoding="utf-8")

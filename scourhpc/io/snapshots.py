"""Particle snapshots: ``particles/snap_NNNNNN.h5`` (HDF5) plus ``particles/particles.xdmf`` for ParaView."""

from __future__ import annotations

import errno
import os
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from scourhpc.io.atomic import atomic_write

PARTICLES_DIR = "particles"
XDMF_NAME = "particles.xdmf"
_SNAP_RE = re.compile(r"^snap_(\d{6,})\.h5$")
# HDF5 has no portable bool; store uint8 (ParaView can colour by it) and mark it so reading restores bool.
_BOOL_MARK = "scourhpc_dtype"
# test hook: SCOURHPC_FAULT_SNAPSHOT=K makes the write of snapshot index K fail with EIO half-way (what a full or
# failing disk does), so the tests can check that every earlier file survives and the message names the path
FAULT_ENV = "SCOURHPC_FAULT_SNAPSHOT"


class SnapshotError(OSError):
    """A snapshot could not be written; the message names the file (earlier outputs are left as they were)."""


@dataclass(frozen=True)
class _Item:
    name: str
    shape: tuple[int, ...]
    number_type: str
    precision: int


@dataclass(frozen=True)
class _Grid:
    file: str
    time: float
    n: int
    dim: int
    items: tuple[_Item, ...]


# XDMF metadata per snapshot file, keyed by path and validated by (mtime, size): rewriting the XDMF after each
# snapshot then opens only the new file instead of every snapshot of the run.
_grid_cache: dict[str, tuple[tuple[int, int], _Grid]] = {}


def _particles_dir(run_dir: str | os.PathLike[str]) -> Path:
    return Path(run_dir) / PARTICLES_DIR


def _indexed_snapshots(pdir: Path) -> list[tuple[int, Path]]:
    if not pdir.is_dir():
        return []
    found = []
    for entry in os.scandir(pdir):
        m = _SNAP_RE.match(entry.name)
        if m and entry.is_file():
            found.append((int(m.group(1)), Path(entry.path)))
    return sorted(found)


def latest_snapshot(run_dir: str | os.PathLike[str]) -> str | None:
    """Path of the newest snapshot of ``run_dir`` (highest index), or None when there is none."""
    snaps = _indexed_snapshots(_particles_dir(run_dir))
    return str(snaps[-1][1]) if snaps else None


def _xdmf_number_type(dtype: np.dtype) -> tuple[str, int] | None:
    kind = {"f": "Float", "i": "Int", "u": "UInt"}.get(dtype.kind)
    if kind is None:
        return None
    if dtype.itemsize == 1:
        kind = "Char" if kind == "Int" else "UChar"
    return kind, dtype.itemsize


def write_snapshot(
    run_dir: str | os.PathLike[str],
    *,
    step: int,
    time: float,
    dx: float,
    h: float,
    phase_names: list[str],
    fields: dict[str, np.ndarray],
) -> str:
    """Write the next snapshot ``particles/snap_NNNNNN.h5`` atomically and refresh ``particles.xdmf``.

    NNNNNN is a sequential index (one past the highest present, i.e. the number of snapshots when none is
    missing), not the step. Every entry of ``fields`` becomes a dataset; ``position`` (N, dim) is required.
    Returns the snapshot path.
    """
    if "position" not in fields:
        raise ValueError("write_snapshot: fields must contain 'position' (N, dim)")
    position = np.asarray(fields["position"])
    if position.ndim != 2 or position.shape[1] not in (2, 3):
        raise ValueError(f"write_snapshot: position must have shape (N, 2|3), got {position.shape}")
    n, dim = position.shape
    pdir = _particles_dir(run_dir)
    pdir.mkdir(parents=True, exist_ok=True)
    snaps = _indexed_snapshots(pdir)
    index = snaps[-1][0] + 1 if snaps else 0
    path = pdir / f"snap_{index:06d}.h5"
    try:
        with atomic_write(path) as tmp, h5py.File(tmp, "w") as f:
            for name, value in fields.items():
                arr = np.ascontiguousarray(value)
                if arr.dtype == np.bool_:
                    ds = f.create_dataset(name, data=arr.astype(np.uint8))
                    ds.attrs[_BOOL_MARK] = "bool"
                else:
                    f.create_dataset(name, data=arr)
            if os.environ.get(FAULT_ENV, "") == str(index):
                raise OSError(errno.EIO, os.strerror(errno.EIO) + f" (injected by {FAULT_ENV})")
            f.attrs["time"] = float(time)
            f.attrs["step"] = int(step)
            f.attrs["dx"] = float(dx)
            f.attrs["h"] = float(h)
            f.attrs["dim"] = int(dim)
            f.attrs["n_particles"] = int(n)
            f.attrs["phase_names"] = np.array([str(p) for p in phase_names], dtype=h5py.string_dtype())
        write_xdmf(run_dir)
    except OSError as e:  # the temporary is gone (atomic_write); say which output failed, not the temporary
        why = e.strerror or str(e)
        raise SnapshotError(e.errno or errno.EIO, f"could not write the snapshot {path}: {why}") from e
    return str(path)


def prune_after(run_dir: str | os.PathLike[str], t: float, eps: float = 1e-12) -> list[str]:
    """Remove the snapshots later than simulated time `t` and rewrite the XDMF (a run continued in place from an
    earlier snapshot replaces the future it had: two histories in one series would garble it)."""
    gone = []
    for _, path in _indexed_snapshots(_particles_dir(run_dir)):
        if _grid_of(path).time > t + eps * max(1.0, abs(t)):
            path.unlink()
            gone.append(str(path))
    if gone:
        write_xdmf(run_dir)
    return gone


def read_snapshot(path: str | os.PathLike[str]) -> tuple[dict[str, np.ndarray], dict[str, object]]:
    """Read every dataset and attribute of a snapshot: (fields, attrs) with plain Python attribute values."""
    fields: dict[str, np.ndarray] = {}
    attrs: dict[str, object] = {}
    with h5py.File(path, "r") as f:
        for name, ds in f.items():
            if not isinstance(ds, h5py.Dataset):
                continue
            arr = ds[()]
            if ds.attrs.get(_BOOL_MARK) == "bool":
                arr = arr.astype(np.bool_)
            fields[name] = np.asarray(arr)
        for key, value in f.attrs.items():
            if key == "phase_names":
                attrs[key] = [v.decode() if isinstance(v, bytes) else str(v) for v in np.atleast_1d(value)]
            elif isinstance(value, np.generic):
                attrs[key] = value.item()
            elif isinstance(value, bytes):
                attrs[key] = value.decode()
            else:
                attrs[key] = value
    return fields, attrs


def _grid_of(path: Path) -> _Grid:
    st = path.stat()
    key = str(path.resolve())
    stamp = (st.st_mtime_ns, st.st_size)
    cached = _grid_cache.get(key)
    if cached is not None and cached[0] == stamp:
        return cached[1]
    with h5py.File(path, "r") as f:
        pos = f["position"]
        n, dim = pos.shape
        items = []
        for name, ds in f.items():
            if not isinstance(ds, h5py.Dataset) or ds.shape[:1] != (n,):
                continue
            nt = _xdmf_number_type(ds.dtype)
            if nt is not None:
                items.append(_Item(name, tuple(ds.shape), nt[0], nt[1]))
        grid = _Grid(path.name, float(f.attrs["time"]), int(n), int(dim), tuple(items))
    _grid_cache[key] = (stamp, grid)
    return grid


def _data_item(parent: ET.Element, grid: _Grid, item: _Item) -> None:
    el = ET.SubElement(
        parent,
        "DataItem",
        {
            "Dimensions": " ".join(str(s) for s in item.shape),
            "NumberType": item.number_type,
            "Precision": str(item.precision),
            "Format": "HDF",
        },
    )
    el.text = f"{grid.file}:/{item.name}"


def write_xdmf(run_dir: str | os.PathLike[str]) -> str:
    """Rewrite ``particles/particles.xdmf`` as an XDMF 3 temporal collection of all snapshots."""
    pdir = _particles_dir(run_dir)
    root = ET.Element("Xdmf", {"Version": "3.0", "xmlns:xi": "http://www.w3.org/2001/XInclude"})
    domain = ET.SubElement(root, "Domain")
    series = ET.SubElement(
        domain, "Grid", {"Name": "particles", "GridType": "Collection", "CollectionType": "Temporal"}
    )
    for _, path in _indexed_snapshots(pdir):
        grid = _grid_of(path)
        g = ET.SubElement(series, "Grid", {"Name": path.stem, "GridType": "Uniform"})
        ET.SubElement(g, "Time", {"Value": repr(grid.time)})
        ET.SubElement(
            g,
            "Topology",
            {"TopologyType": "Polyvertex", "NumberOfElements": str(grid.n), "NodesPerElement": "1"},
        )
        geom = ET.SubElement(g, "Geometry", {"GeometryType": "XY" if grid.dim == 2 else "XYZ"})
        for item in grid.items:
            if item.name == "position":
                _data_item(geom, grid, item)
        for item in grid.items:
            if item.name == "position":
                continue
            if len(item.shape) == 1:
                kind = "Scalar"
            elif len(item.shape) == 2 and item.shape[1] == grid.dim:
                kind = "Vector"
            else:
                continue  # no XDMF attribute type fits; the data stays in the HDF5 file
            attr = ET.SubElement(g, "Attribute", {"Name": item.name, "AttributeType": kind, "Center": "Node"})
            _data_item(attr, grid, item)
    ET.indent(root, space="  ")
    text = (
        '<?xml version="1.0" ?>\n<!DOCTYPE Xdmf SYSTEM "Xdmf.dtd" []>\n'
        + ET.tostring(root, encoding="unicode")
        + "\n"
    )
    out = pdir / XDMF_NAME
    with atomic_write(out, "w") as tmp:
        Path(tmp).write_text(text, encoding="utf-8")
    return str(out)

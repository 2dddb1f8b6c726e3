"""Shared pieces of the CF-1.8 netCDF writers (global attributes, attribute flattening, atomic write)."""

from __future__ import annotations

import datetime as _dt
import json
import os
from collections.abc import Mapping
from typing import Any

import numpy as np
import xarray as xr

from scourhpc.io.atomic import atomic_write, to_jsonable


def nc_attr(value: Any) -> str | int | float | np.ndarray:
    """Turn one attribute value into something netCDF can store (string, number or 1-D numeric array)."""
    if isinstance(value, bool | np.bool_):
        # netCDF has no boolean type; a word is clearer than 0/1 for readers of ncdump.
        return "true" if value else "false"
    if isinstance(value, str):
        return value
    if isinstance(value, int | float | np.integer | np.floating):
        return value.item() if isinstance(value, np.generic) else value
    if value is None:
        return ""
    if isinstance(value, np.ndarray | list | tuple) and len(value) > 0:
        arr = np.asarray(value)
        if arr.ndim == 1 and arr.dtype.kind in "iuf":
            return arr
    return json.dumps(to_jsonable(value), default=str)


def global_attrs(
    kind: str, scene_name: str, version: str, created: str, extra: Mapping[str, Any] | None
) -> dict:
    attrs: dict[str, Any] = {
        "Conventions": "CF-1.8",
        "title": f"scourhpc {kind}: {scene_name}",
        "scene": scene_name,
        "source": f"scourhpc {version}",
        "history": f"{created} created by scourhpc {version}",
    }
    for key, value in (extra or {}).items():
        attrs[str(key)] = nc_attr(value)
    return attrs


def utc_now() -> str:
    return _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")


def write_dataset(ds: xr.Dataset, path: str | os.PathLike[str]) -> None:
    """Write ``ds`` to ``path`` via a temp file: the old file stays valid until the new one is whole."""
    # CF: coordinates hold no missing values, so no _FillValue on them (NaN in section_y stays NaN).
    encoding = {name: {"_FillValue": None} for name in ds.coords if ds[name].dtype.kind == "f"}
    encoding.update({name: {"_FillValue": np.nan} for name in ds.data_vars if ds[name].dtype.kind == "f"})
    with atomic_write(path) as tmp:
        ds.to_netcdf(tmp, engine="netcdf4", format="NETCDF4", encoding=encoding)


def check_names(kind: str, names: list[str], n: int) -> list[str]:
    names = [str(s) for s in names]
    if len(names) != n:
        raise ValueError(f"{kind}: {len(names)} names for {n} positions")
    if len(set(names)) != len(names):
        raise ValueError(f"{kind}: names are not unique: {names}")
    return names

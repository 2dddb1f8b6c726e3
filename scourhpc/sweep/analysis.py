"""xarray helpers shared by collect and the postproc/ scripts (alignment, references, errors).

Kept free of scipy: interpolation is linear (numpy.interp) and gives NaN outside the data's range, so a
member that stopped early or a profile that covers less of the flume never extrapolates.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import xarray as xr

PROFILE_VARS = ("bed_level", "free_surface")
GAUGE_VARS = ("water_level", "pressure", "front_position")


def interp_along(da: xr.DataArray, dim: str, new: np.ndarray | Sequence[float]) -> xr.DataArray:
    """Linear interpolation of `da` along `dim` onto `new`; NaN outside [min, max] of the data.

    NaN samples stay NaN in the intervals that touch them (np.interp semantics), so gaps in a profile (no
    bed there) are not bridged over.
    """
    new = np.asarray(new, dtype=float)
    old = np.asarray(da[dim].values, dtype=float)
    if old.shape == new.shape and np.allclose(old, new, rtol=1e-9, atol=0.0):
        return da.assign_coords({dim: new})
    order = np.argsort(old, kind="stable")
    old = old[order]
    moved = da.isel({dim: order}).transpose(..., dim)
    vals = np.asarray(moved.values, dtype=float)
    flat = vals.reshape(-1, old.size) if old.size else vals.reshape(-1, 0)
    res = np.full((flat.shape[0], new.size), np.nan)
    if old.size == 1:
        hit = np.isclose(new, old[0], rtol=1e-9, atol=0.0)
        res[:, hit] = flat[:, :1]
    elif old.size > 1:
        inside = (new >= old[0]) & (new <= old[-1])
        for i, row in enumerate(flat):
            res[i, inside] = np.interp(new[inside], old, row)
    out_dims = moved.dims
    coords = {k: v for k, v in moved.coords.items() if dim not in v.dims}
    coords[dim] = new
    out = xr.DataArray(res.reshape(vals.shape[:-1] + (new.size,)), dims=out_dims, coords=coords,
                       attrs=da.attrs, name=da.name)
    return out.transpose(*da.dims)


def common_axis(axes: list[np.ndarray], how: str = "first") -> np.ndarray:
    """A shared coordinate: the first axis ('first'), the union ('union') or the densest ('finest')."""
    axes = [np.asarray(a, dtype=float) for a in axes if a is not None and np.size(a)]
    if not axes:
        return np.array([], dtype=float)
    if how == "first":
        return axes[0]
    if how == "finest":
        return max(axes, key=lambda a: a.size)
    if how == "union":
        allv = np.sort(np.concatenate(axes))
        if allv.size == 0:
            return allv
        # merge values closer than 1e-9 of the span (the same sample written by two runs)
        tol = 1e-9 * max(float(allv[-1] - allv[0]), 1e-300)
        keep = np.concatenate([[True], np.diff(allv) > tol])
        return allv[keep]
    raise ValueError(f"unknown axis choice {how!r}")


def align_profiles(profiles: Sequence[xr.Dataset | xr.DataArray], x: np.ndarray | None = None,
                   how: str = "finest") -> list:
    """Put profiles (datasets or arrays with an `x` dimension) on one x grid by linear interpolation.

    Members of a resolution sweep sample the bed at their own dx; by default all go onto the finest grid.
    """
    if x is None:
        x = common_axis([p["x"].values for p in profiles], how)
    out = []
    for p in profiles:
        if isinstance(p, xr.Dataset):
            out.append(xr.Dataset({k: interp_along(v, "x", x) if "x" in v.dims else v
                                   for k, v in p.data_vars.items()}, attrs=p.attrs))
        else:
            out.append(interp_along(p, "x", x))
    return out


def rms_error(da: xr.DataArray, ref: xr.DataArray, dim: str | Sequence[str]) -> xr.DataArray:
    """Root-mean-square of (da - ref) over `dim`, with `ref` interpolated onto `da`'s coordinate(s).

    Samples where either side is NaN (outside the reference's range, failed members) are left out; a
    member with no valid sample gets NaN.
    """
    dims = [dim] if isinstance(dim, str) else list(dim)
    for d in dims:
        if d in ref.dims and d in da.coords:
            ref = interp_along(ref, d, da[d].values)
    diff = da - ref
    valid = diff.notnull()
    sq = (diff ** 2).where(valid)
    n = valid.sum(dims)
    res = np.sqrt(sq.sum(dims, skipna=True) / n.where(n > 0))
    res.attrs = {"long_name": f"RMS error of {da.name or 'value'} over {', '.join(dims)}",
                 "units": da.attrs.get("units", "")}
    return res.rename(f"rms_{da.name}" if da.name else "rms_error")


def reference_from_csv(path: str | Path, coord: str, x_column: int | str = 0, y_column: int | str = 1,
                       x_scale: float = 1.0, y_scale: float = 1.0, x_offset: float = 0.0,
                       y_offset: float = 0.0, units: str = "") -> xr.DataArray:
    """A 1-D reference from a CSV with a header row: value(coord) = y*y_scale + y_offset at
    coord = x*x_scale + x_offset (scales turn dimensionless measurements into SI)."""
    with open(path, newline="") as f:
        rows = [r for r in csv.reader(f) if r and not r[0].lstrip().startswith("#")]
    if len(rows) < 2:
        raise ValueError(f"{path}: need a header row and at least one data row")
    header = [h.strip() for h in rows[0]]

    def col(c: int | str) -> int:
        if isinstance(c, int):
            return c
        if c.isdigit():
            return int(c)
        for i, h in enumerate(header):
            if h == c or h.split(" [")[0] == c:
                return i
        raise ValueError(f"{path}: no column {c!r} in {header}")

    ix, iy = col(x_column), col(y_column)
    data = np.array([[float(r[ix]), float(r[iy])] for r in rows[1:]])
    xv = data[:, 0] * x_scale + x_offset
    yv = data[:, 1] * y_scale + y_offset
    order = np.argsort(xv)
    return xr.DataArray(yv[order], dims=[coord], coords={coord: xv[order]}, name="reference",
                        attrs={"units": units, "source": str(path), "long_name": f"reference ({header[iy]})"})


def reference_from_expression(expr: str, coord: str, values: np.ndarray, units: str = "") -> xr.DataArray:
    """Evaluate an analytic expression of `coord` (e.g. "0.6 + 2*sqrt(9.81*0.3)*t") with numpy functions."""
    names = {k: getattr(np, k) for k in ("sqrt", "exp", "log", "sin", "cos", "tan", "tanh", "abs", "pi",
                                         "minimum", "maximum", "where", "clip")}
    names[coord] = np.asarray(values, dtype=float)
    names["g"] = 9.81
    try:
        val = eval(compile(expr, "<reference expression>", "eval"), {"__builtins__": {}}, names)
    except Exception as e:
        raise ValueError(f"reference expression {expr!r}: {e}") from None
    val = np.broadcast_to(np.asarray(val, dtype=float), np.shape(values)).copy()
    return xr.DataArray(val, dims=[coord], coords={coord: np.asarray(values, dtype=float)}, name="reference",
                        attrs={"units": units, "long_name": f"analytic reference {expr}"})


def reference_from_function(func: Callable[[np.ndarray], np.ndarray], coord: str, values: np.ndarray,
                            units: str = "") -> xr.DataArray:
    vals = np.asarray(values, dtype=float)
    return xr.DataArray(np.asarray(func(vals), dtype=float), dims=[coord], coords={coord: vals},
                        name="reference", attrs={"units": units})


def failed_members(ds: xr.Dataset) -> list[str]:
    """Names of the members that did not complete (attribute `failed_members`, space-separated)."""
    v = ds.attrs.get("failed_members", "")
    return v.split() if isinstance(v, str) else [str(x) for x in np.atleast_1d(v)]


def param_dims(ds: xr.Dataset) -> list[str]:
    """The sweep-parameter dimensions of a collected dataset (in order)."""
    return [d for d in ds.attrs.get("sweep_dims", "").split() if d in ds.dims]


def label_coords(ds: xr.Dataset) -> list[str]:
    """Coordinates that tell members apart: the grid dims, or the parameters along `member`."""
    dims = param_dims(ds)
    if dims and dims != ["member"]:
        return dims
    params = [p for p in str(ds.attrs.get("sweep_parameters", "")).split()
              if p in ds.coords and ds[p].dims == ("member",)]
    return params or (["member"] if "member" in ds.dims else [])


def stack_members(da: xr.DataArray | xr.Dataset, ds: xr.Dataset | None = None):
    """Stack the parameter dimensions into one `member` dimension (no-op for a zip/member layout)."""
    ds = da if ds is None and isinstance(da, xr.Dataset) else ds
    dims = param_dims(ds) if ds is not None else []
    if "member" in da.dims:
        return da
    if not dims:
        return da.expand_dims(member=[0])
    return da.stack(member=dims)


def member_labels(stacked: xr.DataArray | xr.Dataset, dims: Sequence[str]) -> list[str]:
    """'m=10, n=1.2' labels for each entry of a stacked `member` dimension."""
    labels = []
    for i in range(stacked.sizes["member"]):
        parts = []
        for d in dims:
            if d in stacked.coords and stacked[d].dims == ("member",):
                v = stacked[d].values[i]
                parts.append(f"{d}={_fmt(v)}")
        labels.append(", ".join(parts) if parts else str(stacked["member"].values[i]))
    return labels


def _fmt(v) -> str:
    if isinstance(v, float | np.floating):
        return f"{float(v):.4g}" if math.isfinite(v) else str(v)
    return str(v)


# ------------------------------------------------------------------ series selection and references

def select_series(ds: xr.Dataset, var: str, *, gauge: str | None = None, probe: str | None = None,
                  section: str | None = None, profile_time: float | None = None) -> tuple[xr.DataArray, str]:
    """One 1-D series per member: a gauge/probe time series or a profile along x at one time.

    Returns (array over the parameter dims + the series dim, series dim name). Without a gauge/probe/section
    name the first one is taken; profiles default to the last profile time.
    """
    if var not in ds:
        have = ", ".join(v for v in ds.data_vars if v in GAUGE_VARS + PROFILE_VARS)
        raise ValueError(f"no variable {var!r} in the dataset (have: {have})")
    da = ds[var]
    for dim, name in (("gauge", gauge), ("probe", probe), ("section", section)):
        if dim in da.dims:
            if name is None:
                da = da.isel({dim: 0})
            elif name not in da[dim].values.tolist():
                raise ValueError(f"no {dim} {name!r} (have: {', '.join(map(str, da[dim].values))})")
            else:
                da = da.sel({dim: name})
    for tdim in ("profile_time", "time"):
        if tdim in da.dims and "x" in da.dims:
            da = da.isel({tdim: -1}) if profile_time is None else da.sel({tdim: profile_time},
                                                                         method="nearest")
    along = "x" if "x" in da.dims else "time"
    return da, along


def reference_from_run(run_dir: str | Path, var: str, **select) -> xr.DataArray:
    """The same series from another run directory (e.g. a fine-resolution or a measured-geometry run)."""
    run_dir = Path(run_dir)
    fname = "profiles.nc" if var in PROFILE_VARS else "gauges.nc"
    with xr.open_dataset(run_dir / fname) as f:
        ds = f.load()
    if var in PROFILE_VARS and "time" in ds.dims:
        ds = ds.rename({"time": "profile_time"})
    ref, _ = select_series(ds, var, **select)
    return ref.drop_vars([c for c in ref.coords if c not in ref.dims]).rename("reference")


def reference_from_member(ds: xr.Dataset, series: xr.DataArray, member: str) -> xr.DataArray:
    """A member of the sweep itself as the reference: by folder name or by 'dim=value,dim=value'."""
    dims = param_dims(ds)
    names = str(ds.attrs.get("members", "")).split()
    if member not in names and "=" in member and "member" not in series.dims:
        sel: dict = {}
        for part in member.split(","):
            k, _, v = part.partition("=")
            k = k.strip()
            if k not in dims:
                raise ValueError(f"reference member: {k!r} is not a sweep dimension ({', '.join(dims)})")
            sel[k] = float(v) if ds[k].dtype.kind in "iuf" else v.strip()
        ref = series
        for k, v in sel.items():   # numbers to the nearest grid value, so "dx=0.001" finds 0.0010000001
            ref = ref.sel({k: v}, method="nearest") if isinstance(v, float) else ref.sel({k: v})
    elif "member" in series.dims:
        if member not in series["member"].values.tolist():
            raise ValueError(f"reference member {member!r} is not in this sweep")
        ref = series.sel(member=member)
    else:
        if "member_name" not in ds:
            raise ValueError("this dataset has no member_name variable; give the member as dim=value,...")
        hits = np.argwhere(ds["member_name"].values == member)
        if not len(hits):
            raise ValueError(f"reference member {member!r} is not in this sweep")
        ref = series.isel(dict(zip(ds["member_name"].dims, hits[0].tolist(), strict=True)))
    if ref.isnull().all():
        raise ValueError(f"reference member {member!r} has no data (did it fail?)")
    drop = [c for c in ref.coords if c not in ref.dims]
    return ref.drop_vars(drop).rename("reference")


def error_table(ds: xr.Dataset, err: xr.DataArray) -> xr.Dataset:
    """Errors side by side with what each member cost (wall time, particles, steps, ranks, device)."""
    out = xr.Dataset({"rms_error": err})
    for k in ("wall_time", "particles", "steps", "ranks", "run_ranks", "device", "run_device", "status",
              "member_name"):
        if k in ds and set(ds[k].dims) <= set(err.dims):
            out[k] = ds[k]
    out.attrs = {"Conventions": "CF-1.8", "sweep_dims": ds.attrs.get("sweep_dims", ""),
                 "sweep_parameters": ds.attrs.get("sweep_parameters", ""),
                 "members": ds.attrs.get("members", ""), "failed_members": ds.attrs.get("failed_members", "")}
    return out


def table_rows(table: xr.Dataset) -> tuple[list[str], list[list]]:
    """Header and rows (one per member) of an error table, for CSV output."""
    stacked = stack_members(table, table)
    cols = [c for c in label_coords(table) if c in stacked.coords]
    if "member" in table.dims and "member" not in cols:
        cols = ["member", *cols]
    vars_ = list(table.data_vars)
    header = cols + vars_
    rows = []
    for i in range(stacked.sizes["member"]):
        row = [_plain(stacked[c].values[i]) for c in cols]
        row += [_plain(stacked[v].values[i]) for v in vars_]
        rows.append(row)
    return header, rows


def _plain(v):
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return ""
    return v

"""Collect member run directories into one xarray Dataset / netCDF file.

Layout of the result (documented in workflows/README.md):
- grid sweeps: one dimension per swept parameter (m, n, c, dx, ranks, ... in sweep order);
  zip sweeps or loose run directories: one `member` dimension with the parameters as coordinates on it.
- gauges: water_level(..., time, gauge) [m], pressure(..., time, probe) [Pa], front_position(..., time) [m]
  on the time axis of the first completed member (others linearly interpolated onto it) or the union.
- wall sensors: wall_pressure / wall_pressure_filtered(..., wall_time, wall_probe) [Pa] on their own time axis
  (sampled at the sensors' rate, aligned as the gauges are; the filter window stays an attribute).
- profiles: bed_level / free_surface(..., profile_time, section, x) [m], on the finest member's x grid
  (others interpolated) and their own time axis `profile_time` (profiles are often written less often).
- per run: status, wall_time [s], steps, simulated_time [s], particles, ranks, device, exit_code,
  particles_per_phase(..., phase), pass_time(..., pass) [s]; where ranks or device is itself swept (a
  coordinate), the value the run reports is run_ranks / run_device.
Members that did not complete hold NaN (and "" for strings) and are listed in the `failed_members`
attribute, with the reason in `status`.
"""

from __future__ import annotations

import json
import os
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from scourhpc.sweep.analysis import common_axis, interp_along
from scourhpc.sweep.runs import MemberRun, load_member, lookup, member_dirs, parse_param_options, scene_of
from scourhpc.sweep.spec import ALIASES, RUN_KEYS, SweepError, key_units

GAUGE_VARS = {"water_level": ("time", "gauge"), "pressure": ("time", "probe"), "front_position": ("time",)}
WALL_VARS = {"wall_pressure": ("wall_time", "wall_probe"), "wall_pressure_filtered": ("wall_time", "wall_probe")}
PROFILE_VARS = {"bed_level": ("time", "section", "x"), "free_surface": ("time", "section", "x")}
LABEL_DIMS = ("gauge", "probe", "wall_probe", "section")


def _layout(runs: list[MemberRun], param_opts: list[tuple[str, str]]):
    """(kind, dims) where kind is 'grid' or 'member' and dims = [{name, key, values, units, long_name}]."""
    if param_opts:
        for r in runs:
            scene = scene_of(r)
            for name, key in param_opts:
                r.params[name] = r.meta.get(key) if key in RUN_KEYS else lookup(scene, key)
        dims = []
        for name, key in param_opts:
            units, long_name = (key_units(key) if key not in RUN_KEYS else ""), key
            if name in ALIASES:
                units, long_name = ALIASES[name][1], ALIASES[name][2]
            vals = _unique([r.params[name] for r in runs if r.params.get(name) is not None])
            dims.append({"name": name, "key": key, "values": vals, "units": units, "long_name": long_name})
        combos = {tuple(_hashable(r.params.get(d["name"])) for d in dims) for r in runs}
        full = int(np.prod([len(d["values"]) for d in dims])) if dims else 0
        ok = (len(combos) == len(runs) == full and all(None not in c for c in combos))
        return ("grid" if ok else "member"), dims
    infos = [r.info for r in runs if r.info]
    if len(infos) == len(runs) and infos:
        first = infos[0]
        sig = [(d["name"], d["key"]) for d in first.get("dims", [])]
        same = all([(d["name"], d["key"]) for d in i.get("dims", [])] == sig for i in infos)
        if same and sig:
            dims = []
            for d in first["dims"]:
                present = {_hashable(r.params.get(d["name"])) for r in runs}
                vals = [v for v in d["values"] if _hashable(v) in present]
                dims.append({**d, "values": vals})
            combine = {i.get("combine") for i in infos}
            cells = [tuple(_hashable(r.params.get(d["name"])) for d in dims) for r in runs]
            if combine == {"grid"} and len(set(cells)) == len(cells):
                return "grid", dims
            return "member", dims
    return "member", []


def _hashable(v: Any) -> Any:
    return tuple(v) if isinstance(v, list) else v


def _unique(vals: list) -> list:
    out: list = []
    for v in vals:
        if _hashable(v) not in [_hashable(o) for o in out]:
            out.append(v)
    try:
        return sorted(out)
    except TypeError:
        return out


def _labels(runs: list[MemberRun], attr: str, dim: str) -> list:
    labels: list = []
    for r in runs:
        ds = getattr(r, attr)
        if ds is not None and dim in ds.dims:
            vals = ds[dim].values if dim in ds.coords else np.arange(ds.sizes[dim])
            for v in vals.tolist():
                if v not in labels:
                    labels.append(v)
    return labels


def _label_coords(runs: list[MemberRun], attr: str, dim: str, labels: list) -> dict:
    """Coordinates along a label dimension (gauge_x, probe_z, section_y, ...), first member that has them."""
    coords: dict[str, tuple] = {}
    for r in runs:
        ds = getattr(r, attr)
        if ds is None or dim not in ds.dims:
            continue
        if dim not in ds.coords:
            ds = ds.assign_coords({dim: np.arange(ds.sizes[dim])})
        for name, v in ds.variables.items():
            ours = name.startswith(f"{dim}_") or name in ds.coords  # wall_normal_x, wall_filter_window, ...
            if name == dim or name in coords or v.dims != (dim,) or not ours:
                continue
            da = ds[name].reindex({dim: labels})
            coords[name] = (dim, np.asarray(da.values), dict(v.attrs))
    return coords


def _align(da: xr.DataArray, targets: dict[str, np.ndarray], interp_dims: set[str]) -> np.ndarray:
    for dim, new in targets.items():
        if dim not in da.dims:
            continue
        if dim in interp_dims:
            da = interp_along(da, dim, new)
        else:
            if dim not in da.coords:
                da = da.assign_coords({dim: np.arange(da.sizes[dim])})
            da = da.reindex({dim: new})
    return np.asarray(da.values, dtype=float)


def collect(paths: list[str | Path], *, time_axis: str = "first", x: np.ndarray | None = None,
            params: list[str] | None = None) -> xr.Dataset:
    """Build the combined dataset from run directories and/or sweep folders (see module docstring)."""
    if time_axis not in ("first", "union"):
        raise SweepError(f"time axis must be 'first' or 'union', got {time_axis!r}")
    dirs, sweep_info = member_dirs([Path(p) for p in paths])
    runs = [load_member(d) for d in dirs]
    for r in runs:
        known = (sweep_info or {}).get("member_params", {})
        if not r.info and r.name in known:
            r.info = {"params": known[r.name], "dims": sweep_info.get("dims", []),
                      "combine": sweep_info.get("combine")}
            r.params = dict(known[r.name])
    param_opts = parse_param_options(params or [])
    kind, dims = _layout(runs, param_opts)
    names = [d["name"] for d in dims]
    good = [r for r in runs if r.ok]

    if kind == "grid":
        shape = tuple(len(d["values"]) for d in dims)
        pos = {r.name: tuple(d["values"].index(r.params[d["name"]]) for d in dims) for r in runs}
        lead_dims = tuple(names)
        lead_coords: dict[str, Any] = {d["name"]: (d["name"], _coord_values(d["values"]), _param_attrs(d))
                                       for d in dims}
    else:
        shape = (len(runs),)
        pos = {r.name: (i,) for i, r in enumerate(runs)}
        lead_dims = ("member",)
        lead_coords = {"member": ("member", np.array([r.name for r in runs], dtype=object),
                                  {"long_name": "sweep member"})}
        for d in dims:
            vals = [r.params.get(d["name"]) for r in runs]
            lead_coords[d["name"]] = ("member", _coord_values(vals), _param_attrs(d))

    ds = xr.Dataset(coords=lead_coords)
    notes: dict[str, str] = {}

    # ---- gauges on a common time axis
    t_axes = [r.gauges["time"].values for r in good if r.gauges is not None and "time" in r.gauges.coords]
    t = common_axis(t_axes, time_axis)
    targets: dict[str, np.ndarray] = {"time": t}
    for dim in ("gauge", "probe"):
        targets[dim] = np.array(_labels(good, "gauges", dim), dtype=object)
    _fill(ds, good, pos, shape, lead_dims, "gauges", GAUGE_VARS, targets, {"time"}, {})
    if t.size:
        ds = ds.assign_coords(time=("time", t, _attrs_of(good, "gauges", "time", {"units": "s",
                                                                                   "long_name": "time"})))
        notes["time_alignment"] = _axis_note(t_axes, time_axis, "time", good)
    for dim in ("gauge", "probe"):
        if dim in ds.dims:
            ds = ds.assign_coords({dim: (dim, targets[dim].astype(str))})
            ds = ds.assign_coords(_label_coords(good, "gauges", dim, list(targets[dim])))

    # ---- wall sensors on their own time axis (kHz samples: not put on the gauges' axis)
    w_axes = [r.gauges["wall_time"].values for r in good if r.gauges is not None and "wall_time" in r.gauges.coords]
    if w_axes:
        wt = common_axis(w_axes, time_axis)
        wtargets = {"wall_time": wt, "wall_probe": np.array(_labels(good, "gauges", "wall_probe"), dtype=object)}
        _fill(ds, good, pos, shape, lead_dims, "gauges", WALL_VARS, wtargets, {"wall_time"}, {},
              keep=("filter", "filter_window", "filter_window_units"))
        ds = ds.assign_coords(wall_time=("wall_time", wt, _attrs_of(good, "gauges", "wall_time", {"units": "s"})),
                              wall_probe=("wall_probe", wtargets["wall_probe"].astype(str)))
        ds = ds.assign_coords(_label_coords(good, "gauges", "wall_probe", list(wtargets["wall_probe"])))
        notes["wall_time_alignment"] = _axis_note(w_axes, time_axis, "wall-sensor time", good)

    # ---- profiles on the finest (or given) x grid and their own time axis
    profs = [r.profiles for r in good if r.profiles is not None]
    p_axes = [p["time"].values for p in profs if "time" in p.coords]
    pt = common_axis(p_axes, time_axis)
    x_axes = [p["x"].values for p in profs if "x" in p.coords]
    xg = np.asarray(x, dtype=float) if x is not None else common_axis(x_axes, "finest")
    ptargets = {"time": pt, "x": xg, "section": np.array(_labels(good, "profiles", "section"), dtype=object)}
    _fill(ds, good, pos, shape, lead_dims, "profiles", PROFILE_VARS, ptargets, {"time", "x"},
          {"time": "profile_time"})
    if any(v in ds for v in PROFILE_VARS):
        tattrs = dict(_attrs_of(good, "profiles", "time", {"units": "s"}))
        tattrs["long_name"] = "time of the bed and free-surface profiles"
        ds = ds.assign_coords(profile_time=("profile_time", pt, tattrs),
                              x=("x", xg, _attrs_of(good, "profiles", "x",
                                                    {"units": "m", "long_name": "distance along the flume"})),
                              section=("section", ptargets["section"].astype(str)))
        ds = ds.assign_coords(_label_coords(good, "profiles", "section", list(ptargets["section"])))
        notes["x_alignment"] = ("given x grid" if x is not None else
                                "linear interpolation onto the finest member x grid"
                                if len({a.size for a in x_axes}) > 1 or not _all_equal(x_axes)
                                else "identical x grids, no interpolation")
        notes["profile_time_alignment"] = _axis_note(p_axes, time_axis, "profile time", good)

    _scalars(ds, runs, pos, shape, lead_dims)

    failed = [r.name for r in runs if not r.ok]
    ds.attrs.update({
        "Conventions": "CF-1.8",
        "title": f"scourhpc sweep {sweep_info.get('name')}" if sweep_info else "scourhpc collected runs",
        "source": "scourhpc collect",
        "history": f"{datetime.now(UTC).isoformat(timespec='seconds')} scourhpc collect "
                   f"({len(runs)} member(s), {len(good)} completed)",
        "sweep_layout": kind,
        "sweep_dims": " ".join(names) if kind == "grid" else "member",
        "sweep_parameters": " ".join(names),
        # space-separated names (member names have no spaces): netCDF gives one-element lists back as
        # plain strings, so a string is the only form that reads back the same; see analysis.failed_members
        "members": " ".join(r.name for r in runs),
        "failed_members": " ".join(failed),
        "n_failed": len(failed),
        **notes,
    })
    if sweep_info:
        ds.attrs.update({"sweep_name": str(sweep_info.get("name")), "sweep_base": str(sweep_info.get("base")),
                         "sweep_combine": str(sweep_info.get("combine"))})
    scenes = {str(r.gauges.attrs.get("scene", "")) for r in good if r.gauges is not None} - {""}
    if scenes:
        ds.attrs["scene"] = " ".join(sorted(scenes))
    for k in ("scourhpc_version", "version"):
        vals = {str(r.gauges.attrs[k]) for r in good if r.gauges is not None and k in r.gauges.attrs}
        if vals:
            ds.attrs["scourhpc_version"] = " ".join(sorted(vals))
            break
    return ds


def _all_equal(axes: list[np.ndarray]) -> bool:
    return all(a.shape == axes[0].shape and np.allclose(a, axes[0], rtol=1e-9, atol=0) for a in axes)


def _axis_note(axes: list[np.ndarray], how: str, what: str, good: list[MemberRun]) -> str:
    if not axes or _all_equal(axes):
        return f"identical {what} axes, no interpolation"
    if how == "first":
        return f"linear interpolation onto the {what} axis of member {good[0].name}"
    return f"linear interpolation onto the union of the {what} axes"


def _attrs_of(good: list[MemberRun], attr: str, var: str, default: dict) -> dict:
    for r in good:
        ds = getattr(r, attr)
        if ds is not None and var in ds.variables and ds[var].attrs:
            keep = ("units", "long_name", "standard_name", "axis")
            a = {k: v for k, v in ds[var].attrs.items() if k in keep}
            return {**default, **a}
    return dict(default)


def _fill(ds: xr.Dataset, good: list[MemberRun], pos: dict, shape: tuple, lead_dims: tuple, attr: str,
          spec: dict[str, tuple], targets: dict[str, np.ndarray], interp_dims: set[str],
          rename: dict[str, str], keep: tuple[str, ...] = ()) -> None:
    for var, vdims in spec.items():
        have = [r for r in good if getattr(r, attr) is not None and var in getattr(r, attr)]
        if not have:
            continue
        first = getattr(have[0], attr)[var]
        if tuple(first.dims) != vdims:
            raise SweepError(f"{have[0].dir}: {var} has dims {first.dims}, expected {vdims}")
        sizes = tuple(len(targets[d]) for d in vdims)
        arr = np.full(shape + sizes, np.nan)
        for r in have:
            da = getattr(r, attr)[var]
            if tuple(da.dims) != vdims:
                raise SweepError(f"{r.dir}: {var} has dims {da.dims}, expected {vdims}")
            arr[pos[r.name]] = _align(da, targets, interp_dims)
        out_dims = lead_dims + tuple(rename.get(d, d) for d in vdims)
        attrs = {k: v for k, v in first.attrs.items() if k in ("units", "long_name", "standard_name", *keep)}
        ds[var] = (out_dims, arr, attrs)


def _coord_values(vals: list) -> np.ndarray:
    if all(isinstance(v, bool) for v in vals):
        return np.array(vals, dtype=bool)
    if all(isinstance(v, int | float) and not isinstance(v, bool) for v in vals):
        return np.array(vals, dtype=float if any(isinstance(v, float) for v in vals) else np.int64)
    if all(isinstance(v, int | float) and not isinstance(v, bool) or v is None for v in vals):
        return np.array([np.nan if v is None else v for v in vals], dtype=float)
    return np.array(["" if v is None else str(v) for v in vals], dtype=object)


def _param_attrs(d: dict) -> dict:
    a = {"long_name": d.get("long_name") or d["name"], "scene_key": d["key"]}
    if d.get("units"):
        a["units"] = d["units"]
    return a


def _device_text(meta: dict) -> str:
    dev = meta.get("devices", meta.get("device", ""))
    if isinstance(dev, list | tuple):
        uniq: list[str] = []
        for x in dev:
            if str(x) not in uniq:
                uniq.append(str(x))
        return ",".join(uniq)
    if isinstance(dev, dict):
        return ",".join(sorted({str(v) for v in dev.values()}))
    return str(dev)


def _number(v: Any) -> float:
    if isinstance(v, bool) or v is None:
        return np.nan
    if isinstance(v, dict):
        v = sum(x for x in v.values() if isinstance(x, int | float))
    try:
        return float(v)
    except (TypeError, ValueError):
        return np.nan


def _scalars(ds: xr.Dataset, runs: list[MemberRun], pos: dict, shape: tuple, lead_dims: tuple) -> None:
    floats = {
        "wall_time": ("s", "wall-clock time of the run"),
        "steps": ("1", "time steps taken"),
        "simulated_time": ("s", "simulated time reached"),
        "particles": ("1", "number of particles (all phases)"),
        "ranks": ("1", "MPI ranks"),
        "exit_code": ("1", "exit status of the member's last run command"),
    }
    arrays = {k: np.full(shape, np.nan) for k in floats}
    status = np.full(shape, "missing", dtype=object)
    device = np.full(shape, "", dtype=object)
    phases = sorted({p for r in runs if r.ok and isinstance(r.meta.get("particles"), dict)
                     for p in r.meta["particles"]})
    passes = sorted({p for r in runs if r.ok and isinstance(r.meta.get("time_per_pass"), dict)
                     for p in r.meta["time_per_pass"]})
    per_phase = np.full(shape + (len(phases),), np.nan)
    per_pass = np.full(shape + (len(passes),), np.nan)
    for r in runs:
        i = pos[r.name]
        status[i] = r.status
        if r.attempt.get("exit_code") is not None:
            arrays["exit_code"][i] = _number(r.attempt.get("exit_code"))
        if not r.ok:
            continue
        for k in ("wall_time", "steps", "simulated_time", "particles", "ranks"):
            arrays[k][i] = _number(r.meta.get(k))
        device[i] = _device_text(r.meta)
        if isinstance(r.meta.get("particles"), dict):
            for j, p in enumerate(phases):
                per_phase[i + (j,)] = _number(r.meta["particles"].get(p))
        if isinstance(r.meta.get("time_per_pass"), dict):
            for j, p in enumerate(passes):
                per_pass[i + (j,)] = _number(r.meta["time_per_pass"].get(p))
    def name(k: str) -> str:
        # a swept `ranks` or `device` is a coordinate; what the run reports goes beside it as run_<name>
        return f"run_{k}" if k in ds.coords else k

    for k, (units, long_name) in floats.items():
        ds[name(k)] = (lead_dims, arrays[k], {"units": units, "long_name": long_name})
    ds[name("status")] = (lead_dims, status.astype(str), {"long_name": "run status (run.json, or missing)"})
    ds[name("device")] = (lead_dims, device.astype(str), {"long_name": "device(s) the ranks ran on"})
    if "member" not in ds.dims:
        names = np.full(shape, "", dtype=object)
        for r in runs:
            names[pos[r.name]] = r.name
        ds["member_name"] = (lead_dims, names.astype(str), {"long_name": "member folder name"})
    if phases:
        ds["particles_per_phase"] = (lead_dims + ("phase",), per_phase,
                                     {"units": "1", "long_name": "number of particles per phase"})
    if passes:
        ds["pass_time"] = (lead_dims + ("pass",), per_pass,
                           {"units": "s", "long_name": "wall-clock time spent per solver pass"})
    if phases:
        ds.coords["phase"] = ("phase", np.array(phases, dtype=str))
    if passes:
        ds.coords["pass"] = ("pass", np.array(passes, dtype=str))


def write_netcdf(ds: xr.Dataset, path: str | Path) -> Path:
    """Write atomically: a temporary file in the same folder, then os.replace (readers never see half)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    out = ds.copy()
    enc = {k: {"zlib": True, "complevel": 4} for k, v in out.data_vars.items() if v.dtype.kind == "f"}
    try:
        out.to_netcdf(tmp, engine="netcdf4", encoding=enc)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def summary(ds: xr.Dataset) -> str:
    n = len(str(ds.attrs.get("members", "")).split())
    return f"{n} member(s), {ds.attrs.get('n_failed', 0)} failed; dims {json.dumps(dict(ds.sizes))}"

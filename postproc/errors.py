#!/usr/bin/env python3
"""RMS errors of every sweep member against a reference, as a table (netCDF + CSV).

    python postproc/errors.py SWEEP.nc --var front_position REFERENCE [--out errors.nc]

REFERENCE is one of
  --ref-run DIR          another run directory (same gauge/probe/section names)
  --ref-member NAME      a member of the sweep: its folder name or "dx=0.0014,ranks=1"
  --ref-csv FILE         measured data: columns --csv-x / --csv-y (index or header name), mapped to SI with
                         --x-scale/--x-offset and --y-scale/--y-offset; x is time for gauge variables and
                         distance along the flume for profiles
  --ref-expr EXPR        an analytic expression of t (gauges) or x (profiles), numpy functions, g = 9.81
Time series are compared over time (optionally --t-min/--t-max), profiles along x at --profile-time (default
the last). The reference is linearly interpolated onto each member's samples; samples outside its range are
left out. Example, Martin & Moyce (1952) against a dam-break resolution sweep (a = 0.05715 m):
  python postproc/errors.py sweep.nc --var front_position \\
      --ref-csv reference/martin_moyce_1952/mm1952_n2_2_a2.25in.csv \\
      --x-scale 0.053970 --y-scale 0.05715        # t = T / sqrt(2g/a), x = Z a
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import xarray as xr

from scourhpc.sweep.analysis import (
    error_table,
    reference_from_csv,
    reference_from_expression,
    reference_from_member,
    reference_from_run,
    rms_error,
    select_series,
    table_rows,
)
from scourhpc.sweep.collect import write_netcdf


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    p.add_argument("sweep", help="collected sweep netCDF (scourhpc collect)")
    p.add_argument("--var", required=True,
                   help="water_level, pressure, front_position, bed_level or free_surface")
    p.add_argument("--gauge"), p.add_argument("--probe"), p.add_argument("--section")
    p.add_argument("--profile-time", type=float, default=None, help="profile time [s] (default: the last)")
    p.add_argument("--t-min", type=float, default=None, help="compare from this time [s]")
    p.add_argument("--t-max", type=float, default=None, help="compare up to this time [s]")
    ref = p.add_mutually_exclusive_group(required=True)
    ref.add_argument("--ref-run"), ref.add_argument("--ref-member"), ref.add_argument("--ref-csv")
    ref.add_argument("--ref-expr")
    p.add_argument("--csv-x", default="0"), p.add_argument("--csv-y", default="1")
    for k in ("x-scale", "y-scale"):
        p.add_argument(f"--{k}", type=float, default=1.0)
    for k in ("x-offset", "y-offset"):
        p.add_argument(f"--{k}", type=float, default=0.0)
    p.add_argument("--out", default="errors.nc",
                   help="netCDF table (a .csv with the same stem is written too)")
    return p


def compute(ds: xr.Dataset, args: argparse.Namespace) -> xr.Dataset:
    select = {"gauge": args.gauge, "probe": args.probe, "section": args.section}
    series, along = select_series(ds, args.var, profile_time=args.profile_time, **select)
    if along == "time" and (args.t_min is not None or args.t_max is not None):
        series = series.sel(time=slice(args.t_min, args.t_max))
    units = series.attrs.get("units", "")
    if args.ref_run:
        sel = {k: v for k, v in select.items() if v is not None}
        ref = reference_from_run(args.ref_run, args.var, profile_time=args.profile_time, **sel)
        source = f"run {Path(args.ref_run).name}"
    elif args.ref_member:
        ref = reference_from_member(ds, series, args.ref_member)
        source = f"member {args.ref_member}"
    elif args.ref_csv:
        ref = reference_from_csv(args.ref_csv, along, args.csv_x, args.csv_y, args.x_scale, args.y_scale,
                                 args.x_offset, args.y_offset, units)
        source = f"measured data {Path(args.ref_csv).name}"
    else:
        ref = reference_from_expression(args.ref_expr, "t" if along == "time" else "x",
                                        series[along].values, units)
        ref = ref.rename({"t": "time"}) if along == "time" else ref
        source = f"expression {args.ref_expr}"
    err = rms_error(series, ref, along)
    table = error_table(ds, err)
    path = args.ref_csv or args.ref_run
    if path:
        table.attrs["reference_path"] = str(Path(path).resolve())
    table.attrs.update({"variable": args.var, "reference": source, "compared_along": along,
                        "title": f"RMS error of {args.var} against {source}"})
    if args.ref_member:
        table.attrs["reference_member"] = args.ref_member
    for k, v in select.items():
        if v is not None:
            table.attrs[k] = v
    return table


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    with xr.open_dataset(args.sweep) as ds:
        ds = ds.load()
    try:
        table = compute(ds, args)
    except (ValueError, OSError, KeyError) as e:
        print(f"errors.py: {e}", file=sys.stderr)
        return 2
    out = Path(args.out)
    write_netcdf(table, out)
    header, rows = table_rows(table)
    csv_path = out.with_suffix(".csv")
    with open(csv_path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows(rows)
    print(f"wrote {out} and {csv_path}")
    for r in rows:
        print("  " + ", ".join(f"{h}={v}" for h, v in zip(header, r, strict=True)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

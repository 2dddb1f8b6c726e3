#!/usr/bin/env python3
"""Error against cost per member: what accuracy costs in time.

    python postproc/cost_accuracy.py errors.nc [--out cost_accuracy.png] [--colour dx]

Reads the table of postproc/errors.py (rms_error and wall_time per member) and plots RMS error against
wall-clock time on log axes, one labelled point per member, coloured by one sweep parameter. The reference
member (error 0) and members that failed are left out and named in the caption.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import xarray as xr  # noqa: E402

from scourhpc.sweep.analysis import label_coords, member_labels, stack_members  # noqa: E402


def plot(table: xr.Dataset, out: Path, colour: str | None = None, cost: str = "wall_time") -> Path:
    if cost not in table:
        raise ValueError(f"no {cost!r} in the table (have: {', '.join(table.data_vars)})")
    st = stack_members(table, table)
    cands = label_coords(table)
    labels = member_labels(st, cands)
    err = st["rms_error"].values.astype(float)
    c = st[cost].values.astype(float)
    ok = np.isfinite(err) & np.isfinite(c) & (err > 0) & (c > 0)
    left = [labels[i] for i in np.flatnonzero(~ok)]
    fig, ax = plt.subplots(figsize=(7, 5))
    if colour is not None and colour not in st.coords:
        raise ValueError(f"--colour {colour!r} is not a sweep parameter (have: {', '.join(cands)})")
    numeric = [d for d in cands if d in st.coords and st[d].dtype.kind in "iuf"]
    colour = colour or (numeric[0] if numeric else None)
    if colour and st[colour].dtype.kind in "iuf":
        sc = ax.scatter(c[ok], err[ok], c=st[colour].values[ok].astype(float), cmap="viridis", s=40,
                        zorder=3)
        cb = fig.colorbar(sc, ax=ax)
        units = st[colour].attrs.get("units", "")
        cb.set_label(f"{colour} [{units}]" if units else colour)
    else:
        ax.scatter(c[ok], err[ok], s=40, zorder=3)
    for i in np.flatnonzero(ok):
        ax.annotate(labels[i], (c[i], err[i]), fontsize=7, xytext=(4, 4), textcoords="offset points")
    if ok.sum() > 0:
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.margins(x=0.25, y=0.15)   # room for the point labels
    cost_units = table[cost].attrs.get("units", "s")
    ax.set_xlabel({"wall_time": "wall-clock time"}.get(cost, cost) + f" [{cost_units}]")
    var = table.attrs.get("variable", "value")
    ax.set_ylabel(f"RMS error of {var} [{table['rms_error'].attrs.get('units', '-')}]")
    ax.set_title(f"accuracy vs cost: {table.attrs.get('reference', '')}", fontsize=9)
    ax.grid(alpha=0.3, which="both")
    if left:
        fig.text(0.01, 0.01, "not shown (reference, failed or no overlap): " + "; ".join(left), fontsize=6)
    fig.tight_layout(rect=(0, 0.03 if left else 0, 1, 1))
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("errors", help="table written by postproc/errors.py")
    p.add_argument("--out", default="cost_accuracy.png")
    p.add_argument("--colour", default=None, help="sweep parameter to colour by (default: the first)")
    p.add_argument("--cost", default="wall_time", help="cost variable (wall_time, particles, steps)")
    args = p.parse_args(argv)
    with xr.open_dataset(args.errors) as t:
        table = t.load()
    try:
        path = plot(table, Path(args.out), args.colour, args.cost)
    except ValueError as e:
        print(f"cost_accuracy.py: {e}", file=sys.stderr)
        return 2
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""SPHERIC Test 2 (dambreak3d) gauges from a run made of resumed segments: one gauges file, and a summary.

  python workflows/bench/spheric_gauges.py OUT.nc SEG_DIR [SEG_DIR ...]

Joins the segments' gauges.nc along time (a resumed segment starts at its predecessor's last sample: the duplicate
is dropped) and prints, per water-level gauge, its largest level and when, and whether any reading is a dry lid
(> 0.9 m: the tank is 1 m high, the water 0.55 m); per pressure sensor, the first impact's raw and 5 ms filtered peak
of the wall sensor beside the Shepard probe's peak at the same place, and the mean over t = 2-5 s, in Pa.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import xarray as xr


def join(segs: list[Path]) -> xr.Dataset:
    parts = [xr.open_dataset(s / "gauges.nc").load() for s in segs]
    out = parts[0]
    for p in parts[1:]:
        a = p.sel(time=p.time > out.time.values[-1] + 1e-9)
        b = p.sel(wall_time=p.wall_time > out.wall_time.values[-1] + 1e-9)
        t_vars = [v for v in p.data_vars if "time" in p[v].dims]
        w_vars = [v for v in p.data_vars if "wall_time" in p[v].dims]
        out = xr.merge([xr.concat([out[t_vars], a[t_vars]], "time"), xr.concat([out[w_vars], b[w_vars]], "wall_time")],
                       combine_attrs="override")
    return out


def main() -> None:
    dest, segs = Path(sys.argv[1]), [Path(s) for s in sys.argv[2:]]
    ds = join(segs)
    dest.parent.mkdir(parents=True, exist_ok=True)
    ds.to_netcdf(dest)
    t = ds.time.values
    print(f"{dest.name}: t = {t[0]:g} .. {t[-1]:g} s, {t.size} level samples, {ds.wall_time.size} wall samples")
    print("| gauge | max level [m] | at t [s] | level at end [m] | dry-lid readings |")
    print("|---|---|---|---|---|")
    for g in ds.gauge.values:
        h = ds.water_level.sel(gauge=g).values
        k = int(np.nanargmax(h))
        print(f"| {g} | {h[k]:.3f} | {t[k]:.2f} | {h[-1]:.3f} | {int(np.sum(h > 0.9))} |")
    tw = ds.wall_time.values
    print("| sensor | wall raw peak [Pa] | at t [s] | wall 5 ms peak [Pa] | Shepard probe peak [Pa] | "
          "wall mean 2-5 s | probe mean 2-5 s |")
    print("|---|---|---|---|---|---|---|")
    first = (tw < 1.0)
    for s in ds.wall_probe.values:
        raw = ds.wall_pressure.sel(wall_probe=s).values
        filt = ds.wall_pressure_filtered.sel(wall_probe=s).values
        pr = ds.pressure.sel(probe=s).values if s in ds.probe.values else np.full(t.size, np.nan)
        k = int(np.nanargmax(np.where(first, raw, -np.inf)))
        late_w, late_p = (tw >= 2) & (tw <= 5), (t >= 2) & (t <= 5)
        print(f"| {s} | {raw[k]:.0f} | {tw[k]:.3f} | {np.nanmax(filt[first]):.0f} | {np.nanmax(pr[t < 1.0]):.0f} | "
              f"{np.nanmean(raw[late_w]):.0f} | {np.nanmean(pr[late_p]):.0f} |")


if __name__ == "__main__":
    main()

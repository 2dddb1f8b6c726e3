"""Wall-pressure noise and its cures, measured (issue 27 item 3) on the built-in `wallimpact2d` dam break.

  python workflows/bench/wall_pressure.py [--dx-over-h 30 60] [--delta 0.05 0.1 0.2] [--shifting off on]
                                          [--boundary dbc mdbc] [--end-T 4.0] [--fine-default-only]
                                          [--device cpu] [--out DIR]

Runs every combination (each as `python -m scourhpc run wallimpact2d --set ...`, one at a time) and measures,
at each wall sensor (S3mm, S15mm, S30mm, S80mm), from the raw 2 kHz trace `wall_pressure` of gauges.nc:
  noise  std of (raw - its 5 ms centred moving average) over T = t sqrt(g/H) in [2.0, T_end]
  peak   the largest raw sample, and the largest of the 5 ms average
  mean   the mean raw pressure over T in [2.6, 3.5] (the window of issue 27)
all in units of rho g H (H = 0.3 m), with the run's wall time and step count. --fine-default-only runs the finer
resolutions (dx-over-h after the first) only with the first delta and shifting values (both boundaries): a CPU
budget. Prints a markdown table and writes wall_pressure.md / wall_pressure.json under --out.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import xarray as xr

from scourhpc.io.filters import moving_average

H, RHO, G = 0.3, 1000.0, 9.81
T_SCALE = math.sqrt(H / G)  # t = T sqrt(H / g)
SENSORS = ("S3mm", "S15mm", "S30mm", "S80mm")


def metrics(t: np.ndarray, p: np.ndarray, t_end: float) -> dict:
    """Noise, peaks and post-impact mean of one raw trace p(t) [Pa], in units of rho g H."""
    ok = np.isfinite(p)
    t, p = t[ok], p[ok]
    ma = moving_average(t, p, 0.005)
    T = t / T_SCALE
    late = T >= 2.0
    win = (T >= 2.6) & (T <= 3.5)
    scale = RHO * G * H
    return {"noise": float(np.std((p - ma)[late]) / scale) if late.any() else math.nan,
            "peak": float(p.max() / scale), "peak_ma5": float(ma.max() / scale),
            "t_peak_T": float(T[int(np.argmax(p))]),
            "mean_2.6_3.5": float(p[win].mean() / scale) if win.any() else math.nan}


def run_one(out: Path, dx: float, delta: float, shifting: bool, boundary: str, end: float, device: str) -> dict:
    name = f"dx{dx:g}_d{delta:g}_s{int(shifting)}_{boundary}"
    run = out / name
    sets = [f"scene.dx={dx}", f"scene.end_time={end}", f"physics.delta_sph={delta}",
            f"physics.shifting={'true' if shifting else 'false'}", f'physics.boundary="{boundary}"',
            "output.snapshot_interval=10.0"]
    cmd = [sys.executable, "-m", "scourhpc", "run", "wallimpact2d", "--device", device, "--out", str(run),
           "--no-progress", "--overwrite"] + [a for s in sets for a in ("--set", s)]
    t0 = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, "PYTHONUNBUFFERED": "1"})
    wall = time.perf_counter() - t0
    row = {"run": name, "dx": dx, "H_over_dx": round(H / dx), "delta": delta, "shifting": shifting,
           "boundary": boundary, "rc": r.returncode, "process_wall_s": wall}
    info_path = run / "run.json"
    if info_path.exists():
        info = json.loads(info_path.read_text())
        row.update(status=info.get("status"), steps=info.get("steps"), wall_s=info.get("wall_time"),
                   n_particles=info.get("n_particles"), simulated_time=info.get("simulated_time"))
    if r.returncode != 0:
        row["error"] = (r.stderr or r.stdout)[-400:]
    gp = run / "gauges.nc"
    if gp.exists():
        with xr.open_dataset(gp) as ds:
            t = ds["wall_time"].values
            for s in SENSORS:
                row[s] = metrics(t, ds["wall_pressure"].sel(wall_probe=s).values, end)
    return row


def table(rows: list[dict]) -> str:
    head = ("| H/dx | delta | shift | boundary | wall s | steps | " +
            " | ".join(f"{s} noise / peak / peak5ms / mean" for s in SENSORS) + " |")
    lines = [head, "|" + "---|" * (6 + len(SENSORS))]
    for r in rows:
        cells = [str(r["H_over_dx"]), f"{r['delta']:g}", "on" if r["shifting"] else "off", r["boundary"],
                 f"{r.get('wall_s') or math.nan:.0f}", str(r.get("steps", "-"))]
        for s in SENSORS:
            m = r.get(s)
            cells.append("failed" if m is None else
                         f"{m['noise']:.2f} / {m['peak']:.2f} / {m['peak_ma5']:.2f} / {m['mean_2.6_3.5']:.2f}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dx-over-h", type=int, nargs="+", default=[30, 60], help="H / dx values")
    ap.add_argument("--delta", type=float, nargs="+", default=[0.1, 0.05, 0.2])
    ap.add_argument("--shifting", nargs="+", default=["off", "on"], choices=["off", "on"])
    ap.add_argument("--boundary", nargs="+", default=["dbc", "mdbc"], choices=["dbc", "mdbc"])
    ap.add_argument("--end-T", type=float, default=4.0, help="end time in T = t sqrt(g/H)")
    ap.add_argument("--fine-default-only", action="store_true")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--out", type=Path, default=Path("runs/bench_wall_pressure"))
    ap.add_argument("--jobs", type=int, default=1, help="members run side by side (a GPU is launch-bound at 2-D "
                    "sizes: wall times are then shared ones)")
    a = ap.parse_args()
    a.out.mkdir(parents=True, exist_ok=True)
    end = a.end_T * T_SCALE
    rows = []
    members = []
    for k, n in enumerate(a.dx_over_h):
        deltas, shifts = a.delta, a.shifting
        if k and a.fine_default_only:
            deltas, shifts = deltas[:1], shifts[:1]
        members += [(H / n, delta, shift == "on", bnd)
                    for delta, shift, bnd in itertools.product(deltas, shifts, a.boundary)]
    with ThreadPoolExecutor(max(1, a.jobs)) as pool:  # each member is its own process: threads only wait
        for row in pool.map(lambda m: run_one(a.out, *m, end, a.device), members):
            rows.append(row)
            print(table([row]).splitlines()[-1], flush=True)
            (a.out / "wall_pressure.json").write_text(json.dumps(rows, indent=1))
    text = (f"wallimpact2d to T = {a.end_T:g} (t = {end:.3f} s), device {a.device}; pressures in rho g H = "
            f"{RHO * G * H:.0f} Pa; noise = std(raw - 5 ms average) over T >= 2; mean over T in [2.6, 3.5]\n\n"
            + table(rows) + "\n")
    (a.out / "wall_pressure.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()

"""What accuracy costs in time on the Martin & Moyce (1952) dam break: a table from a collected sweep.

  scourhpc sweep workflows/cost_accuracy.toml
  python workflows/bench/cost_accuracy_dambreak.py runs/sweep-cost_accuracy/sweep.nc [--out DIR]

For every member (dx x viscosity) of the sweep of `dambreak2d`: wall time, steps, particles, particle-steps/s,
and three errors of the surge front Z(T) = x/a at T = t sqrt(2g/a) <= 3 (a = 0.05715 m):
  - against the measurements (reference/martin_moyce_1952 in the repository): RMS and largest relative error at the
    data points, raw and after the one time offset |dT| <= 0.4 that fits best (the release delay of the gate);
  - against the finest member with the same viscosity (self-convergence): RMS relative difference over T <= 3.
Prints a markdown table and writes cost_accuracy_dambreak.json under --out.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import xarray as xr

A, G = 0.05715, 9.81
MM = Path(__file__).resolve().parents[2] / "reference/martin_moyce_1952/mm1952_n2_2_a2.25in.csv"


def mm_errors(T: np.ndarray, Z: np.ndarray, mm: np.ndarray) -> dict:
    """Relative front errors at the measured points (T <= 3): raw, and after the best time offset."""
    mm = mm[mm[:, 0] <= 3.0]
    raw = np.interp(mm[:, 0], T, Z) / mm[:, 1] - 1
    shifts = np.linspace(-0.4, 0.4, 161)
    worst = [np.max(np.abs(np.interp(mm[:, 0] - s, T, Z) / mm[:, 1] - 1)) for s in shifts]
    k = int(np.argmin(worst))
    return {"mm_rms": float(np.sqrt(np.mean(raw**2))), "mm_max": float(np.max(np.abs(raw))),
            "mm_fit_max": float(worst[k]), "mm_fit_dT": float(shifts[k])}


def table(ds: xr.Dataset, mm: np.ndarray, by: str = "viscosity") -> list[dict]:
    """One row per (dx, `by`) member; `by` is the sweep's other dimension (viscosity, boundary, ...)."""
    T = ds.time.values * np.sqrt(2 * G / A)
    keep = T <= 3.0
    finest = ds.dx.values.min()
    rows = []
    for visc in ds[by].values:
        zref = ds.front_position.sel({"dx": finest, by: visc}).values / A
        for dx in ds.dx.values:
            m = ds.sel({"dx": dx, by: visc})
            Z = m.front_position.values / A
            ok = keep & np.isfinite(Z) & np.isfinite(zref)
            n = float(m.particles_per_phase.sum())
            steps, wall = float(m.steps), float(m.wall_time)
            row = {"dx": float(dx), "a_over_dx": float(A / dx), by: str(visc), "particles": int(n),
                   "steps": int(steps), "wall_s": wall, "particle_steps_per_s": n * steps / wall,
                   **mm_errors(T[np.isfinite(Z)], Z[np.isfinite(Z)], mm),
                   "self_rms": float(np.sqrt(np.mean((Z[ok] / zref[ok] - 1) ** 2))) if dx != finest else 0.0,
                   "status": str(m.status.values)}
            rows.append(row)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("sweep", type=Path)
    ap.add_argument("--ref", type=Path, default=MM)
    ap.add_argument("--out", type=Path, default=Path("workflows/bench/results"))
    ap.add_argument("--by", default="viscosity", help="the sweep's dimension besides dx (default viscosity)")
    a = ap.parse_args()
    rows = table(xr.open_dataset(a.sweep), np.loadtxt(a.ref, delimiter=",", skiprows=1), a.by)
    print(f"| dx | {a.by} | particles | steps | wall [s] | particle-steps/s | vs MM: RMS / max | vs MM, fitted dT: "
          "max (dT) | vs finest: RMS |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| a/{r['a_over_dx']:.0f} | {r[a.by]} | {r['particles']:,} | {r['steps']:,} | {r['wall_s']:.1f} "
              f"| {r['particle_steps_per_s']:.3g} | {100 * r['mm_rms']:.1f} % / {100 * r['mm_max']:.1f} % "
              f"| {100 * r['mm_fit_max']:.1f} % ({r['mm_fit_dT']:+.3f}) | {100 * r['self_rms']:.2f} % |")
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "cost_accuracy_dambreak.json").write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()

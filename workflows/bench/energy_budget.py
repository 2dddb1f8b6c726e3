"""Energy budget of a run, per phase: where the energy that the stability monitor's check counts goes.

  python workflows/bench/energy_budget.py SCENE [--set K=V ...] [--end 0.5] [--every 0.02] [--device cpu]
         [--out FILE.json]

Steps SCENE (a built-in name or a .toml) with the energy check off and prints, every --every seconds of simulated
time, the change since t = 0 of the total kinetic + potential + internal energy that `Monitor.check` compares
with `stability.energy_growth` (monitor.py), and per mobile phase its kinetic energy and the change of its
potential energy -m g.x. A closed scene without sources must lose energy (viscosity, delta-SPH); a phase whose
potential energy climbs while its kinetic energy stays small is being lifted by a force that does no book-kept
work (BENCHMARKS.md, "Erosion", session 16: the 0.6 m bed of erodible_dambreak2d). Writes the series as JSON.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from scourhpc.scene import load_scene
from scourhpc.solver import Solver


def budget(s: Solver) -> dict:
    """Totals as the monitor counts them, and per mobile phase KE and PE (float64, from a host copy)."""
    d = s.diagnostics()
    h = s.state.host()
    t = s.model.table
    ph = h["phase"]
    m = t.mass[ph].astype(np.float64)
    x = h["position"].astype(np.float64)
    v = h["velocity"].astype(np.float64)
    g = np.asarray(s.scene.gravity[: x.shape[1]], np.float64)
    out = {"kinetic": d["kinetic_energy"], "potential": d["potential_energy"], "internal": d["internal_energy"]}
    for k, name in enumerate(t.names):
        if t.kind[k] >= 2:  # walls
            continue
        sel = ph == k
        out[f"{name}_kinetic"] = float(0.5 * np.sum(m[sel] * np.sum(v[sel] ** 2, axis=1)))
        out[f"{name}_potential"] = float(-np.sum(m[sel] * (x[sel] @ g)))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--end", type=float, default=0.5)
    ap.add_argument("--every", type=float, default=0.02)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--out", type=Path, default=None)
    a = ap.parse_args()
    sc = load_scene(a.scene, a.set + ["stability.energy_growth=1e30"])  # measured here, not checked
    s = Solver(sc, a.device)
    rows: list[dict] = []
    e0: dict | None = None
    next_t = 0.0
    while True:
        if s.time >= next_t - 1e-12 or s.time >= a.end:
            b = budget(s)
            e0 = e0 or b
            row = {"time": s.time, "steps": s.step_count,
                   "d_total": (b["kinetic"] + b["potential"] + b["internal"])
                   - (e0["kinetic"] + e0["potential"] + e0["internal"]),
                   "d_internal": b["internal"] - e0["internal"], "kinetic": b["kinetic"]}
            for k in b:
                if k.endswith("_kinetic"):
                    row[k] = b[k]
                elif k.endswith("_potential"):
                    row["d_" + k] = b[k] - e0[k]
            rows.append(row)
            print(" ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in row.items()),
                  flush=True)
            if a.out:
                tmp = a.out.with_suffix(".tmp")
                tmp.write_text(json.dumps({"scene": a.scene, "set": a.set, "device": a.device, "rows": rows},
                                          indent=1))
                tmp.replace(a.out)
            next_t += a.every
        if s.time >= a.end:
            break
        s.step(t_cap=next_t)


if __name__ == "__main__":
    main()

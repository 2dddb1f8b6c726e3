"""Where the surge loses its momentum: the pressure force on the water from each other phase, from snapshots.

  python workflows/bench/interface_drag.py RUN_DIR [RUN_DIR ...] [--bin 0.1] [--json OUT.json]

RUN_DIRs are one run or the segments of a resumed run (in order). Per snapshot: the water's x-momentum, the tip of
the surge (largest x of a water particle with at least 3 water neighbours in 2h), and the x-force on the water
from every other phase and from the walls, split into the back wall (x below the upstream end of the water block)
and the rest (floor or bed), with the floor/bed force per x-bin, and the pressure of the floor's or bed's top
row between the gate (x = 0) and the tip: its mean and the rms of its deviation from a 5-particle running mean.
The force is the pressure part of eq. 3.5, F_i = -sum_j m_i m_j (p_i + p_j) / (rho_i rho_j) grad_i W_ij, summed in
float64 over the snapshot's particles with the masses of the solver's phase table. Viscous parts are left out: in
erodible_dambreak2d the water's viscosity is 1e-6 Pa s and the cross-phase viscosity is their harmonic mean
(effects/interface_viscosity.py).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from scourhpc.effects.kernel import grad_w_np
from scourhpc.io.snapshots import read_snapshot


def pairs_within(pos: np.ndarray, targets: np.ndarray, radius: float, chunk: int = 256) -> tuple[np.ndarray, ...]:
    """All (i, j), i in targets, j != i with |x_i - x_j| < radius (brute force in chunks: small runs only)."""
    ii, jj = [], []
    for c in np.array_split(targets, max(1, len(targets) // chunk)):
        d2 = ((pos[c, None, :] - pos[None, :, :]) ** 2).sum(-1)
        a, b = np.nonzero(d2 < radius * radius)
        keep = c[a] != b
        ii.append(c[a][keep])
        jj.append(b[keep])
    return np.concatenate(ii), np.concatenate(jj)


def pressure_forces(pos, rho, p, mass, h, i, j) -> np.ndarray:
    """Pressure part of eq. 3.5 for each pair (i, j): the force on i from j (float64, rows of dim)."""
    g = grad_w_np(pos[i] - pos[j], h, pos.shape[1])
    return -(mass[i] * mass[j] * (p[i] + p[j]) / (rho[i] * rho[j]))[:, None] * g


def surge_tip(pos: np.ndarray, water: np.ndarray, h: float, min_neighbours: int = 3) -> float:
    """Largest x of a water particle with at least min_neighbours water neighbours within 2h."""
    pw = pos[water]
    for k in np.argsort(-pw[:, 0]):
        if np.sum(((pw - pw[k]) ** 2).sum(-1) < 4 * h * h) - 1 >= min_neighbours:
            return float(pw[k, 0])
    return float("nan")


def top_row_roughness(pos: np.ndarray, p: np.ndarray, row: np.ndarray, x0: float, x1: float,
                      dx: float) -> tuple[float, float]:
    """Mean pressure of the top layer of the particles `row` (a floor or a bed) for x in [x0, x1), and the rms of
    its deviation from a 5-particle running mean along x: the pressure carpet under the water."""
    span = row & (pos[:, 0] >= x0) & (pos[:, 0] < x1)
    if span.sum() < 5:
        return float("nan"), float("nan")
    top = span & (pos[:, -1] > pos[span, -1].max() - 0.5 * dx)
    q = p[top][np.argsort(pos[top, 0])]
    if len(q) < 5:
        return float("nan"), float("nan")
    smooth = np.convolve(q, np.ones(5) / 5.0, "valid")
    return float(q.mean()), float(np.sqrt(np.mean((q[2:-2] - smooth) ** 2)))


def budget(snapshot: Path, mass_of: dict[str, float], x_back: float, edges: np.ndarray,
           after: float = -np.inf) -> dict | None:
    """The row of one snapshot; None for a snapshot at or before `after` (a resumed segment's first one)."""
    d, at = read_snapshot(snapshot)
    if float(at["time"]) <= after:
        return None
    names = [str(n) for n in at["phase_names"]]
    pos, rho, p, ph = d["position"], d["density"], d["pressure"], d["phase"]
    dx, h = float(at["dx"]), float(at["h"])
    mass = np.array([mass_of[n] for n in names])[ph]
    water = np.nonzero(ph == names.index("water"))[0]
    i, j = pairs_within(pos, water, 2 * h)
    f = pressure_forces(pos, rho, p, mass, h, i, j)[:, 0]
    back = pos[j, 0] < x_back
    row = {"time": float(at["time"]), "water_px": float((mass[water] * d["velocity"][water, 0]).sum()),
           "tip_m": surge_tip(pos, ph == names.index("water"), h), "back_wall_fx": float(f[back].sum())}
    bed = ~back & (ph[j] != names.index("water"))
    for k, n in enumerate(names):
        if n != "water":
            row[f"{n}_fx"] = float(f[~back & (ph[j] == k)].sum())
    under = ph == names.index("sediment" if "sediment" in names else "wall")  # the bed, else the floor
    row["top_row_p_mean"], row["top_row_p_rms"] = top_row_roughness(pos, p, under, 0.0, row["tip_m"], dx)
    xi = pos[i, 0]
    row["bed_fx_per_bin"] = [float(f[bed & (xi >= a) & (xi < b)].sum()) for a, b in zip(edges[:-1], edges[1:])]
    return row


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--bin", type=float, default=0.1, help="x-bin width of the floor/bed force [m]")
    ap.add_argument("--json", type=Path)
    a = ap.parse_args(argv)
    from scourhpc.phases import build_table
    from scourhpc.scene import validate

    scene = validate(json.loads((a.runs[0] / "run.json").read_text())["scene"])
    table = build_table(scene)  # the solver's own masses, walls included
    mass_of = {str(n): float(m) for n, m in zip(table.names, table.mass)}
    x_back = min(b.min[0] for b in scene.fluid if b.phase == "water")  # lattice sites lie dx/2 inside a block
    edges = np.arange(scene.domain_min[0], scene.domain_max[0] + a.bin, a.bin)
    rows = []
    for run in a.runs:
        for snap in sorted((run / "particles").glob("snap_*.h5")):
            r = budget(snap, mass_of, x_back, edges, rows[-1]["time"] if rows else -np.inf)
            if r is None:
                continue  # a resumed segment starts with its parent's last snapshot
            r["run"] = run.name
            rows.append(r)
            others = "  ".join(f"{k[:-3]} {v:+7.2f}" for k, v in r.items() if k.endswith("_fx") and k != "back_wall_fx")
            print(f"{r['run']:>12s} t = {r['time']:.3f} s  tip {r['tip_m']:+.3f} m  water P_x {r['water_px']:7.3f} "
                  f"kg m/s  back wall {r['back_wall_fx']:+7.2f}  {others}  [N/m]  top row 0..tip: p "
                  f"{r['top_row_p_mean']:6.0f} rms {r['top_row_p_rms']:5.0f} Pa")
    if a.json:
        a.json.write_text(json.dumps({"bin_edges_m": edges.tolist(), "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

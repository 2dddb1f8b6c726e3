"""Droplet impact on a flat plate (section 5.1, Fig. 5.1): delta-SPH with and without particle shifting.

  python workflows/bench/droplet.py [--dx 2e-5] [--after 370e-6] [--device auto] [--out DIR] [--tag NAME]

Runs `droplet_impact2d` (default dx = 2e-5 m, 9836 particles) twice, physics.shifting = true / false, to
`--after` seconds after impact (impact time t_i = gap / V from the scene: drop bottom to plate top over the drop
speed), then prints the pressure along the droplet's axis (x = 0) and on the plate surface (y = 0), SPH-sampled
(Shepard over the liquid), and particle-distribution and pressure-quality metrics (`droplet_metrics`). Writes
droplet_<tag>_lines.csv (the two lines) and droplet_<tag>_metrics.json under --out.

The metric functions are plain numpy on `State.host()` fields; tests/test_droplet.py uses them too.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import time
from pathlib import Path

import numpy as np

from scourhpc.effects.free_surface import free_surface_threshold
from scourhpc.effects.kernel import alpha_d

SCENE = "droplet_impact2d"


# ------------------------------------------------------------------------------------------------ scene helpers
def impact_time(scene) -> float:
    """t_i = (lowest drop point - plate top) / |V| of the first fluid block (the gap is closed at speed V)."""
    b = scene.fluid[0]
    v = scene.vertical
    plate_top = max(w.min[v] for w in scene.walls)
    speed = math.sqrt(sum(c * c for c in b.velocity))
    return max(b.min[v] - plate_top, 0.0) / speed


def plate_top(scene) -> float:
    return max(w.min[scene.vertical] for w in scene.walls)


# ------------------------------------------------------------------------------------------------ pair search
def pairs_within(x: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """All ordered pairs (i, j, r_ij), i != j, with r_ij < radius (2-D/3-D points, cell hashing, float64)."""
    x = np.asarray(x, np.float64)
    n, dim = x.shape
    c = np.floor((x - x.min(axis=0)) / radius).astype(np.int64)
    span = c.max(axis=0) + 3
    key = np.zeros(n, np.int64)
    for a in range(dim):
        key = key * span[a] + c[:, a] + 1
    order = np.argsort(key, kind="stable")
    ks = key[order]
    uniq, start, count = np.unique(ks, return_index=True, return_counts=True)
    strides = np.ones(dim, np.int64)
    for a in range(dim - 2, -1, -1):
        strides[a] = strides[a + 1] * span[a + 1]
    ii, jj = [], []
    for off in np.stack(np.meshgrid(*[[-1, 0, 1]] * dim, indexing="ij"), -1).reshape(-1, dim):
        nk = key + int(off @ strides)
        slot = np.clip(np.searchsorted(uniq, nk), 0, len(uniq) - 1)
        ok = uniq[slot] == nk
        i = np.nonzero(ok)[0]
        cnt = count[slot[i]]
        rep_i = np.repeat(i, cnt)
        first = np.repeat(start[slot[i]], cnt)
        within = np.arange(len(rep_i)) - np.repeat(np.cumsum(cnt) - cnt, cnt)
        ii.append(rep_i)
        jj.append(order[first + within])
    i = np.concatenate(ii)
    j = np.concatenate(jj)
    r = np.linalg.norm(x[i] - x[j], axis=1)
    keep = (i != j) & (r < radius)
    return i[keep], j[keep], r[keep]


def shepard(values: np.ndarray, i: np.ndarray, j: np.ndarray, w: np.ndarray, w_self: float,
            vol: np.ndarray, n: int) -> np.ndarray:
    """sum_j V_j W_ij f_j / sum_j V_j W_ij over the given pairs, i included (weight w_self)."""
    num = vol * w_self * values
    den = vol * w_self
    num = num + np.bincount(i, weights=vol[j] * w * values[j], minlength=n)
    den = den + np.bincount(i, weights=vol[j] * w, minlength=n)
    return num / den


# ------------------------------------------------------------------------------------------------------ metrics
def droplet_metrics(fields: dict, scene, table) -> dict[str, float]:
    """Particle-distribution and pressure-quality metrics of a droplet state (host fields of State.host()).

    nn_*: nearest-neighbour distance / dx of the liquid (any neighbour, walls included) over "interior" liquid
    particles, those farther than 2h from any free-surface particle (div r < 1.5, free_surface.py): a void or a
    clump in the bulk shows as a large or a small nearest-neighbour distance there.
    free_surface_fraction: liquid particles with div r below the threshold, over the liquid: the outer surface
    plus the rims of voids inside the drop.
    pressure_noise: std over interior liquid of p_i - <p>_i (Shepard mean over liquid neighbours within 2h),
    in units of rho0 V^2 (V: the drop's initial speed).
    pressure_asymmetry: mean over liquid of |p_i - p(-x_i, y_i)| (the Shepard-interpolated pressure at the
    mirror point about the axis x = 0), in units of rho0 V^2.
    min_y_liquid_over_dx: lowest liquid position above the plate top (y = 0), in dx (< 0: crossed into the plate).
    n_loose, n_ejected: liquid particles whose nearest neighbour (any kind) is farther than h, or at least 2h
    (issue 4's ejection count); half_width: largest |x| of the liquid (the lamella tips), m.
    """
    dx, h, dim = scene.dx, scene.h, scene.dim
    x = np.asarray(fields["position"], np.float64)
    ph = np.asarray(fields["phase"])
    p = np.asarray(fields["pressure"], np.float64)
    rho = np.asarray(fields["density"], np.float64)
    liq = table.kind[ph] == 0
    n = len(x)
    vol = table.mass[ph] / rho
    i, j, r = pairs_within(x, 2.0 * h)
    q = r / h
    ad = alpha_d(dim, h)
    f = -5.0 * ad * (1 - q / 2) ** 3 / h**2
    div_r = -np.bincount(i, weights=vol[j] * f * r**2, minlength=n)
    fs = liq & (div_r < free_surface_threshold(dim))
    near_fs = fs.copy()
    np.logical_or.at(near_fs, i, fs[j])
    interior = liq & ~near_fs
    nn = np.full(n, 2.0 * h)
    np.minimum.at(nn, i, r)
    nn_int = nn[interior] / dx
    # pressure: Shepard over liquid neighbours
    w = ad * (1 - q / 2) ** 4 * (2 * q + 1)
    lp = liq[j]
    p_s = shepard(p, i[lp], j[lp], w[lp], ad, vol, n)
    v0 = math.sqrt(sum(c * c for c in scene.fluid[0].velocity))
    p_ref = scene.phases[0].rho0 * v0 * v0
    noise = float(np.std((p - p_s)[interior]) / p_ref) if interior.any() else float("nan")
    asym = mirror_asymmetry(x[liq], p[liq], vol[liq], h, dim) / p_ref
    ymin = float((x[liq, scene.vertical].min() - plate_top(scene)) / dx)
    return {"n_liquid": int(liq.sum()), "n_interior": int(interior.sum()),
            "free_surface_fraction": float(fs.sum() / max(liq.sum(), 1)),
            "nn_max": float(nn_int.max()) if len(nn_int) else float("nan"),
            "nn_min": float(nn_int.min()) if len(nn_int) else float("nan"),
            "nn_std": float(nn_int.std()) if len(nn_int) else float("nan"),
            "frac_nn_above_1.2": float(np.mean(nn_int > 1.2)) if len(nn_int) else float("nan"),
            "frac_nn_below_0.7": float(np.mean(nn_int < 0.7)) if len(nn_int) else float("nan"),
            "pressure_noise": noise, "pressure_asymmetry": float(asym), "p_ref": p_ref,
            "p_max": float(p[liq].max()), "p_min": float(p[liq].min()), "min_y_liquid_over_dx": ymin,
            "n_loose": int(np.sum(nn[liq] > h)), "n_ejected": int(np.sum(nn[liq] >= 2.0 * h)),
            "half_width": float(np.abs(x[liq, 0]).max()),
            "all_finite": bool(np.all(np.isfinite(x)) and np.all(np.isfinite(p)) and np.all(np.isfinite(rho))
                               and np.all(np.isfinite(fields["velocity"])))}


def mirror_asymmetry(x: np.ndarray, p: np.ndarray, vol: np.ndarray, h: float, dim: int) -> float:
    """Mean |p_i - p~(mirror of x_i about x = 0)|, p~ the Shepard interpolation of p over the particles x."""
    n = len(x)
    xm = x.copy()
    xm[:, 0] = -xm[:, 0]
    both = np.concatenate([x, xm])
    i, j, r = pairs_within(both, 2.0 * h)
    sel = (i >= n) & (j < n)  # mirror point i - n, real neighbour j
    i, j, r = i[sel] - n, j[sel], r[sel]
    q = r / h
    w = alpha_d(dim, h) * (1 - q / 2) ** 4 * (2 * q + 1)
    num = np.bincount(i, weights=vol[j] * w * p[j], minlength=n)
    den = np.bincount(i, weights=vol[j] * w, minlength=n)
    ok = den > 0.5 * np.median(den[den > 0])  # mirror points inside the drop
    return float(np.mean(np.abs(p[ok] - num[ok] / den[ok])))


def line_pressure(solver, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(pressure, liquid fraction) at absolute points, SPH-sampled on the device like the probes (Shepard)."""
    from scourhpc.recorders import Sampler

    solver.neighbours()
    s = Sampler(solver.model, points).sums(solver.state, solver.cells.starts)
    frac = s[:, 0] + s[:, 1]
    p = np.where(frac > 1e-6, s[:, 3] / np.maximum(frac, 1e-30), 0.0)
    return p, frac


# ------------------------------------------------------------------------------------------------------- a case
def run_case(shifting: bool, sets: list[str], after: float | None, device: str) -> dict:
    """Run the droplet to `after` s past impact (None: scene.end_time); returns lines, metrics and costs."""
    from scourhpc.scene import load_scene
    from scourhpc.solver import Solver

    scene = load_scene(SCENE, sets + [f"physics.shifting={'true' if shifting else 'false'}"])
    t_i = impact_time(scene)
    end = scene.end_time if after is None else t_i + after
    s = Solver(scene, device)
    t0 = time.perf_counter()
    u_max, dev_max = 0.0, 0.0
    while s.time < end * (1 - 1e-12):
        s.step(t_cap=end - s.time)
        if s.step_count % 20 == 0:
            d = s.check_stable()
            u_max, dev_max = max(u_max, d["max_speed"]), max(dev_max, d["max_density_deviation"])
    d = s.check_stable()
    wall = time.perf_counter() - t0
    u_max, dev_max = max(u_max, d["max_speed"]), max(dev_max, d["max_density_deviation"])
    dx = scene.dx
    y_top = plate_top(scene)
    ys = np.arange(y_top, y_top + 2 * scene.fluid[0].radius + 0.5 * dx, 0.5 * dx)
    xs = np.arange(-3e-3, 3e-3 + 0.25 * dx, 0.5 * dx)
    axis = np.c_[np.zeros_like(ys), ys]
    plate = np.c_[xs, np.full_like(xs, y_top)]
    p_axis, f_axis = line_pressure(s, axis)
    p_plate, f_plate = line_pressure(s, plate)
    fields = s.state.host()
    m = droplet_metrics(fields, scene, s.model.table)
    m.update(u_max=u_max, c0=float(s.model.table.c0[0]), max_density_deviation=dev_max)
    out = {"shifting": shifting, "dx": dx, "n": int(s.state.n), "steps": s.step_count, "time": s.time,
           "t_impact": t_i, "after_impact": s.time - t_i, "wall_s": wall, "device": str(device), "metrics": m,
           "axis": (axis, p_axis, f_axis), "plate": (plate, p_plate, f_plate), "fields": fields}
    if s.shifter is not None:
        out["shift_stats"] = s.shifter.pop_stats()
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dx", type=float, default=None, help="particle spacing (default: the scene's 2e-5 m)")
    ap.add_argument("--after", type=float, default=None, help="time after impact [s] (default: scene end_time)")
    ap.add_argument("--device", default="auto")
    ap.add_argument("--set", action="append", default=[], help="extra scene override KEY=VALUE")
    ap.add_argument("--out", default=os.environ.get("OUT", "workflows/bench/results"))
    ap.add_argument("--tag", default=None, help="file name tag (default: dx)")
    ap.add_argument("--states", action="store_true", help="also write the final particles, droplet_<tag>_states.npz")
    a = ap.parse_args()
    import warp as wp

    wp.config.quiet = True
    wp.init()
    device = a.device
    if device == "auto":
        device = "cuda:0" if wp.get_cuda_device_count() else "cpu"
    sets = list(a.set) + ([f"scene.dx={a.dx}"] if a.dx else [])
    runs = [run_case(sh, sets, a.after, device) for sh in (True, False)]
    tag = a.tag or f"dx{runs[0]['dx']:g}"
    for r in runs:
        print(f"shifting={r['shifting']!s:5}  n={r['n']}  steps={r['steps']}  t={r['time'] * 1e6:.1f} us "
              f"({r['after_impact'] * 1e6:.1f} us after impact)  wall {r['wall_s']:.1f} s on {r['device']}")
        print("  " + "  ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in r["metrics"].items()))
        if "shift_stats" in r:
            print("  shift: " + "  ".join(f"{k}={v:.4g}" for k, v in r["shift_stats"].items()))
    for line, coord, label in (("axis", 1, "y [mm]"), ("plate", 0, "x [mm]")):
        print(f"\npressure along the {line} [Pa] ({'x = 0' if line == 'axis' else 'y = plate top'})")
        print(f"{label:>9} {'shifting':>12} {'no shifting':>12}")
        pts = runs[0][line][0]
        step = max(1, len(pts) // 24)
        for k in range(0, len(pts), step):
            print(f"{pts[k, coord] * 1e3:9.3f} {runs[0][line][1][k]:12.1f} {runs[1][line][1][k]:12.1f}")
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    with open(out / f"droplet_{tag}_lines.csv", "w", newline="") as fh:
        wr = csv.writer(fh)
        wr.writerow(["line", "shifting", "x_m", "y_m", "pressure_pa", "liquid_fraction", "time_after_impact_s"])
        for r in runs:
            for line in ("axis", "plate"):
                pts, pr, fr = r[line]
                for k in range(len(pts)):
                    wr.writerow([line, int(r["shifting"]), f"{pts[k, 0]:.6e}", f"{pts[k, 1]:.6e}", f"{pr[k]:.6g}",
                                 f"{fr[k]:.4f}", f"{r['after_impact']:.6e}"])
    meta = [{k: v for k, v in r.items() if k not in ("axis", "plate", "fields")} for r in runs]
    (out / f"droplet_{tag}_metrics.json").write_text(json.dumps(meta, indent=2))
    print(f"\nwrote {out / f'droplet_{tag}_lines.csv'} and {out / f'droplet_{tag}_metrics.json'}")
    if a.states:
        np.savez_compressed(out / f"droplet_{tag}_states.npz", **{f"{'shift' if r['shifting'] else 'noshift'}_{k}": v
                                                                  for r in runs for k, v in r["fields"].items()})


if __name__ == "__main__":
    main()

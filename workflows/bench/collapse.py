"""Dry granular column collapse (paper section 5.2, Bui et al. 2008): deposit slope, runout and yielded region.

  python workflows/bench/collapse.py [--dx 0.002] [--end 0.64] [--device auto] [--out DIR] [--set K=V] [--tag T]
  python workflows/bench/collapse.py --dx D --from RUN [RUN ...]   (the history of existing, resumed runs)

Runs `sediment_collapse2d` (default dx = 0.002 m, the paper's 5000 particles) from rest to --end, then prints
and writes (collapse_<dx>.json under --out) the deposit metrics of `deposit_metrics`: the slope of the free
surface (least-squares line through the surface heights between 15 % and 85 % of the initial height; paper
16 deg, Bui et al. 15 deg), the runout (largest x of the sediment), the height at the back wall, the yielded
fraction and the largest speed (rest). The run directory (profiles.nc at the scene's profile times, snapshots)
is kept under --out. With `--set output.snapshot_interval=0.08` the JSON also has the metrics of every snapshot
(`history`, with the mean speed of the un-yielded particles): whether and when the deposit comes to rest.
tests/test_sediment_scenes.py uses `deposit_metrics` too.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from pathlib import Path

import numpy as np

H0, L0 = 0.1, 0.2  # the column's initial height and length [m]


def surface_heights(x: np.ndarray, z: np.ndarray, dx: float) -> tuple[np.ndarray, np.ndarray]:
    """Bins of width 2 dx along x: centre and the top of the highest sediment particle (z + dx / 2)."""
    edges = np.arange(0.0, x.max() + 2 * dx, 2 * dx)
    k = np.digitize(x, edges) - 1
    top = np.full(len(edges) - 1, np.nan)
    np.fmax.at(top, k, z + 0.5 * dx)
    centre = 0.5 * (edges[:-1] + edges[1:])
    ok = np.isfinite(top)
    return centre[ok], top[ok]


def deposit_metrics(h: dict, sed_phase: int, dx: float, rho0: float = 2650.0, g: float = 9.81) -> dict:
    """Slope [deg], runout [m], back height [m], yielded fraction and max speed of the sediment in `h`
    (State.host() fields), and its mean pressure over the lithostatic rho0 g (surface - z) of the same particles
    (1 in a deposit at rest; a locked-in over-pressure pushes the toe)."""
    sed = h["phase"] == sed_phase
    x, z = h["position"][sed, 0], h["position"][sed, 1]
    xc, top = surface_heights(x, z, dx)
    band = (top > 0.15 * H0) & (top < 0.85 * H0)
    slope = math.degrees(math.atan(-np.polyfit(xc[band], top[band], 1)[0])) if band.sum() >= 3 else float("nan")
    litho = rho0 * g * np.maximum(np.interp(x, xc, top) - z, 0.0)
    ratio = float(np.mean(h["pressure"][sed]) / np.mean(litho)) if "pressure" in h and litho.any() else float("nan")
    return {"slope_deg": slope, "runout_m": float(x.max() + 0.5 * dx), "back_height_m": float(top[0]),
            "yielded_fraction": float(np.mean(h["yielded"][sed])) if "yielded" in h else float("nan"),
            "max_speed": float(np.linalg.norm(h["velocity"][sed], axis=1).max()), "n_surface_fit": int(band.sum()),
            "pressure_over_lithostatic": ratio}


def history(run: Path, dx: float) -> list[dict]:
    """deposit_metrics of every snapshot of a run directory, with the time and the plugs' mean speed."""
    from scourhpc.io.snapshots import read_snapshot

    rows = []
    for f in sorted((run / "particles").glob("snap_*.h5")):
        h, at = read_snapshot(f)
        k = list(at["phase_names"]).index("sand")
        plug = (h["phase"] == k) & ~h.get("yielded", np.ones(len(h["phase"]), bool))
        speed = np.linalg.norm(h["velocity"][plug], axis=1)
        rows.append({"time": float(at["time"]), **deposit_metrics(h, k, dx),
                     "plug_mean_speed": float(speed.mean()) if plug.any() else 0.0})
    return rows


def _print_row(r: dict) -> None:
    print(f"t = {r['time']:.3f} s  runout {r['runout_m']:.4f} m  slope {r['slope_deg']:5.1f} deg  yielded "
          f"{r['yielded_fraction']:.3f}  max speed {r['max_speed']:.3f} m/s  plugs {r['plug_mean_speed']:.4f} m/s  "
          f"p / lithostatic {r['pressure_over_lithostatic']:.2f}")


def main() -> None:
    import warp as wp

    wp.config.quiet = True
    from scourhpc.device import pick_device
    from scourhpc.scene import load_scene
    from scourhpc.solver import Solver

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dx", type=float, default=0.002)
    ap.add_argument("--end", type=float, default=0.64)
    ap.add_argument("--device", default="auto")
    ap.add_argument("--out", default=os.environ.get("OUT", "workflows/bench/results"))
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="scene override (repeatable)")
    ap.add_argument("--tag", default="", help="suffix of the result names")
    ap.add_argument("--from", dest="runs", nargs="+", type=Path, metavar="RUN",
                    help="no new run: print and write the history of these run directories (resumed segments, in "
                         "order) at --dx")
    a = ap.parse_args()
    if a.runs:
        rows = [r for run in a.runs for r in history(run, a.dx)]
        rows = [r for k, r in enumerate(rows) if k == 0 or r["time"] > rows[k - 1]["time"] + 1e-9]
        for r in rows:
            _print_row(r)
        out = Path(a.out) / f"collapse_dx{a.dx:g}{a.tag}_history.json"
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps({"dx": a.dx, "runs": [str(r) for r in a.runs], "history": rows}, indent=1))
        print(f"wrote {out}")
        return
    dev = pick_device(a.device)
    scene = load_scene("sediment_collapse2d", [f"scene.dx={a.dx}", f"scene.end_time={a.end}", *a.set])
    s = Solver(scene, dev)
    out = Path(a.out)
    t0 = time.perf_counter()
    run = out / f"collapse_dx{a.dx:g}{a.tag}"
    info = s.run(run, progress=False)
    wall = time.perf_counter() - t0
    m = deposit_metrics(s.state.host(), s.model.table.names.index("sand"), a.dx)
    res = {"dx": a.dx, "end": a.end, "device": dev, "status": info["status"], "steps": info["steps"],
           "wall_s": wall, "particles": int(s.state.n), "set": a.set, **m, "history": history(run, a.dx)}
    for r in res["history"]:
        _print_row(r)
    (out / f"collapse_dx{a.dx:g}{a.tag}.json").write_text(json.dumps(res, indent=1))
    print(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()

"""SPHERIC Test 2 (dambreak3d) water-level gauges H1-H4 under the three gauge modes, across resolutions (issue 27).

  python workflows/bench/gauge_modes.py run --dx 0.04 0.02 0.01 --end 6.0 --device cuda:0 --out DIR [--work TMP]
  python workflows/bench/gauge_modes.py table DIR/gauge_sums_dx*.npz [--window T0 T1]

`run` runs dambreak3d per dx (snapshots every --snapshot-interval, under --work) and keeps, at every gauge sample,
the raw kernel sums on the gauges' vertical lines (fluid, sediment, wall fraction per height:
DIR/gauge_sums_dx<dx>_seg<k>.npz) beside the run's gauges.nc (its water_level in the scene's output.gauge_mode).
Stopped by `timeout` (SIGTERM), a run writes a snapshot and its sums; the same command again continues it in place
(a new segment). `table` turns the sums into levels under every mode (scourhpc/levels.py, the function the
recorders use) and prints per gauge and mode: the largest level and when, the mean over the window, the mean
|change| between samples, and the RMS difference to the finest dx; and checks gauges.nc against the recomputed
levels. `run` ends with the table of its runs (DIR/gauge_modes.md).

CPU smoke (about a minute; dx 0.08 needs a larger domain for its 4 wall layers):
  python workflows/bench/gauge_modes.py run --dx 0.08 --end 0.02 --device cpu --out /tmp/gm --set 'wall_probes=[]' \
    --set 'domain.min=[-0.35,-0.35,-0.35]' --set 'domain.max=[3.57,1.35,1.35]'
(tests/test_levels.py::test_gauge_modes_script runs the same.)
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import time
from pathlib import Path

import numpy as np


def run_one(dx: float, end: float, device: str, out: Path, sets: list[str], work: Path | None = None,
            snapshot_interval: float = 0.5) -> list[Path]:
    """Run (or continue) dambreak3d at `dx` to `end`; returns its sums files (one per segment). The run directory
    (snapshots every `snapshot_interval`) lives under `work`: a call stopped by `timeout` (SIGTERM: the run
    writes a snapshot and flushes) is continued in place by the next call with the same arguments."""
    from scourhpc.recorders import Recorders
    from scourhpc.restart import plan_run, start_solver
    from scourhpc.scene import load_scene
    from scourhpc.solver import Solver

    scene = load_scene("dambreak3d", [f"scene.dx={dx}", f"scene.end_time={end}",
                                      f"output.snapshot_interval={snapshot_interval}", "output.log_interval=60.0"]
                       + sets)
    run_dir = (work or out) / f"run_dx{dx:g}"
    segs = sorted(out.glob(f"gauge_sums_dx{dx:g}_seg*.npz"))
    info_path = run_dir / "run.json"
    if info_path.exists():
        done = json.loads(info_path.read_text())
        if done.get("status") == "completed" and done.get("simulated_time", 0.0) >= end - 1e-9:
            return segs
    resume = None
    if (run_dir / "particles").is_dir() and any((run_dir / "particles").glob("snap_*.h5")):
        _, resume = plan_run(scene, run_dir, run_dir)
    elif run_dir.exists():
        shutil.rmtree(run_dir)
    s = Solver(scene, device, particles=resume["particles"] if resume else None)
    resume = start_solver(s, resume)
    path = out / f"gauge_sums_dx{dx:g}_seg{len(segs)}.npz"
    start = float(s.time)
    times, sums, zs = [], [], []

    def save() -> None:  # atomic: a run killed mid-write keeps the previous file
        if times:
            tmp = path.with_name(path.stem + ".tmp.npz")
            np.savez_compressed(tmp, time=np.asarray(times), z=zs[0], dx=dx, h=scene.h, start=start,
                                particles=s.state.n,
                                sums=np.asarray(sums).reshape(len(times), len(scene.gauges), len(zs[0]), 4),
                                gauges=np.array([g.name for g in scene.gauges]))
            os.replace(tmp, path)

    class Keep(Recorders):  # the same sums the gauges turn into levels, kept raw
        def sample_gauges(self, t, state, starts):
            sums.append(self.gauge_cols.sampler.sums(state, starts).astype(np.float32))
            times.append(t)
            zs[:] = [self.gauge_cols.z]
            return super().sample_gauges(t, state, starts)

        def flush(self):  # at every snapshot and at the end (a stopped run too)
            super().flush()
            save()

    s.strategy.recorders = lambda model, rd: Keep(model, rd)
    t0 = time.perf_counter()
    info = s.run(run_dir, progress=False, resume=resume)
    wall = time.perf_counter() - t0
    shutil.copy(run_dir / "gauges.nc", out / f"dambreak3d_dx{dx:g}_gauges.nc")
    shutil.copy(run_dir / "run.json", out / f"dambreak3d_dx{dx:g}_run.json")
    print(json.dumps({"dx": dx, "particles": int(s.state.n), "from": start, "to": float(s.time),
                       "steps": info["steps"], "wall_s": round(wall, 1), "status": info["status"],
                       "device": device}), flush=True)
    if info["status"] != "completed":
        raise Stopped(f"dx {dx:g}: {info['status']} at t = {s.time:.4g} s; run the same command again to continue")
    return sorted(out.glob(f"gauge_sums_dx{dx:g}_seg*.npz"))


class Stopped(RuntimeError):
    """A run ended before its end time (timeout's SIGTERM): the next dx is not started, no table is written."""


def load_sums(paths: list[Path]) -> dict:
    """One run's sums from its segment files (a later segment replaces what an earlier one has after its start)."""
    parts = sorted((dict(np.load(p)) for p in paths), key=lambda d: float(d.get("start", 0.0)))
    for a, b in zip(parts, parts[1:]):
        keep = a["time"] <= float(b.get("start", 0.0)) + 1e-9
        a["time"], a["sums"] = a["time"][keep], a["sums"][keep]
    d = dict(parts[-1])
    d["time"] = np.concatenate([p["time"] for p in parts])
    d["sums"] = np.concatenate([p["sums"] for p in parts])
    return d


def levels_of(paths: list[Path]) -> dict:
    """{mode: (n_t, n_gauges) levels} of one saved run (its segment files), with its time, dx, gauge names and
    the run's own gauges.nc water_level (its mode) beside it, where the file is there."""
    import xarray as xr

    from scourhpc.levels import MODES, column_levels

    d = load_sums(paths)
    path = paths[0]
    s = d["sums"].astype(np.float64)
    h = float(d["h"]) if "h" in d else 1.732 * float(d["dx"])  # dambreak3d's h; the skin the recorders give: 2h
    out = {m: np.stack([column_levels(d["z"], st, m, skin=2.0 * h)[0] for st in s]) for m in MODES}
    r = {"time": d["time"], "dx": float(d["dx"]), "gauges": [str(g) for g in d["gauges"]], "levels": out,
         "particles": int(d["particles"])}
    nc = path.parent / f"dambreak3d_dx{float(d['dx']):g}_gauges.nc"
    if nc.exists():
        with xr.open_dataset(nc) as ds:
            r["recorded"] = (ds.water_level.attrs.get("mode", "highest"), ds.water_level.values)
    return r


def check_recorded(r: dict) -> float:
    """Largest |gauges.nc water_level - the same mode recomputed from the kept sums| (the recorders and this table
    read levels with the one function: 0 up to float32 storage of the sums)."""
    mode, lv = r["recorded"]
    return float(np.nanmax(np.abs(lv - r["levels"][mode]))) if lv.size else 0.0


def table(paths: list[Path], window: tuple[float, float] | None = None) -> str:
    """`paths`: sums files (segments of one dx are joined)."""
    """Per gauge and mode: for every dx the largest level (when) and the mean over `window` (default: the last
    3/4 of the common time); the mean |change| between samples (a splash-fooled gauge jumps); the RMS difference
    of each coarser run to the finest over the common time."""
    by_dx: dict[float, list[Path]] = {}
    for p in paths:
        by_dx.setdefault(float(np.load(p)["dx"]), []).append(p)
    runs = sorted((levels_of(ps) for ps in by_dx.values()), key=lambda r: r["dx"])
    fine = runs[0]
    end = min(r["time"][-1] for r in runs)
    lo, hi = window or (0.25 * end, end)
    dxs = " / ".join(f"{r['dx']:g} ({r['particles']} particles)" for r in runs)
    lines = [f"dx {dxs}; mean over t = {lo:g}-{hi:g} s; levels in m", "",
             "| gauge | mode | " + " | ".join(f"dx {r['dx']:g}: max (t s) / mean / mean abs step" for r in runs)
             + "".join(f" | RMS dx {r['dx']:g} - dx {fine['dx']:g}" for r in runs[1:]) + " |",
             "|---|---|" + "---|" * (len(runs) + len(runs) - 1)]
    tf = fine["time"][fine["time"] <= end + 1e-9]
    for k, g in enumerate(fine["gauges"]):
        for m in fine["levels"]:
            cells, rms = [], []
            for r in runs:
                t, h = r["time"], r["levels"][m][:, k]
                j = int(np.nanargmax(h))
                win = (t >= lo - 1e-9) & (t <= hi + 1e-9)
                step = np.nanmean(np.abs(np.diff(h))) if len(h) > 1 else 0.0
                cells.append(f"{h[j]:.3f} ({t[j]:.2f}) / {np.nanmean(h[win]):.3f} / {step:.4f}")
                if r is not fine:
                    diff = np.interp(tf, t, h) - fine["levels"][m][: len(tf), k]
                    rms.append(f"{np.sqrt(np.nanmean(diff ** 2)):.3f}")
            lines.append(f"| {g} | {m} | " + " | ".join(cells + rms) + " |")
    for r in runs:
        if "recorded" in r:
            lines.append(f"\ndx {r['dx']:g}: gauges.nc water_level (mode {r['recorded'][0]}) vs recomputed: "
                         f"max |diff| {check_recorded(r):.2e} m")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser()
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run")
    r.add_argument("--dx", type=float, nargs="+", default=[0.04, 0.02, 0.01])
    r.add_argument("--end", type=float, default=6.0)
    r.add_argument("--device", default="cuda:0")
    r.add_argument("--set", action="append", default=[], help="extra scene override (repeatable)")
    r.add_argument("--out", default=os.environ.get("OUT", "workflows/bench/results/gauge_modes"))
    r.add_argument("--work", default=None, help="run directories (snapshots); default: under --out")
    r.add_argument("--snapshot-interval", type=float, default=0.5)
    t = sub.add_parser("table")
    t.add_argument("npz", nargs="+")
    t.add_argument("--window", type=float, nargs=2, default=None)
    a = ap.parse_args()
    if a.cmd == "run":
        import warp as wp

        wp.config.quiet = True
        out = Path(a.out)
        out.mkdir(parents=True, exist_ok=True)
        work = Path(a.work) if a.work else None
        try:
            paths = [p for dx in a.dx for p in run_one(dx, a.end, a.device, out, a.set, work, a.snapshot_interval)]
        except Stopped as e:
            print(f"stopped: {e}", flush=True)
            raise SystemExit(3) from None
        text = table(paths)
        (out / "gauge_modes.md").write_text(text + "\n")
        print(text)
    else:
        print(table([Path(p) for p in a.npz], tuple(a.window) if a.window else None))


if __name__ == "__main__":
    main()

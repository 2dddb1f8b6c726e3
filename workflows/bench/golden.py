"""Regression snapshots for a refactor: run each scene a fixed, short time on 1 and 2 ranks (CPU), keep the final
snapshot and gauges.nc, and compare a later tree against them array by array (matched by particle id).

  python workflows/bench/golden.py record DIR      # before the change
  python workflows/bench/golden.py compare DIR     # after: exact equality, or the largest relative deviation
  python workflows/bench/golden.py compare DIR --only dambreak2d:1 --keep OUT

A refactor that keeps the operation order keeps every bit; `compare` prints per field the largest deviation
relative to the field's largest magnitude, and exits 1 when any field differs by more than --tol (default 0).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
# (name, scene, end time, --set ...): ~100-300 steps each
CASES: list[tuple[str, str, float, list[str]]] = [
    ("dambreak2d", "dambreak2d", 0.01, []),
    ("dambreak2d_artificial", "dambreak2d", 0.01, ['physics.viscosity="artificial"']),
    ("dambreak3d", "dambreak3d", 0.03, ["scene.dx=0.04"]),
    ("erodible_dambreak2d", "erodible_dambreak2d", 0.05, ["scene.dx=0.02"]),
    ("sediment_collapse2d", "sediment_collapse2d", 0.008, []),
    ("droplet_impact2d", "droplet_impact2d", 1.5e-5, []),
    ("poiseuille_bingham2d", "poiseuille_bingham2d", 0.07, []),
    ("wallimpact2d", "wallimpact2d", 0.01, []),
]
RANKS = (1, 2)


def _mpiexec() -> str:
    cand = Path(sys.executable).parent / "mpiexec"
    return str(cand) if cand.exists() else (shutil.which("mpiexec") or "mpiexec")


def run_case(name: str, ranks: int, out: Path) -> None:
    _, scene, end, sets = next(c for c in CASES if c[0] == name)
    args = [scene, "--end-time", repr(end), "--set", f"output.snapshot_interval={end!r}",
            "--set", f"output.gauge_interval={end / 10!r}"]
    for s in sets:
        args += ["--set", s]
    cmd = [sys.executable, "-m", "scourhpc", "run", *args, "--device", "cpu", "--out", str(out), "--no-progress",
           "--overwrite"]
    if ranks > 1:
        cmd = [_mpiexec(), "-n", str(ranks), *cmd]
    env = {k: v for k, v in os.environ.items() if not k.startswith("SCOURHPC_")}
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    r = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
    if r.returncode != 0:
        raise SystemExit(f"{name} on {ranks} rank(s) failed ({r.returncode}):\n{r.stderr[-3000:]}")


def final_arrays(run: Path) -> dict[str, np.ndarray]:
    import xarray as xr

    from scourhpc.io import read_snapshot

    snap = sorted((run / "particles").glob("snap_*.h5"))[-1]
    f, attrs = read_snapshot(snap)
    order = np.argsort(f["id"], kind="stable")
    out = {f"snap/{k}": np.asarray(v)[order] for k, v in f.items()}
    out["snap/@time"] = np.asarray(attrs.get("time", np.nan))
    out["snap/@step"] = np.asarray(attrs.get("step", -1))
    with xr.open_dataset(run / "gauges.nc") as ds:
        for k, v in ds.data_vars.items():
            out[f"gauges/{k}"] = np.asarray(v.values)
    return out


def keep(run: Path, dest: Path) -> None:
    dest.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(dest / "arrays.npz", **final_arrays(run))
    info = json.loads((run / "run.json").read_text())
    (dest / "steps.json").write_text(json.dumps({"steps": info.get("steps"), "time": info.get("time")}))


def deviations(ref: dict[str, np.ndarray], new: dict[str, np.ndarray]) -> dict[str, float]:
    dev: dict[str, float] = {}
    for k in sorted(set(ref) | set(new)):
        if k not in ref or k not in new:
            dev[k] = float("inf")
            continue
        a, b = ref[k], new[k]
        if a.shape != b.shape:
            dev[k] = float("inf")
        elif a.dtype.kind in "fc":
            both_nan = np.isnan(a) & np.isnan(b)
            d = np.where(both_nan, 0.0, np.abs(a.astype(np.float64) - b))
            scale = max(float(np.nanmax(np.abs(a))) if a.size and not np.all(np.isnan(a)) else 0.0, 1e-30)
            dev[k] = float(np.max(d)) / scale if d.size else 0.0
            if np.any(np.isnan(d)):
                dev[k] = float("inf")
        else:
            dev[k] = 0.0 if np.array_equal(a, b) else float("inf")
    return dev


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("action", choices=["record", "compare"])
    ap.add_argument("dir", type=Path)
    ap.add_argument("--only", nargs="*", help="NAME:RANKS members (default: all)")
    ap.add_argument("--tol", type=float, default=0.0)
    ap.add_argument("--keep", type=Path, help="keep the new runs here")
    a = ap.parse_args()
    members = [(c[0], n) for c in CASES for n in RANKS]
    if a.only:
        members = [(m.split(":")[0], int(m.split(":")[1])) for m in a.only]
    worst = 0.0
    with tempfile.TemporaryDirectory() as tmp:
        for name, n in members:
            run = (a.keep or Path(tmp)) / f"{name}_{n}"
            run_case(name, n, run)
            if a.action == "record":
                keep(run, a.dir / f"{name}_{n}")
                print(f"recorded {name} on {n} rank(s)", flush=True)
                continue
            ref = dict(np.load(a.dir / f"{name}_{n}" / "arrays.npz"))
            dev = deviations(ref, final_arrays(run))
            bad = {k: v for k, v in dev.items() if v > a.tol}
            worst = max([worst, *dev.values()])
            same = sum(v == 0.0 for v in dev.values())
            print(f"{name} on {n} rank(s): {same}/{len(dev)} arrays bit-identical"
                  + ("" if not bad else "; over tol: " + ", ".join(f"{k} {v:.3g}" for k, v in bad.items())),
                  flush=True)
    if a.action == "compare":
        print(f"largest relative deviation {worst:.3g}")
        return 0 if worst <= a.tol else 1
    return 0


if __name__ == "__main__":
    sys.exit(main())

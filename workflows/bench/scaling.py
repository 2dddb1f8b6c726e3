"""Strong and weak scaling of dambreak3d over MPI ranks (slab decomposition, scourhpc/parallel).

  python workflows/bench/scaling.py --ranks 1 2 4 8 --dx 0.01 --steps 50 --device auto       # GPUs
  python workflows/bench/scaling.py --ranks 1 2 --dx 0.08 --steps 5 --device cpu             # CPU smoke check

Strong scaling keeps dx; weak scaling (--weak) sets dx_k = dx * k^(-1/3) so that particles per rank stay
about constant. Each point launches `mpiexec -n k` on this script in worker mode, which warms up, times
`--steps` steps of ParallelSolver and reports, per pass, the maximum over ranks (the critical path) in ms/step:
compute (neighbours, stress, rates, dt, integrate), halo pack / transfer / unpack, migration, balance and the
dt allreduce. Prints a table and writes workflows/bench/results/scaling_<host>.json (or under --out).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import time
from pathlib import Path

MARK = "SCALING_RESULT "
COMPUTE = ("neighbours", "stress", "rates", "dt", "integrate")
COLUMNS = ("compute", "halo_pack", "halo_transfer", "halo_unpack", "migrate", "balance", "allreduce")


def worker(a: argparse.Namespace) -> None:
    import numpy as np
    import warp as wp

    from scourhpc.cli import pick_device
    from scourhpc.parallel.comm import Comm
    from scourhpc.parallel.config import ParallelConfig
    from scourhpc.parallel.solver import ParallelSolver
    from scourhpc.scene import load_scene

    wp.config.quiet = True
    comm = Comm()
    device = pick_device(a.device, comm.local_rank)
    scene = load_scene("dambreak3d", [f"scene.dx={a.dx}"] + a.set)
    cfg = ParallelConfig.from_env()
    cfg.balance_every = a.balance_every
    t0 = time.perf_counter()
    s = ParallelSolver(scene, device, comm, config=cfg)
    build = time.perf_counter() - t0
    for _ in range(a.warmup):  # kernel compilation, buffer growth
        s.step()
    wp.synchronize_device(device)
    s.timer.resolve()
    s.timer.total.clear()
    comm.allreduce(0.0)  # start together
    t0 = time.perf_counter()
    for _ in range(a.steps):
        s.step()
    wp.synchronize_device(device)
    comm.allreduce(0.0)
    wall = time.perf_counter() - t0
    s.timer.resolve()
    tot = dict(s.timer.total)
    row = {k: 1e3 * v / a.steps for k, v in tot.items()}
    row["compute"] = sum(row.get(k, 0.0) for k in COMPUTE)
    parts = comm.allgather_obj({"ms": row, "n_own": int(s.state.n),
                                "halo": s.halo_sum / max(s.halo_builds, 1), "device": str(device)})
    if comm.rank == 0:
        keys = sorted({k for p in parts for k in p["ms"]})
        res = {"ranks": comm.size, "dx": a.dx, "particles": s.n_global, "steps": a.steps,
               "ms_per_step": 1e3 * wall / a.steps, "build_s": build,
               "particle_steps_per_s": s.n_global * a.steps / wall,
               "ms_per_pass_max": {k: max(p["ms"].get(k, 0.0) for p in parts) for k in keys},
               "particles_per_rank": [p["n_own"] for p in parts],
               "halo_per_rank": [round(p["halo"], 1) for p in parts],
               "imbalance": float(np.max([p["n_own"] for p in parts]) / np.mean([p["n_own"] for p in parts]) - 1),
               "devices": [p["device"] for p in parts], "warp": wp.__version__}
        print(MARK + json.dumps(res), flush=True)


def mpiexec() -> str:
    cand = Path(sys.executable).parent / "mpiexec"
    found = str(cand) if cand.exists() else shutil.which("mpiexec")
    if not found:
        sys.exit("scaling.py: no mpiexec (pip install mpich, or load your MPI module)")
    return found


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--ranks", type=int, nargs="+", default=[1, 2, 4])
    ap.add_argument("--dx", type=float, default=0.02)
    ap.add_argument("--weak", action="store_true", help="dx_k = dx * k^(-1/3)")
    ap.add_argument("--steps", type=int, default=30)
    ap.add_argument("--warmup", type=int, default=3)
    ap.add_argument("--balance-every", type=int, default=0, help="rebalance during the timed steps (0 = off)")
    ap.add_argument("--device", default="auto")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="scene overrides")
    ap.add_argument("--out", default=os.environ.get("OUT", str(Path(__file__).parent / "results")))
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.worker:
        worker(a)
        return
    rows = []
    for k in a.ranks:
        dx = a.dx * k ** (-1.0 / 3.0) if a.weak else a.dx
        cmd = [mpiexec(), "-n", str(k), sys.executable, __file__, "--worker", "--dx", repr(dx), "--steps",
               str(a.steps), "--warmup", str(a.warmup), "--balance-every", str(a.balance_every), "--device", a.device]
        for s in a.set:
            cmd += ["--set", s]
        env = dict(os.environ, PYTHONUNBUFFERED="1",
                   PYTHONPATH=str(Path(__file__).resolve().parents[2]) + os.pathsep + os.environ.get("PYTHONPATH", ""))
        r = subprocess.run(cmd, capture_output=True, text=True, env=env)
        lines = [ln for ln in r.stdout.splitlines() if ln.startswith(MARK)]
        if r.returncode != 0 or not lines:
            sys.exit(f"scaling.py: {k} ranks failed (exit {r.returncode}):\n{r.stderr[-3000:]}")
        row = json.loads(lines[-1][len(MARK):])
        row.update(mode="weak" if a.weak else "strong", host=platform.node(), date=time.strftime("%Y-%m-%d"))
        rows.append(row)
        print(json.dumps(row), flush=True)
    base = rows[0]
    print(f"\n{'ranks':>5} {'particles':>10} {'ms/step':>8} {'eff':>5} " + " ".join(f"{c:>13}" for c in COLUMNS))
    for r in rows:
        ideal = base["ms_per_step"] * (1.0 if a.weak else base["ranks"] / r["ranks"])
        eff = ideal / r["ms_per_step"]
        cells = " ".join(f"{r['ms_per_pass_max'].get(c, 0.0):>13.2f}" for c in COLUMNS)
        print(f"{r['ranks']:>5} {r['particles']:>10} {r['ms_per_step']:>8.2f} {eff:>5.2f} {cells}")
    print("(per-pass columns: ms/step, maximum over ranks; eff: parallel efficiency against the first row)")
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"scaling_{platform.node() or 'host'}.json"
    path.write_text(json.dumps(rows, indent=2) + "\n")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()

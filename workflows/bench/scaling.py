"""Strong and weak scaling of dambreak3d over MPI ranks (slab decomposition, scourhpc/parallel), with and without
the halo overlap (SCOURHPC_HALO_OVERLAP).

  python workflows/bench/scaling.py --ranks 1 2 3 4 --dx 0.02 --steps 100 --device auto     # GPU(s)
  python workflows/bench/scaling.py --ranks 1 2 --dx 0.06 --steps 5 --device cpu            # CPU smoke check
  python workflows/bench/scaling.py --mpiexec "/usr/bin/mpiexec --allow-run-as-root --oversubscribe -x PYTHONPATH" ...

With --device auto, rank r runs on cuda:<local rank mod GPUs>: on a 1-GPU machine every rank shares cuda:0 (the
ranks take turns on it, so this measures the communication path and the overlap, not scaling).

Strong scaling keeps dx; weak scaling (--weak) sets dx_k = dx * k^(-1/3) so that particles per rank stay about
constant. Each point launches `MPIEXEC -n k python this-script --worker` (MPIEXEC: --mpiexec, else the
environment's SCOURHPC_MPIEXEC, else the mpiexec beside this Python or on PATH; split like a shell line), which
warms up, times `--steps` steps of the slab solver and reports per pass the maximum over ranks (the critical path)
in ms/step:
  compute        neighbours, stress (with the wall velocities), rates, dt, integrate (and shifting, if any)
  band           what the overlap adds: the band's evaluation redone on the arrived halos, its selection and copies
  halo_pack      device gathers + device-to-pinned-host copies of the halo fields
  halo_transfer  MPI time of halo exchanges (posting, and waiting: with overlap, the wait runs while the
                 evaluation runs on the device)
  halo_unpack    host-to-device copies + scatters into the halo slots
  migrate        migration of particles that left their slab (owners by coordinate)
  balance        rebalancing (--balance-every N; 0 = never)
  allreduce      the global time step
Each rank count runs once per --overlap mode (off, on; one rank has no halos and runs once). Prints a table and
writes workflows/bench/results/scaling_<host>.json (or under --out, default $OUT when set).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shlex
import shutil
import subprocess
import sys
import time
from pathlib import Path

MARK = "SCALING_RESULT "
COMPUTE = ("neighbours", "stress", "rates", "dt", "integrate", "shifting")
BAND = ("halo_band", "band_stress", "band_rates")
COLUMNS = ("compute", "band", "halo_pack", "halo_transfer", "halo_unpack", "migrate", "balance", "allreduce")


def worker(a: argparse.Namespace) -> None:
    import numpy as np
    import warp as wp

    from scourhpc.device import pick_device
    from scourhpc.parallel.comm import Comm
    from scourhpc.parallel.config import ParallelConfig
    from scourhpc.parallel.slab import parallel_solver
    from scourhpc.scene import load_scene

    wp.config.quiet = True
    comm = Comm()
    device = pick_device(a.device, comm.local_rank)
    scene = load_scene(a.scene, [f"scene.dx={a.dx}"] + a.set)
    cfg = ParallelConfig.from_env()
    cfg.balance_every = a.balance_every
    cfg.halo_overlap = a.overlap == "on"
    t0 = time.perf_counter()
    s = parallel_solver(scene, device, comm, config=cfg)
    slab = s.strategy  # halo, band and decomposition counters
    build = time.perf_counter() - t0
    for _ in range(a.warmup):  # kernel compilation, buffer growth
        s.step()
    wp.synchronize_device(device)
    s.timer.resolve()
    s.timer.total.clear()
    slab.band_sum = slab.band_sub_sum = slab.band_windows = 0
    slab.halo_sum, slab.halo_builds = 0.0, 0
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
    row["band"] = sum(row.get(k, 0.0) for k in BAND)
    parts = comm.allgather_obj({"ms": row, "n_own": int(s.state.n), "halo": slab.halo_sum / max(slab.halo_builds, 1),
                                "band": slab.band_sum / max(slab.band_windows, 1),
                                "band_subproblem": slab.band_sub_sum / max(slab.band_windows, 1),
                                "device": str(device)})
    if comm.rank == 0:
        keys = sorted({k for p in parts for k in p["ms"]})
        res = {"ranks": comm.size, "overlap": a.overlap, "overlap_note": slab.overlap_note, "scene": a.scene,
               "dx": a.dx, "particles": slab.n_global,
               "steps": a.steps, "ms_per_step": 1e3 * wall / a.steps, "build_s": build,
               "particle_steps_per_s": slab.n_global * a.steps / wall, "halo_mode": slab.halo_mode,
               "halo_depth": slab.halo_depth, "halo_width": slab.width,
               "ms_per_pass_max": {k: max(p["ms"].get(k, 0.0) for p in parts) for k in keys},
               "ms_per_pass_per_rank": [p["ms"] for p in parts],
               "particles_per_rank": [p["n_own"] for p in parts],
               "halo_per_rank": [round(p["halo"], 1) for p in parts],
               "band_per_rank": [round(p["band"], 1) for p in parts],
               "band_subproblem_per_rank": [round(p["band_subproblem"], 1) for p in parts],
               "imbalance": float(np.max([p["n_own"] for p in parts]) / np.mean([p["n_own"] for p in parts]) - 1),
               "devices": [p["device"] for p in parts], "warp": wp.__version__}
        print(MARK + json.dumps(res), flush=True)


def launcher(a: argparse.Namespace) -> list[str]:
    spec = a.mpiexec or os.environ.get("SCOURHPC_MPIEXEC")
    if spec:
        return shlex.split(spec)
    cand = Path(sys.executable).parent / "mpiexec"
    found = str(cand) if cand.exists() else shutil.which("mpiexec")
    if not found:
        sys.exit("scaling.py: no mpiexec (pip install mpich, load your MPI module, or pass --mpiexec)")
    return [found]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--ranks", type=int, nargs="+", default=[1, 2, 4])
    ap.add_argument("--scene", default="dambreak3d")
    ap.add_argument("--dx", type=float, default=0.02)
    ap.add_argument("--weak", action="store_true", help="dx_k = dx * k^(-1/3)")
    ap.add_argument("--steps", type=int, default=30)
    ap.add_argument("--warmup", type=int, default=3)
    ap.add_argument("--balance-every", type=int, default=0, help="rebalance during the timed steps (0 = off)")
    ap.add_argument("--overlap", nargs="+", choices=("off", "on"), default=["off", "on"],
                    help="halo overlap modes to run for each rank count > 1")
    ap.add_argument("--device", default="auto")
    ap.add_argument("--mpiexec", default=None, help='launcher command line, e.g. "mpiexec --oversubscribe" '
                    "(default: $SCOURHPC_MPIEXEC, else the mpiexec beside this Python or on PATH)")
    ap.add_argument("--timeout", type=float, default=600.0, help="seconds per launch")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="scene overrides")
    ap.add_argument("--out", default=os.environ.get("OUT", str(Path(__file__).parent / "results")))
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.worker:
        a.overlap = a.overlap[0]
        worker(a)
        return
    mpi = launcher(a)
    rows = []
    for k in a.ranks:
        dx = a.dx * k ** (-1.0 / 3.0) if a.weak else a.dx
        for ov in (a.overlap if k > 1 else a.overlap[:1]):
            cmd = [*mpi, "-n", str(k), sys.executable, str(Path(__file__).resolve()), "--worker", "--scene", a.scene,
                   "--dx", repr(dx), "--steps", str(a.steps), "--warmup", str(a.warmup), "--balance-every",
                   str(a.balance_every), "--device", a.device, "--overlap", ov]
            for s in a.set:
                cmd += ["--set", s]
            env = dict(os.environ, PYTHONUNBUFFERED="1", PYTHONPATH=str(Path(__file__).resolve().parents[2])
                       + os.pathsep + os.environ.get("PYTHONPATH", ""))
            t0 = time.perf_counter()
            try:
                r = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=a.timeout)
            except subprocess.TimeoutExpired:
                sys.exit(f"scaling.py: {k} ranks (overlap {ov}) ran past --timeout {a.timeout:g} s: {shlex.join(cmd)}")
            lines = [ln for ln in r.stdout.splitlines() if ln.startswith(MARK)]
            if r.returncode != 0 or not lines:
                sys.exit(f"scaling.py: {k} ranks (overlap {ov}) failed (exit {r.returncode}): {shlex.join(cmd)}\n"
                         f"{r.stdout[-2000:]}\n{r.stderr[-3000:]}")
            row = json.loads(lines[-1][len(MARK):])
            row.update(mode="weak" if a.weak else "strong", host=platform.node(), date=time.strftime("%Y-%m-%d"),
                       launch_s=time.perf_counter() - t0, launcher=mpi)
            rows.append(row)
            print(json.dumps(row), flush=True)
    base = rows[0]
    print(f"\n{'ranks':>5} {'overlap':>7} {'particles':>10} {'ms/step':>8} {'eff':>5} "
          + " ".join(f"{c:>13}" for c in COLUMNS))
    for r in rows:
        ideal = base["ms_per_step"] * (1.0 if a.weak else base["ranks"] / r["ranks"])
        eff = ideal / r["ms_per_step"]
        cells = " ".join(f"{r['ms_per_pass_max'].get(c, 0.0):>13.3f}" for c in COLUMNS)
        ov = r["overlap"] if r["ranks"] > 1 else "-"
        print(f"{r['ranks']:>5} {ov:>7} {r['particles']:>10} {r['ms_per_step']:>8.2f} {eff:>5.2f} {cells}")
    print("(per-pass columns: ms/step, maximum over ranks; eff: parallel efficiency against the first row; devices "
          f"{sorted({d for r in rows for d in r['devices']})})")
    for r in rows:
        if r["ranks"] > 1 and r["overlap"] == "on":
            print(f"  {r['ranks']} ranks, overlap: band redone per rank {r['band_per_rank']} (sub-problem "
                  f"{r['band_subproblem_per_rank']}) of owned {r['particles_per_rank']} + halo {r['halo_per_rank']}")
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"scaling_{platform.node() or 'host'}.json"
    path.write_text(json.dumps(rows, indent=2) + "\n")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()

"""Seconds and launches per Warp kernel of a scourhpc run, per MPI rank: where a step's time goes.

  python workflows/bench/kernel_profile.py --table DIR -- run dambreak2d --device cpu --end-time 0.005 --out RUN
  mpiexec -n 2 python workflows/bench/kernel_profile.py --table DIR -- run dambreak3d --device cuda:0 ...

Everything after `--` is the `scourhpc` command line. Each `wp.launch` is timed on the host; on CUDA the device is
synchronized after each launch (so the figures are kernel times, and the run itself is slower than unprofiled).
Time outside kernels (sorts and scans, host copies, MPI, Python) is the run's wall time minus the kernels' sum.
Writes DIR/kernels_rank<r>.txt (seconds, launches, ms per step, kernel; the 40 largest) and prints rank 0's table.
"""

from __future__ import annotations

import argparse
import atexit
import collections
import json
import os
import sys
import time
from pathlib import Path


def main() -> int:
    argv = sys.argv[1:]
    cut = argv.index("--") if "--" in argv else len(argv)
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--table", type=Path, default=Path(os.environ.get("OUT", ".")))
    a = ap.parse_args(argv[:cut])
    run_argv = argv[cut + 1:]

    import warp as wp

    seconds: dict[str, float] = collections.defaultdict(float)
    count: collections.Counter = collections.Counter()
    launch = wp.launch

    def timed(kernel, *args, **kw):
        t = time.perf_counter()
        r = launch(kernel, *args, **kw)
        dev = kw.get("device")
        if dev is not None and str(dev).startswith("cuda"):
            wp.synchronize_device(dev)
        name = getattr(kernel, "key", str(kernel))
        seconds[name] += time.perf_counter() - t
        count[name] += 1
        return r

    wp.launch = timed
    rank = int(os.environ.get("OMPI_COMM_WORLD_RANK", os.environ.get("PMI_RANK", "0")))
    out_dir = Path(run_argv[run_argv.index("--out") + 1]) if "--out" in run_argv else None

    def dump() -> None:
        steps, wall = 0, float("nan")
        if out_dir is not None and (out_dir / "run.json").exists():
            r = json.loads((out_dir / "run.json").read_text())
            steps, wall = int(r.get("steps", 0)), float(r.get("wall_time", float("nan")))
        total = sum(seconds.values())
        lines = [f"# rank {rank}: {steps} steps, wall {wall:.3f} s, kernels {total:.3f} s, "
                 f"{sum(count.values())} launches ({sum(count.values()) / max(steps, 1):.1f} per step)"]
        for k, v in sorted(seconds.items(), key=lambda kv: -kv[1])[:40]:
            lines.append(f"{v:9.4f} s {count[k]:8d} {1e3 * v / max(steps, 1):8.3f} ms/step  {k}")
        a.table.mkdir(parents=True, exist_ok=True)
        (a.table / f"kernels_rank{rank}.txt").write_text("\n".join(lines) + "\n")
        if rank == 0:
            print("\n".join(lines))

    atexit.register(dump)
    from scourhpc.cli import main as cli_main

    return cli_main(run_argv)


if __name__ == "__main__":
    sys.exit(main())

"""What erosion accuracy costs: erodible_dambreak2d(_shallow) over mu_max x dx x dt halving, metrics vs wall time.

  python workflows/bench/erosion_sweep.py OUT_DIR [--end-time 0.5] [--dx 0.02 0.01 0.005] [--mu-max 25 50 100]
         [--jobs 2] [--extra] [--device cpu|cuda:0] [--only NAME ...]

Each member is one `scourhpc run` (one process on `--device`; `--jobs` run side by side, also on one GPU).
"dt/2" halves both the Courant and the viscous number of eq. 3.9 at the middle mu_max. `--extra` adds, at
dx = 0.01: the 0.6 m bed of erodible_dambreak2d (does the bed depth change the scour and the front?), the paper's
cohesion c = 100 Pa and eq. 3.5 as printed (physics.interface_viscosity = false). Per member and profile time:
scour depth and position, deposit height and position, eroded area, front, suspended count (postproc/erosion.py),
steps and wall time. Writes OUT_DIR/erosion_sweep.json (rewritten as each member ends, so a run cut off keeps what
finished) and prints a table.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location("erosion", ROOT / "postproc" / "erosion.py")
erosion = importlib.util.module_from_spec(_spec)
sys.modules["erosion"] = erosion  # its dataclasses look their module up
_spec.loader.exec_module(erosion)


def members(dxs: list[float], mu_maxes: list[float], extra: bool) -> list[dict]:
    mid = mu_maxes[len(mu_maxes) // 2]
    out = []
    for dx in dxs:
        for mu in mu_maxes:
            out.append({"name": f"dx{dx:g}_mu{mu:g}", "scene": "erodible_dambreak2d_shallow", "dx": dx,
                        "set": [f"phases.sediment.max_viscosity={mu}"]})
        out.append({"name": f"dx{dx:g}_mu{mid:g}_dt2", "scene": "erodible_dambreak2d_shallow", "dx": dx,
                    "set": [f"phases.sediment.max_viscosity={mid}", "scene.courant=0.15",
                            "scene.viscous_number=0.15"]})
    if extra:
        out += [{"name": "dx0.01_deep_bed", "scene": "erodible_dambreak2d", "dx": 0.01, "set": []},
                {"name": "dx0.01_c100", "scene": "erodible_dambreak2d_shallow", "dx": 0.01,
                 "set": ["phases.sediment.cohesion=100.0"]},
                {"name": "dx0.01_eq3.5_printed", "scene": "erodible_dambreak2d_shallow", "dx": 0.01,
                 "set": ["physics.interface_viscosity=false"]}]
    return out


def run(m: dict, out: Path, end: float, device: str) -> dict:
    rd = out / m["name"]
    cmd = [sys.executable, "-m", "scourhpc", "run", m["scene"], "--device", device, "--no-progress", "--out", str(rd),
           "--end-time", str(end), "--set", f"scene.dx={m['dx']}", "--set", "output.snapshot_interval=0.25",
           "--set", "output.profile_times=[0.0, 0.25, 0.5, 0.75, 1.0]"]
    for s in m["set"]:
        cmd += ["--set", s]
    t0 = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    row = {**m, "device": device, "end_time": end, "rc": r.returncode, "wall_s": wall}
    if r.returncode != 0:
        row["error"] = (r.stderr or r.stdout).strip().splitlines()[-1:]
        return row
    info = json.loads((rd / "run.json").read_text())
    row["steps"] = info.get("steps")
    ds = erosion.metrics(rd, xmin=-0.98, xmax=0.98)
    sec = ds.isel(section=0)
    row["times"] = [float(t) for t in ds.time.values]
    for k in ("scour_depth", "scour_x", "deposit_height", "deposit_x", "eroded_area", "front_position",
              "bed_at_gate"):
        row[k] = [float(v) for v in sec[k].values]
    row["suspended_count"] = [float(v) for v in ds["suspended_count"].values]
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", type=Path)
    ap.add_argument("--end-time", type=float, default=0.5)
    ap.add_argument("--dx", type=float, nargs="+", default=[0.02, 0.01, 0.005])
    ap.add_argument("--mu-max", type=float, nargs="+", default=[25.0, 50.0, 100.0])
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--extra", action="store_true")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--only", nargs="+", default=None, help="run only these member names")
    a = ap.parse_args()
    a.out.mkdir(parents=True, exist_ok=True)
    ms = members(a.dx, a.mu_max, a.extra)
    if a.only:
        ms = [m for m in ms if m["name"] in a.only]
    ms.sort(key=lambda m: -m["dx"])  # the coarse ones first: their rows arrive early
    done: list[dict] = []
    lock = threading.Lock()

    def one(m: dict) -> dict:
        row = run(m, a.out, a.end_time, a.device)
        with lock:
            done.append(row)
            tmp = a.out / "erosion_sweep.json.tmp"
            tmp.write_text(json.dumps(done, indent=1))
            tmp.replace(a.out / "erosion_sweep.json")
        return row

    with ThreadPoolExecutor(a.jobs) as ex:
        rows = list(ex.map(one, ms))
    print(f"{'member':>24} {'steps':>7} {'wall s':>7} {'t':>5} {'scour mm':>8} {'at x':>6} {'depo mm':>8} {'at x':>6} "
          f"{'gate mm':>8} {'front':>6} {'susp':>5}")
    for r in rows:
        if r["rc"] != 0:
            print(f"{r['name']:>24} failed: {r.get('error')}")
            continue
        for k, t in enumerate(r["times"]):
            if t == 0.0:
                continue
            gate0 = r["bed_at_gate"][0]
            print(f"{r['name']:>24} {r['steps']:>7} {r['wall_s']:>7.0f} {t:>5.2f} {1e3 * r['scour_depth'][k]:>8.1f} "
                  f"{r['scour_x'][k]:>6.3f} {1e3 * r['deposit_height'][k]:>8.1f} {r['deposit_x'][k]:>6.3f} "
                  f"{1e3 * (r['bed_at_gate'][k] - gate0):>8.1f} {r['front_position'][k]:>6.3f} "
                  f"{r['suspended_count'][k]:>5.0f}")


if __name__ == "__main__":
    main()

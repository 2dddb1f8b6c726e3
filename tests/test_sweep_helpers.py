"""Helpers (no tests) for the sweep tests: synthetic run directories in the real run-directory format.

The writers are scourhpc.io's own, so collect is tested against the files the solver writes. The fake solver
script stands in for `python -m scourhpc run` where a test is about the sweep machinery, not the physics.
"""

from __future__ import annotations

import json
import sys
import textwrap
from pathlib import Path

import numpy as np

from scourhpc.io import GaugeWriter, ProfileWriter, RunInfo


def write_run(d: Path, *, nu: float = 1e-3, dx: float = 0.01, ranks: int = 1, t_end: float = 0.05,
              interval: float = 0.01, status: str = "completed", t_offset: float = 0.0,
              x_end: float = 0.1, wall_time: float = 1.0) -> Path:
    """A run directory whose values are simple functions of (nu, dx), so tests can check placement:
    water_level = 1000 nu + t, pressure = 981 + dx, front = 0.1 + t, bed_level = nu + x, free_surface = 0.05.
    """
    d.mkdir(parents=True, exist_ok=True)
    t = np.round(np.arange(0.0, t_end + interval / 2, interval) + t_offset, 12)
    g = GaugeWriter(d / "gauges.nc", scene_name="toy", version="test", dim=2, gauge_names=["G1", "G2"],
                    gauge_xy=np.array([[0.1], [0.3]]), probe_names=["P1"], probe_xyz=np.array([[0.0, 0.01]]),
                    has_front=True)
    for ti in t:
        g.append(ti, [1000 * nu + ti, 2000 * nu + ti], [981.0 + dx], front=0.1 + ti)
    g.flush()
    x = np.round(np.arange(0.0, x_end + dx / 2, dx), 12)
    p = ProfileWriter(d / "profiles.nc", scene_name="toy", version="test", section_names=["centre"],
                      section_y=np.array([np.nan]), x=x)
    for ti in t[::2]:
        p.append(ti, (nu + x)[None, :], np.full((1, x.size), 0.05))
    p.flush()
    info = RunInfo(d, {"ranks": ranks})
    info.update(status=status, steps=int(round(t_end / 1e-4)), simulated_time=float(t[-1]),
                wall_time=wall_time,
                particles={"water": int(round(1 / dx)), "wall": 7}, devices=["cpu"] * ranks,
                time_per_pass={"neighbours": 0.25 * wall_time, "forces": 0.5 * wall_time})
    info.write()
    return d


BASE_SCENE = """\
[scene]
name = "toy"
dim = 2
dx = 0.01
end_time = 0.05

[phases.water]
kind = "liquid"
rho0 = 1000.0
viscosity = 1.0e-3

[phases.sediment]
kind = "sediment"
rho0 = 2650.0
cohesion = 0.0
hbp_m = 100.0
hbp_n = 1.0

[[gauges]]
name = "G1"
position = [0.1]

[output]
gauge_interval = 0.01
"""

# Stand-in for `python -m scourhpc run SCENE --out DIR --device DEV`: reads the member scene, fails like the
# CLI on bad input (exit 2, message on stderr), writes the run directory on rank 0 (PMI_RANK under mpiexec).
FAKE_SOLVER = """\
#!{python}
import os, sys, time, tomllib
from pathlib import Path
sys.path.insert(0, {tests!r})
from test_sweep_helpers import write_run

args = sys.argv[1:]
assert args[:3] == ["-m", "scourhpc", "run"], args
scene, out, device = args[3], args[args.index("--out") + 1], args[args.index("--device") + 1]
d = tomllib.load(open(scene, "rb"))
rank, size = int(os.environ.get("PMI_RANK", 0)), int(os.environ.get("PMI_SIZE", 1))
if rank == 0:
    with open(os.environ["FAKE_LOG"], "a") as f:
        f.write(f"{{Path(out).name}} ranks={{size}} device={{device}}\\n")
dx = d["scene"]["dx"]
if dx <= 0:
    print(f"scene.dx: must be positive, got {{dx}}", file=sys.stderr)
    sys.exit(2)
time.sleep(float(os.environ.get("FAKE_SLEEP", 0.0)))
if os.environ.get("FAKE_SLOW") and os.environ["FAKE_SLOW"] == Path(out).name:
    time.sleep(60.0)
if rank == 0:
    write_run(Path(out), nu=d["phases"]["water"]["viscosity"], dx=dx, ranks=size,
              t_end=d["scene"]["end_time"], interval=d["output"]["gauge_interval"])
"""


def fake_solver(tmp: Path) -> Path:
    path = tmp / "fake_python"
    path.write_text(FAKE_SOLVER.format(python=sys.executable, tests=str(Path(__file__).parent)))
    path.chmod(0o755)
    return path


def calls(log: Path) -> list[str]:
    return log.read_text().splitlines() if log.exists() else []


def sweep_file(tmp: Path, body: str, name: str = "sweep.toml") -> Path:
    (tmp / "base.toml").write_text(BASE_SCENE)
    path = tmp / name
    path.write_text(textwrap.dedent(body))
    return path


def read_json(p: Path) -> dict:
    return json.loads(p.read_text())

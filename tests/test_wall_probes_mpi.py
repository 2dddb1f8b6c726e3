"""Wall sensors under MPI (issue 27): the sensor points are owner-summed like the probes (parallel/recorders.py),
ownership taken at each sample, the queued sums allreduced when a buffer drains; 2 ranks equal 1 rank bit for bit,
with floor sensors across the slab cut and across the edge of a rank's halo."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import tomli_w
import xarray as xr

from scourhpc.scene import apply_overrides, load_scene_dict

ROOT = Path(__file__).resolve().parents[1]
MPIEXEC = Path(sys.executable).parent / "mpiexec"


def _ready() -> bool:
    try:
        import mpi4py  # noqa: F401
    except ImportError:
        return False
    return MPIEXEC.exists()


@pytest.mark.mpi
@pytest.mark.skipif(not _ready(), reason="needs mpi4py and an mpiexec (pip install mpich)")
def test_wall_sensors_match_one_rank(tmp_path):
    # a 1.2 m tank, 0.2 m deep: its slabs (uniform cut at x = 0.6) are wider than the deep halos (~0.29 m here)
    d = apply_overrides(load_scene_dict("hydrostatic2d"), [
        "scene.dx=0.02", "scene.end_time=0.03", "output.snapshot_interval=0.015", "domain.max=[1.25, 0.4]",
        "walls.0.max=[1.2, 0.3]", "fluid.0.max=[1.2, 0.2]", "probes.1.position=[0.2, 0.1]"])
    d["wall_probes"] = [
        {"name": "left", "position": [0.0, 0.1], "normal": [1.0, 0.0], "diameter": 0.02, "interval": 0.001},
        {"name": "right", "position": [1.2, 0.1], "normal": [-1.0, 0.0], "diameter": 0.02, "interval": 0.002,
         "filter_window": 0.006},
        {"name": "cut", "position": [0.6, 0.0], "normal": [0.0, 1.0], "diameter": 0.04, "interval": 0.001},
        # its points span the edge of rank 0's halo, where that rank's sums are partial: only the owner's count
        # (a sum over both ranks' complete copies would not show: the Shepard ratio is invariant to doubling)
        {"name": "floor", "position": [0.85, 0.0], "normal": [0.0, 1.0], "diameter": 0.3, "interval": 0.001}]
    scene = tmp_path / "tank.toml"
    scene.write_bytes(tomli_w.dumps(d).encode())
    env = {k: v for k, v in os.environ.items() if not k.startswith("SCOURHPC_")}
    env.update(PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""), SCOURHPC_SLAB_INIT="uniform",
               SCOURHPC_BALANCE_EVERY="0")
    for n in (1, 2):
        r = subprocess.run([str(MPIEXEC), "-n", str(n), sys.executable, "-m", "scourhpc", "run", str(scene),
                            "--device", "cpu", "--out", str(tmp_path / f"n{n}"), "--no-progress"],
                           capture_output=True, text=True, cwd=ROOT, env=env, timeout=150)
        assert r.returncode == 0, r.stderr[-2000:]
    with xr.open_dataset(tmp_path / "n1" / "gauges.nc") as a, xr.open_dataset(tmp_path / "n2" / "gauges.nc") as b:
        assert a.sizes["wall_time"] == 31
        np.testing.assert_array_equal(a["wall_time"].values, b["wall_time"].values)
        for v in ("wall_pressure", "wall_pressure_filtered"):
            np.testing.assert_array_equal(a[v].values, b[v].values)
        fl = a["wall_pressure"].sel(wall_probe="floor").values
        assert np.all(fl > 0.9 * 1000 * 9.81 * 0.2)

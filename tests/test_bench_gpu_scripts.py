"""The GPU benchmarks of issue 25 on the CPU at small size (their speeds are measured on a GPU):
bench_dambreak3d.py's DualSPHysics setting (item 1: h = 2 dx, alpha 0.02, CFL 0.2, c0 46.46 m/s, open 2.2 m walls of
3 layers; the row reports ms/step, particle-steps/s and wall seconds per simulated second) and effect_costs.py
(item 4: the code of unused effects compiled in leaves a water scene's results bit for bit)."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from bench import bench_module

from scourhpc.scene import load_scene


def test_the_dualsphysics_scene_is_its_case():
    b = bench_module("bench_dambreak3d")
    s = load_scene("dambreak3d", ["scene.dx=0.08"] + b.SETTINGS["dualsphysics"])
    assert s.h == pytest.approx(2.0 * s.dx) and s.courant == 0.2
    assert s.physics.viscosity == "artificial" and s.physics.artificial_alpha == 0.02 and s.physics.delta_sph == 0.1
    assert s.phases[0].c0 == pytest.approx(20.0 * (9.81 * 0.55) ** 0.5, rel=1e-3)
    tank = s.walls[0]
    assert tank.max[2] == 2.2 and "z+" not in tank.sides and tank.layers == 3


def test_a_small_dualsphysics_row_runs_on_the_cpu():
    b = bench_module("bench_dambreak3d")
    row = b.bench(0.08, "dualsphysics", 2, "cpu")
    assert row["particles"] > 5000 and row["steps"] == 2
    assert row["ms_per_step"] > 0 and row["particle_steps_per_s"] > 0
    assert row["wall_s_per_simulated_s"] == pytest.approx(1e-3 * row["ms_per_step"] / row["dt"])
    assert row["dt"] == pytest.approx(0.2 * 2.0 * 0.08 / 46.46, rel=0.05)  # the sound limit of CFL 0.2


def test_unused_effect_code_leaves_the_water_scene_bit_identical():
    e = bench_module("effect_costs")
    base = e.row("scene", "dambreak2d", [], 0.005, 3, "cpu")
    unused = e.row("+ unused sediment code", "dambreak2d", "unused", 0.005, 3, "cpu")
    assert not base["plan"].get("sediment") and all(unused["plan"].get(k) for k in e.UNUSED)
    assert np.array_equal(unused["final"], base["final"])
    moved = e.row("delta-SPH off", "dambreak2d", ["physics.delta_sph=0.0"], 0.005, 3, "cpu")
    assert not np.array_equal(moved["final"], base["final"])  # the comparison sees a change of the physics


def test_kernel_profile_tables_a_run(tmp_path):
    """workflows/bench/kernel_profile.py: per-kernel seconds and launches of a real run, steps from its run.json."""
    script = Path(__file__).parents[1] / "workflows" / "bench" / "kernel_profile.py"
    run = tmp_path / "run"
    r = subprocess.run([sys.executable, str(script), "--table", str(tmp_path), "--", "run", "dambreak2d",
                        "--device", "cpu", "--no-progress", "--set", "scene.dx=0.005", "--end-time", "0.002",
                        "--out", str(run)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    steps = json.loads((run / "run.json").read_text())["steps"]
    lines = (tmp_path / "kernels_rank0.txt").read_text().splitlines()
    assert steps > 2 and lines[0].startswith(f"# rank 0: {steps} steps")
    rows = {ln.split()[-1]: ln.split() for ln in lines[1:]}
    rates = next(k for k in rows if "rates" in k)
    assert int(rows[rates][2]) == 2 * steps  # two evaluations per predictor-corrector step
    assert float(rows[rates][0]) > 0

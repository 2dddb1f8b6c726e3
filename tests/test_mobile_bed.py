"""mobile_bed3d (issue 26, paper section 5.4): `check` prints the plan and the scene per resolution; a coarse run
(dx = 0.1, a few steps) builds, partitions on 2 ranks bit for bit as on 1, and writes the eight gauges, the four
profile sections and the bed map; the built geometry is the experiment's (sand depth, breach, water level)."""

import subprocess
import sys

import numpy as np
import pytest
import xarray as xr
from test_parallel import ROOT, assert_identical, compare_runs, mpi, mpirun, run_json

from scourhpc.build import build_particles
from scourhpc.phases import build_table
from scourhpc.scene import load_scene

COARSE = ["scene.dx=0.1"]
ARGS = ["mobile_bed3d", "--set", "scene.dx=0.1", "--end-time", "0.004", "--set", "output.snapshot_interval=0.002"]


def test_check_prints_the_plan_and_the_resolutions():
    r = subprocess.run([sys.executable, "-m", "scourhpc", "check", "mobile_bed3d", "--set", "scene.dx=0.1"],
                       capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert r.returncode == 0, r.stderr
    out = r.stdout
    for word in ("wetting", "drained", "les", "seepage", "per resolution", "B/particle"):
        assert word in out, word
    rows = [ln.split() for ln in out.splitlines() if ln.startswith("  ") and ln.split()[0] in
            ("0.2", "0.1", "0.05", "0.025")]
    assert [r[0] for r in rows] == ["0.2", "0.1", "0.05", "0.025"]
    n = [float(r[1]) for r in rows]
    assert n[2] / n[1] > 4.0 and n[3] / n[2] > 4.0  # walls as dx^-2, fluid as dx^-3
    # the scaled count at dx/2 against the exact one (the lattice's layers differ by a few %: 4.6 % here; walls
    # scaled as dx^-3 would be 60 % high)
    s = load_scene("mobile_bed3d", ["scene.dx=0.05"])
    exact = build_particles(s, build_table(s)).n
    assert abs(n[2] / exact - 1.0) < 0.08, (n[2], exact)


def test_the_geometry_is_the_experiments():
    dx = 0.04
    s = load_scene("mobile_bed3d", [f"scene.dx={dx}"])
    p = build_particles(s, build_table(s))
    names = [ph.name for ph in s.phases]
    x, ph = p.position, p.phase
    sand = np.isin(ph, [names.index("sand"), names.index("dry_sand")])
    water = ph == names.index("water")
    # 0.085 m of sand (2 lattice layers at dx = 0.04) from x = -1 to the sill at 9, through the breach only
    assert 0.085 - dx < x[sand, 2].max() < 0.085
    assert x[sand, 0].min() > -1.0 and x[sand, 0].max() < 9.0
    in_blocks = (np.abs(x[:, 0]) < 0.5) & (np.abs(x[:, 1]) > 0.5)
    assert not np.any(in_blocks & (sand | water))
    # drained downstream of the gate, saturated upstream
    assert np.all(ph[sand & (x[:, 0] > 0)] == names.index("dry_sand"))
    assert np.all(ph[sand & (x[:, 0] < 0)] == names.index("sand"))
    # water to 0.47 m (the lattice's top layer: its face within dx/2), upstream of the gate only, in the tank to
    # |y| = 4.6
    assert x[water, 0].max() < 0.0 and abs(x[water, 2].max() + dx / 2 - 0.47) <= dx / 2 + 1e-3
    assert abs(x[water, 1].max() - 4.6) < dx and x[water & (x[:, 0] > -10.3), 1].max() < 1.8
    # the outfall: water leaves past x = 9.2 and, pouring off the floor's end, down through the bottom (with x+
    # alone a particle fell out through the closed bottom at t = 14.6 s, dx 0.04, H100)
    assert set(s.open_sides) == {"x+", "z-"}
    walls = ~(sand | water)
    assert x[walls, 0].max() < s.domain_max[0] - 2 * dx and x[walls, 2].min() > s.domain_min[2]


@mpi
@pytest.mark.mpi
def test_coarse_run_on_two_ranks_matches_one(tmp_path, checker):
    runs = {}
    for n in (1, 2):
        r = mpirun(n, tmp_path / f"n{n}", ARGS, timeout=300)
        assert r.returncode == 0, r.stdout + r.stderr
        runs[n] = tmp_path / f"n{n}"
    i1, i2 = run_json(runs[1]), run_json(runs[2])
    assert i2["ranks"] == 2 and i2["steps"] == i1["steps"] >= 3 and i2["status"] == "completed"
    assert_identical(compare_runs(runs[1], runs[2]))
    for f in ("profiles.nc", "bed.nc"):
        with xr.open_dataset(runs[1] / f) as a, xr.open_dataset(runs[2] / f) as b:
            for v in a.data_vars:
                np.testing.assert_array_equal(a[v].values, b[v].values, err_msg=f"{f}:{v}")
    with xr.open_dataset(runs[2] / "gauges.nc") as g:
        assert list(g["gauge"].values) == [f"G{k}" for k in range(1, 9)]
        np.testing.assert_allclose(g["gauge_x"].values, [0.64] * 4 + [1.94] * 4)
        np.testing.assert_allclose(g["gauge_y"].values, [0.165, -0.165, 0.5, -0.5, 0.33, -0.33, 0.99, -0.99])
        # downstream of the gate, dry at t = 0: the level is the sand's surface (one lattice layer, [0, 0.1])
        assert np.all(np.abs(g["water_level"].values[0] - 0.085) < 0.05)
    with xr.open_dataset(runs[2] / "profiles.nc") as pr:
        assert list(pr["section"].values) == ["axis", "y1", "y2", "y3"]
        np.testing.assert_allclose(pr["section_y"].values, [0.0, 0.2, 0.7, 1.45])
    with xr.open_dataset(runs[2] / "bed.nc") as bed:
        b0 = bed["bed_level"].values[0]
        xs, ys = bed["x"].values, bed["y"].values
        over = (xs[None, :] > 1.0) & (xs[None, :] < 8.5) & (np.abs(ys[:, None]) < 1.5)
        # the coarse lattice holds one sand layer (node at 0.05): its interface reads within dx/2 of it
        assert np.all(np.abs(b0[over] - 0.085) < 0.05 + 1e-9), b0[over].min()
        assert float(bed["eroded_volume"].values[0]) == 0.0
    r = subprocess.run([sys.executable, str(checker), str(runs[2])], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr

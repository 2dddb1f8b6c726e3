"""Water-level modes (scourhpc/levels.py, output.gauge_mode) against values worked out by hand (issue 27)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from scourhpc.levels import MODES, column_levels, floor_top, water_level

# samples every 0.01 m from -0.1 to 1.1 m; the floor's wall fraction ramps linearly 1 -> 0 over [-0.01, 0.01],
# so its 1/2 crossing (the floor top) is z = 0 exactly
Z = (np.arange(121) - 10) * 0.01
WALL = np.clip(0.5 - Z / 0.02, 0.0, 1.0)


def splash() -> np.ndarray:
    """A 0.3 m column (fraction 1 up to 0.28, linear to 0 at 0.32) and, above an air gap, a sheet: a triangle of
    peak 0.8 at 0.65 m, zero outside [0.6, 0.7]. Piecewise linear with kinks on samples: linear interpolation is
    exact."""
    col = np.clip((0.32 - Z) / 0.04, 0.0, 1.0)
    sheet = 0.8 * np.maximum(0.0, 1.0 - np.abs(Z - 0.65) / 0.05)
    return np.where(Z < 0, 0.0, col + sheet)


# by hand: highest 1/2 crossing on the sheet's upper flank 0.8 (1 - (z - 0.65) / 0.05) = 0.5 -> z = 0.66875;
# column top 0.3 (the ramp's midpoint); depth = 0.28 + 0.04 / 2 (column) + 0.8 * 0.1 / 2 (sheet) = 0.34
SPLASH = {"highest": 0.66875, "column": 0.30, "depth": 0.34}


def tanh_profile(H=0.405, w=0.02) -> np.ndarray:
    return np.where(Z < 0, 0.0, 0.5 * (1.0 - np.tanh((Z - H) / w)))


def tanh_depth(H=0.405, w=0.02, top=Z[-1]) -> float:
    """0 + int_0^top 0.5 (1 - tanh((z - H) / w)) dz, in closed form."""
    lc = lambda x: abs(x) + math.log1p(math.exp(-2 * abs(x))) - math.log(2.0)  # noqa: E731 (log cosh)
    return 0.5 * top - 0.5 * w * (lc((top - H) / w) - lc(-H / w))


def test_floor_of_the_ramp_is_zero():
    assert abs(floor_top(Z, WALL)) < 1e-12


@pytest.mark.parametrize("mode", MODES)
def test_splash_sheet_above_an_air_gap(mode):
    assert water_level(Z, splash(), 0.0, mode) == pytest.approx(SPLASH[mode], abs=1e-9)


def test_the_modes_differ_on_splash():
    """column ignores the sheet, highest reads its top, depth adds its volume."""
    f = splash()
    lv = {m: water_level(Z, f, 0.0, m) for m in MODES}
    assert lv["column"] < lv["depth"] < lv["highest"]
    # without the sheet all three agree on 0.3
    col = np.where(Z < 0, 0.0, np.clip((0.32 - Z) / 0.04, 0.0, 1.0))
    for m in MODES:
        assert water_level(Z, col, 0.0, m) == pytest.approx(0.30, abs=1e-9)


@pytest.mark.parametrize("mode", MODES)
def test_smooth_tanh_interface(mode):
    """A tanh interface centred between samples (0.405 m): the 1/2 crossing is symmetric, so linear interpolation
    gives 0.405 exactly; the depth is the closed-form integral (the trapezoid rule misses it by < 1e-6 here)."""
    ref = {"highest": 0.405, "column": 0.405, "depth": tanh_depth()}[mode]
    assert water_level(Z, tanh_profile(), 0.0, mode) == pytest.approx(ref, abs=1e-6)
    assert abs(tanh_depth() - 0.405) < 1e-9  # a sharp interface: the integral is the interface height


@pytest.mark.parametrize("mode", MODES)
def test_dry_line_reads_the_floor(mode):
    assert water_level(Z, np.zeros_like(Z), 0.0, mode) == pytest.approx(0.0, abs=1e-12)
    assert math.isnan(water_level(Z, np.zeros_like(Z), math.nan, mode))  # no wall, no water


def test_drop_resting_above_a_dry_floor():
    """A detached blob (fraction 1 on [0.5, 0.6]) over a dry floor: column is dry, highest is its top,
    depth its thickness."""
    f = np.where((Z >= 0.5 - 1e-9) & (Z <= 0.6 + 1e-9), 1.0, 0.0)
    assert water_level(Z, f, 0.0, "column") == 0.0
    assert water_level(Z, f, 0.0, "highest") == pytest.approx(0.605, abs=1e-9)  # 1 at 0.6, 0 at 0.61
    assert water_level(Z, f, 0.0, "depth") == pytest.approx(0.11, abs=1e-9)  # trapezoid: 0.1 + 2 * 0.01 / 2


def test_column_full_to_the_top_of_the_line():
    f = np.where(Z < 0, 0.0, 1.0)
    assert water_level(Z, f, 0.0, "column") == pytest.approx(Z[-1])
    assert water_level(Z, f, 0.0, "depth") == pytest.approx(Z[-1])


def test_wall_deficit_next_to_the_floor():
    """Next to the floor the fraction dips (0.25 at the floor, linear to 1 at 0.06 m: the boundary particles hold
    the fluid off) under a 0.3 m column. With a skin of 0.1 m, column reads 0.3 and depth counts the band as full
    (0.3); without a skin column reads the floor dry and depth loses the band's deficit
    (int_0^0.06 (1 - f) = 0.06 * 0.75 / 2 = 0.0225). Highest sees no deficit.
    A drop beyond the skin over a dry floor stays dry."""
    col = np.clip((0.32 - Z) / 0.04, 0.0, 1.0)
    f = np.where(Z < 0, 0.0, np.minimum(col, 0.25 + 0.75 * np.clip(Z / 0.06, 0.0, 1.0)))
    assert water_level(Z, f, 0.0, "column", skin=0.1) == pytest.approx(0.30, abs=1e-9)
    assert water_level(Z, f, 0.0, "depth", skin=0.1) == pytest.approx(0.30, abs=1e-9)
    assert water_level(Z, f, 0.0, "highest", skin=0.1) == pytest.approx(0.30, abs=1e-9)
    assert water_level(Z, f, 0.0, "column") == 0.0
    # ... less 0.0225, plus 0.01 * (0.375 - 0.3125): below the first sample (0.01 m) f is taken as that sample's
    assert water_level(Z, f, 0.0, "depth") == pytest.approx(0.30 - 0.0225 + 0.000625, abs=1e-9)
    drop = np.where((Z >= 0.2 - 1e-9) & (Z <= 0.25 + 1e-9), 1.0, 0.0)
    assert water_level(Z, drop, 0.0, "column", skin=0.1) == 0.0
    assert water_level(Z, drop, 0.0, "depth", skin=0.1) == pytest.approx(0.06, abs=1e-9)  # 0.05 + 0.01


def test_unknown_mode():
    with pytest.raises(ValueError, match="gauge mode"):
        water_level(Z, splash(), 0.0, "top")


def _old_levels(z, s):
    """Columns.levels before issue 27 (the highest crossing), verbatim in numpy: "highest" must stay identical."""
    def crossing(z, f, level=0.5):
        above = np.nonzero(f >= level)[0]
        if len(above) == 0:
            return float("nan")
        k = above[-1]
        if k == len(f) - 1:
            return float(z[k])
        f0, f1 = f[k], f[k + 1]
        return float(z[k] + (z[k + 1] - z[k]) * (f0 - level) / (f0 - f1))

    def floor(z, f, level=0.5):
        inside = np.nonzero(f >= level)[0]
        if len(inside) == 0:
            return float("nan")
        k = inside[0]
        while k + 1 < len(f) and f[k + 1] >= level:
            k += 1
        if k == len(f) - 1:
            return float(z[k])
        f0, f1 = f[k], f[k + 1]
        return float(z[k] + (z[k + 1] - z[k]) * (f0 - level) / (f0 - f1))

    free = 1.0 - s[..., 2]
    share = np.where(free > 0.25, 1.0 / np.maximum(free, 0.25), 0.0)
    fluid = (s[..., 0] + s[..., 1]) * share
    sed = s[..., 1] * share
    surf = np.array([crossing(z, fluid[k]) for k in range(len(s))])
    bed = np.array([crossing(z, sed[k]) for k in range(len(s))])
    wall = np.array([floor(z, s[k, :, 2]) for k in range(len(s))])
    return np.where(np.isnan(surf), wall, surf), np.where(np.isnan(bed), wall, bed)


def _lines() -> np.ndarray:
    """Kernel sums (fluid, sediment, wall, pressure) of lines: splash, tanh, dry, a sediment bed under water,
    a line with no wall and no water, and noise (the walls take part of the support next to the floor)."""
    rng = np.random.default_rng(7)
    free = 1.0 - WALL
    fr = [splash(), tanh_profile(), np.zeros_like(Z)]
    sed = [np.zeros_like(Z)] * 3
    bed = np.where(Z < 0, 0.0, np.clip((0.12 - Z) / 0.04, 0.0, 1.0))
    fr.append(np.maximum(bed, tanh_profile(0.5)))
    sed.append(bed)
    s = np.zeros((6, len(Z), 4))
    for k in range(4):
        s[k, :, 0] = (fr[k] - sed[k]) * free
        s[k, :, 1] = sed[k] * free
        s[k, :, 2] = WALL
    s[5, :, :3] = rng.uniform(0, 1, (len(Z), 3)) * [0.8, 0.2, 0.6]
    return s


def test_highest_is_the_old_reading_bit_for_bit():
    s = _lines()
    surf, bed = column_levels(Z, s, "highest")
    ref_s, ref_b = _old_levels(Z, s)
    np.testing.assert_array_equal(surf, ref_s)
    np.testing.assert_array_equal(bed, ref_b)


def test_column_levels_from_kernel_sums():
    """The wall share correction restores the fractions: the modes give the hand values from the sums; the bed
    (sediment 1/2 crossing at 0.10) is the same in every mode."""
    s = _lines()
    for m in MODES:
        surf, bed = column_levels(Z, s, m)
        assert surf[0] == pytest.approx(SPLASH[m], abs=1e-9)
        assert surf[1] == pytest.approx({"depth": tanh_depth()}.get(m, 0.405), abs=1e-6)
        assert surf[2] == pytest.approx(0.0, abs=1e-12)
        assert bed[3] == pytest.approx(0.10, abs=1e-9) and bed[0] == pytest.approx(0.0, abs=1e-12)
        assert math.isnan(surf[4]) and math.isnan(bed[4])


def test_scene_key_and_file_attributes(tmp_path):
    import xarray as xr

    from scourhpc.io import GaugeWriter, ProfileWriter
    from scourhpc.scene import SceneError, load_scene

    assert load_scene("dambreak2d").output.gauge_mode == "column"
    assert load_scene("dambreak2d", ['output.gauge_mode="depth"']).output.gauge_mode == "depth"
    with pytest.raises(SceneError, match="gauge_mode"):
        load_scene("dambreak2d", ['output.gauge_mode="top"'])
    g = GaugeWriter(tmp_path / "g.nc", scene_name="s", version="0", dim=2, gauge_names=["H1"],
                    gauge_xy=np.zeros((1, 1)), probe_names=[], probe_xyz=np.zeros((0, 2)), has_front=False,
                    level_mode="depth")
    g.append(0.0, np.array([0.1]), np.zeros(0))
    g.flush()
    p = ProfileWriter(tmp_path / "p.nc", scene_name="s", version="0", section_names=["c"],
                      section_y=np.array([np.nan]), x=np.array([0.0, 1.0]), level_mode="column")
    p.append(0.0, np.zeros((1, 2)), np.zeros((1, 2)))
    p.flush()
    with xr.open_dataset(tmp_path / "g.nc") as ds:
        assert ds.water_level.attrs["mode"] == "depth"
    with xr.open_dataset(tmp_path / "p.nc") as ds:
        assert ds.free_surface.attrs["mode"] == "column"


@pytest.mark.slow
def test_gauge_modes_script(tmp_path):
    """workflows/bench/gauge_modes.py at toy size on the CPU: a run stopped early and continued (two segments),
    the table of all modes, and gauges.nc (output.gauge_mode "column") equal to the levels recomputed from the kept
    sums with the one function."""
    from bench import bench_module

    gm = bench_module("gauge_modes")
    sets = ["wall_probes=[]", "domain.min=[-0.35,-0.35,-0.35]", "domain.max=[3.57,1.35,1.35]"]
    first = gm.run_one(0.08, 0.01, "cpu", tmp_path, sets, tmp_path / "work", snapshot_interval=0.005)
    # continue the same run to a later end (a resume in place from its last snapshot)
    paths = gm.run_one(0.08, 0.02, "cpu", tmp_path, sets, tmp_path / "work", snapshot_interval=0.005)
    assert len(first) == 1 and len(paths) == 2
    r = gm.levels_of(paths)
    assert r["recorded"][0] == "column"
    t = r["time"]
    assert np.all(np.diff(t) > 0) and abs(t[-1] - 0.02) < 1e-9 and len(t) == len(r["recorded"][1])
    assert gm.check_recorded(r) < 1e-12
    h4 = {m: r["levels"][m][0, 3] for m in MODES}  # the reservoir at rest, 0.55 m deep
    assert all(abs(v - 0.55) < 0.02 for v in h4.values()), h4
    text = gm.table(paths)
    assert "| H2 | depth |" in text and "max |diff| 0.00e+00" in text

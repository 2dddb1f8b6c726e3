"""`scourhpc collect` carries the wall sensors (issue 27): wall_pressure and its filtered companion on their own
time axis, with the sensors' coordinates, from run directories written by the solver's own GaugeWriter."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from scourhpc.io import GaugeWriter, RunInfo
from scourhpc.scene import WallProbe
from scourhpc.sweep.collect import collect


def _run(d: Path, amp: float, dt: float) -> Path:
    d.mkdir(parents=True)
    walls = [WallProbe(name=n, position=(1.0, z), normal=(-1.0, 0.0), diameter=0.005, interval=dt,
                       filter_window=0.004, offset=0.0) for n, z in (("S3", 0.003), ("S15", 0.015))]
    g = GaugeWriter(d / "gauges.nc", scene_name="toy", version="test", dim=2, gauge_names=["G1"],
                    gauge_xy=np.array([[0.1]]), probe_names=[], probe_xyz=np.zeros((0, 2)), has_front=False,
                    wall_probes=walls)
    for t in (0.0, 0.01):
        g.append(t, [0.1], [])
    tw = np.round(np.arange(0.0, 0.01 + dt / 2, dt), 12)
    g.append_wall(tw, np.stack([amp * (1 + tw), 2 * amp * (1 + tw)], axis=1))
    g.flush()
    info = RunInfo(d, {"ranks": 1})
    info.update(status="completed", steps=10, simulated_time=0.01, wall_time=1.0, particles={"water": 10},
                devices=["cpu"], time_per_pass={})
    info.write()
    return d


def test_collect_puts_wall_sensors_of_every_member_on_one_axis(tmp_path):
    a = _run(tmp_path / "a", 100.0, 0.001)
    b = _run(tmp_path / "b", 300.0, 0.002)  # a slower sensor rate: interpolated onto the first member's axis
    ds = collect([a, b])
    assert ds.wall_pressure.dims == ("member", "wall_time", "wall_probe")
    assert list(ds.wall_probe.values) == ["S3", "S15"]
    np.testing.assert_allclose(ds.wall_time.values, np.arange(11) * 0.001, atol=1e-12)
    t = ds.wall_time.values
    np.testing.assert_allclose(ds.wall_pressure.sel(member="a", wall_probe="S15"), 200.0 * (1 + t), rtol=1e-12)
    np.testing.assert_allclose(ds.wall_pressure.sel(member="b", wall_probe="S3"), 300.0 * (1 + t), rtol=1e-12)
    assert "wall_pressure_filtered" in ds and ds.wall_pressure.attrs["units"] == "Pa"
    np.testing.assert_allclose(ds.wall_probe_z.values if "wall_probe_z" in ds else ds.wall_probe_y.values,
                               [0.003, 0.015])
    np.testing.assert_allclose(ds.wall_normal_x.values, [-1.0, -1.0])
    assert ds.wall_pressure_filtered.attrs["filter_window_units"] == "s"

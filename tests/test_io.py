"""Run-directory writers: layouts against the interface contract, atomicity, round trips, progress output."""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import h5py
import numpy as np
import pytest
import xarray as xr
from conftest import CHECKER

from scourhpc.io import (
    GaugeWriter,
    ProfileWriter,
    Progress,
    RunInfo,
    atomic_write,
    latest_snapshot,
    read_snapshot,
    versions,
    write_json_atomic,
    write_snapshot,
)


def _open(path: Path) -> xr.Dataset:
    # Load and close at once so the file is not held open while tests rewrite it.
    with xr.open_dataset(path) as ds:
        return ds.load()


def _fields(n: int, dim: int, seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {
        "position": rng.random((n, dim)).astype(np.float32),
        "velocity": rng.standard_normal((n, dim)).astype(np.float32),
        "density": (1000 + rng.random(n)).astype(np.float32),
        "pressure": rng.random(n).astype(np.float32),
        "phase": rng.integers(0, 2, n).astype(np.int32),
        "id": rng.permutation(n).astype(np.int64),
        "yielded": rng.random(n) > 0.5,
        "position_f64": rng.random((n, dim)),
        "stress": rng.random((n, dim, dim)),  # no XDMF type fits: kept in HDF5 only
    }


# --- atomic writes ---------------------------------------------------------------------------------------


def test_atomic_write_replaces_file(tmp_path: Path) -> None:
    target = tmp_path / "out.bin"
    target.write_bytes(b"old")
    with atomic_write(target) as tmp:
        assert isinstance(tmp, str)
        assert os.path.basename(tmp) == f".out.bin.tmp-{os.getpid()}"
        assert os.path.dirname(tmp) == str(tmp_path)
        Path(tmp).write_bytes(b"new")
        assert target.read_bytes() == b"old"  # not visible before success
    assert target.read_bytes() == b"new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.bin"]


def test_atomic_write_exception_keeps_previous_file(tmp_path: Path) -> None:
    target = tmp_path / "out.json"
    write_json_atomic(target, {"a": 1})
    with pytest.raises(RuntimeError, match="boom"), atomic_write(target, "w") as tmp:
        Path(tmp).write_text('{"a": ')
        raise RuntimeError("boom")
    assert json.loads(target.read_text()) == {"a": 1}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.json"]
    with pytest.raises(ValueError, match="write mode"), atomic_write(target, "r"):
        pass


def test_write_json_atomic_converts_numpy(tmp_path: Path) -> None:
    obj = {
        "b": np.float32(1.5),
        "a": np.int64(3),
        "arr": np.arange(3),
        "flag": np.bool_(True),
        "nan": float("nan"),
        "nested": {np.int32(2): [np.float64(0.25), (1, 2)], "path": tmp_path},
    }
    write_json_atomic(tmp_path / "x.json", obj)
    text = (tmp_path / "x.json").read_text()
    back = json.loads(text)
    assert list(back) == ["b", "a", "arr", "flag", "nan", "nested"]  # key order kept
    assert back == {
        "b": 1.5,
        "a": 3,
        "arr": [0, 1, 2],
        "flag": True,
        "nan": None,
        "nested": {"2": [0.25, [1, 2]], "path": str(tmp_path)},
    }
    assert text.startswith('{\n  "b"')  # indent=2


# --- gauges.nc --------------------------------------------------------------------------------------------


def test_gauges_2d_layout(tmp_path: Path) -> None:
    path = tmp_path / "gauges.nc"
    w = GaugeWriter(
        path,
        scene_name="dambreak",
        version="0.1.0",
        dim=2,
        gauge_names=["H1", "H2"],
        gauge_xy=np.array([[0.5], [1.5]]),
        probe_names=["P1"],
        probe_xyz=np.array([[3.22, 0.16]]),
        has_front=True,
        attrs={"dx": 0.01, "symmetric": False, "effects": ["eos", "delta_sph"], "meta": {"k": 1}},
    )
    times = [0.0, 0.05, 0.1]
    for i, t in enumerate(times):
        w.append(t, np.array([0.6, 0.0]) + i, np.array([1e3 * i]), None if i == 0 else 0.6 + i)
    assert w.n_samples == 3
    w.flush()
    ds = _open(path)
    assert dict(ds.sizes) == {"time": 3, "gauge": 2, "probe": 1}
    assert ds["water_level"].dims == ("time", "gauge")
    assert ds["pressure"].dims == ("time", "probe")
    assert ds["front_position"].dims == ("time",)
    assert list(ds["gauge"].values) == ["H1", "H2"]
    assert list(ds["probe"].values) == ["P1"]
    np.testing.assert_array_equal(ds["time"].values, times)
    np.testing.assert_array_equal(ds["gauge_x"].values, [0.5, 1.5])
    np.testing.assert_array_equal(ds["probe_x"].values, [3.22])
    np.testing.assert_array_equal(ds["probe_y"].values, [0.16])
    assert "gauge_y" not in ds and "probe_z" not in ds  # 2-D: vertical is y, gauges are placed by x only
    np.testing.assert_array_equal(ds["water_level"].values, [[0.6, 0.0], [1.6, 1.0], [2.6, 2.0]])
    np.testing.assert_array_equal(ds["pressure"].values[:, 0], [0.0, 1e3, 2e3])
    fp = ds["front_position"].values
    assert np.isnan(fp[0]) and fp[1:].tolist() == [1.6, 2.6]
    units = {"time": "s", "gauge_x": "m", "probe_x": "m", "probe_y": "m", "water_level": "m"}
    units |= {"pressure": "Pa", "front_position": "m"}
    for name, unit in units.items():
        assert ds[name].attrs["units"] == unit, name
        assert ds[name].attrs["long_name"], name
    assert ds["water_level"].attrs["long_name"] == "free-surface elevation at water-level gauge"
    assert ds["pressure"].attrs["long_name"] == "pressure at probe (Shepard-normalised SPH interpolation)"
    assert ds.attrs["Conventions"] == "CF-1.8"
    assert ds.attrs["scene"] == "dambreak"
    assert ds.attrs["source"] == "scourhpc 0.1.0"
    assert ds.attrs["title"] and ds.attrs["history"]
    assert ds.attrs["dx"] == 0.01
    assert ds.attrs["symmetric"] == "false"
    assert json.loads(ds.attrs["effects"]) == ["eos", "delta_sph"]
    assert json.loads(ds.attrs["meta"]) == {"k": 1}


def test_gauges_3d_layout(tmp_path: Path) -> None:
    path = tmp_path / "gauges.nc"
    w = GaugeWriter(
        path,
        scene_name="flume3d",
        version="0.1.0",
        dim=3,
        gauge_names=["G1", "G2", "G3"],
        gauge_xy=np.array([[1.0, 0.1], [2.0, 0.2], [3.0, 0.3]]),
        probe_names=["P1", "P2"],
        probe_xyz=np.array([[1.0, 0.5, 0.05], [2.0, 0.5, 0.1]]),
        has_front=False,
    )
    w.append(0.0, np.zeros(3), np.zeros(2), 4.0)  # front ignored without has_front
    w.append(0.01, np.ones(3), np.full(2, 9.81e3), None)
    w.flush()
    ds = _open(path)
    assert dict(ds.sizes) == {"time": 2, "gauge": 3, "probe": 2}
    np.testing.assert_array_equal(ds["gauge_y"].values, [0.1, 0.2, 0.3])
    np.testing.assert_array_equal(ds["probe_z"].values, [0.05, 0.1])
    for c in ("gauge_x", "gauge_y", "probe_x", "probe_y", "probe_z"):
        assert ds[c].attrs["units"] == "m"
        assert c in ds.coords
    assert "front_position" not in ds
    np.testing.assert_array_equal(ds["pressure"].values[1], [9.81e3, 9.81e3])


def test_gauges_without_probes_or_gauges(tmp_path: Path) -> None:
    w = GaugeWriter(
        tmp_path / "g.nc",
        scene_name="s",
        version="v",
        dim=2,
        gauge_names=["G"],
        gauge_xy=np.array([0.3]),  # 1-D accepted in 2-D
        probe_names=[],
        probe_xyz=np.empty((0, 2)),
        has_front=False,
    )
    w.append(0.0, np.array([0.1]), np.array([]), None)
    w.flush()
    ds = _open(tmp_path / "g.nc")
    assert "probe" not in ds.dims and "pressure" not in ds
    assert ds["water_level"].values.tolist() == [[0.1]]

    w = GaugeWriter(
        tmp_path / "p.nc",
        scene_name="s",
        version="v",
        dim=3,
        gauge_names=[],
        gauge_xy=np.empty((0, 2)),
        probe_names=["P"],
        probe_xyz=[[0.0, 0.0, 0.1]],
        has_front=True,
    )
    w.flush()  # zero samples is still a valid file
    ds = _open(tmp_path / "p.nc")
    assert "gauge" not in ds.dims and "water_level" not in ds
    assert ds.sizes["time"] == 0 and ds["pressure"].dims == ("time", "probe")


def test_gauges_validation() -> None:
    kw = dict(scene_name="s", version="v", probe_names=[], probe_xyz=np.empty((0, 2)), has_front=False)
    with pytest.raises(ValueError, match="dim"):
        GaugeWriter("g.nc", dim=4, gauge_names=[], gauge_xy=np.empty((0, 3)), **kw)
    with pytest.raises(ValueError, match="unique"):
        GaugeWriter("g.nc", dim=2, gauge_names=["a", "a"], gauge_xy=[[0.0], [1.0]], **kw)
    with pytest.raises(ValueError, match="names"):
        GaugeWriter("g.nc", dim=2, gauge_names=["a"], gauge_xy=[[0.0], [1.0]], **kw)
    w = GaugeWriter("g.nc", dim=2, gauge_names=["a"], gauge_xy=[[0.0]], **kw)
    w.append(1.0, [0.0], [])
    with pytest.raises(ValueError, match="does not follow"):
        w.append(1.0, [0.0], [])
    with pytest.raises(ValueError, match="water_level"):
        w.append(2.0, [0.0, 1.0], [])


def test_gauges_failed_flush_keeps_last_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "gauges.nc"
    w = GaugeWriter(
        path,
        scene_name="s",
        version="v",
        dim=2,
        gauge_names=["G"],
        gauge_xy=[[0.0]],
        probe_names=[],
        probe_xyz=np.empty((0, 2)),
        has_front=False,
    )
    w.append(0.0, [1.0], [])
    w.flush()
    w.append(0.1, [2.0], [])

    def crash(self: xr.Dataset, target: str, *args: object, **kwargs: object) -> None:
        Path(target).write_bytes(b"CDF\x01 truncated")  # as if the process died mid-write
        raise OSError("disk full")

    monkeypatch.setattr(xr.Dataset, "to_netcdf", crash)
    with pytest.raises(OSError, match="disk full"):
        w.flush()
    monkeypatch.undo()
    assert _open(path)["water_level"].values.tolist() == [[1.0]]
    assert [p.name for p in tmp_path.iterdir()] == ["gauges.nc"]
    w.flush()
    assert _open(path)["water_level"].values.tolist() == [[1.0], [2.0]]


# --- profiles.nc ------------------------------------------------------------------------------------------


def test_profiles_layout(tmp_path: Path) -> None:
    path = tmp_path / "profiles.nc"
    x = np.linspace(0.0, 2.0, 11)
    w = ProfileWriter(
        path,
        scene_name="scour",
        version="0.1.0",
        section_names=["centre", "wall"],
        section_y=np.array([np.nan, 0.25]),
        x=x,
        attrs={"dx": 0.002},
    )
    bed = np.stack([0.1 - 0.01 * x, 0.1 + 0.0 * x])
    for k in range(3):
        w.append(0.5 * k, bed - 0.001 * k, bed + 0.3)
    w.flush()
    ds = _open(path)
    assert dict(ds.sizes) == {"time": 3, "section": 2, "x": 11}
    for v in ("bed_level", "free_surface"):
        assert ds[v].dims == ("time", "section", "x")
        assert ds[v].attrs["units"] == "m"
    assert ds["bed_level"].attrs["long_name"] == "sediment-water interface height"
    assert ds["free_surface"].attrs["long_name"] == "free-surface height"
    assert ds["x"].attrs == {"units": "m", "long_name": "distance along the flume", "axis": "X"}
    assert ds["section_y"].attrs["units"] == "m"
    assert list(ds["section"].values) == ["centre", "wall"]
    y = ds["section_y"].values
    assert np.isnan(y[0]) and y[1] == 0.25
    np.testing.assert_array_equal(ds["x"].values, x)
    np.testing.assert_allclose(ds["bed_level"].values[2], bed - 0.002)
    np.testing.assert_allclose(ds["free_surface"].sel(section="wall").values[:, 0], 0.4)
    assert ds.attrs["Conventions"] == "CF-1.8" and ds.attrs["scene"] == "scour"
    with pytest.raises(ValueError, match="bed_level"):
        w.append(2.0, np.zeros((1, 11)), np.zeros((2, 11)))


# --- snapshots --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("dim", [2, 3])
def test_snapshot_round_trip_and_xdmf(tmp_path: Path, dim: int) -> None:
    assert latest_snapshot(tmp_path) is None
    written = []
    for k, n in enumerate((50, 60, 40)):
        fields = _fields(n, dim, seed=k)
        path = write_snapshot(
            tmp_path,
            step=1000 * k + 7,
            time=0.1 * k,
            dx=0.01,
            h=0.013,
            phase_names=["water", "sediment"],
            fields=fields,
        )
        written.append((path, fields, n))
    names = [Path(p).name for p, _, _ in written]
    assert names == ["snap_000000.h5", "snap_000001.h5", "snap_000002.h5"]  # sequential, not the step
    assert latest_snapshot(tmp_path) == written[-1][0]

    for k, (path, fields, _) in enumerate(written):
        back, attrs = read_snapshot(path)
        assert set(back) == set(fields)
        for name, arr in fields.items():
            assert back[name].dtype == arr.dtype, name
            np.testing.assert_array_equal(back[name], arr)
        assert attrs["time"] == pytest.approx(0.1 * k) and attrs["step"] == 1000 * k + 7
        assert attrs["dx"] == 0.01 and attrs["h"] == 0.013 and attrs["dim"] == dim
        assert attrs["phase_names"] == ["water", "sediment"]

    xdmf = tmp_path / "particles" / "particles.xdmf"
    root = ET.parse(xdmf).getroot()
    assert root.tag == "Xdmf" and root.get("Version") == "3.0"
    series = root.find("Domain/Grid")
    assert series.get("GridType") == "Collection" and series.get("CollectionType") == "Temporal"
    grids = series.findall("Grid")
    assert [g.get("Name") for g in grids] == ["snap_000000", "snap_000001", "snap_000002"]
    for g, (path, _, n) in zip(grids, written, strict=True):
        topo = g.find("Topology")
        assert topo.get("TopologyType") == "Polyvertex" and topo.get("NumberOfElements") == str(n)
        geom = g.find("Geometry")
        assert geom.get("GeometryType") == ("XY" if dim == 2 else "XYZ")
        item = geom.find("DataItem")
        assert item.text == f"{Path(path).name}:/position" and item.get("Dimensions") == f"{n} {dim}"
        attrs = {a.get("Name"): a for a in g.findall("Attribute")}
        assert set(attrs) == {"velocity", "density", "pressure", "phase", "id", "yielded", "position_f64"}
        assert attrs["velocity"].get("AttributeType") == "Vector"
        assert attrs["velocity"].find("DataItem").get("Dimensions") == f"{n} {dim}"
        assert attrs["density"].get("AttributeType") == "Scalar"
        assert all(a.get("Center") == "Node" for a in attrs.values())
        assert attrs["id"].find("DataItem").get("NumberType") == "Int"
        assert attrs["id"].find("DataItem").get("Precision") == "8"
        assert attrs["position_f64"].find("DataItem").get("Precision") == "8"
        # Each referenced dataset exists with the declared shape.
        with h5py.File(path) as f:
            for a in attrs.values():
                d = a.find("DataItem")
                fname, ds_name = d.text.split(":/")
                assert fname == Path(path).name
                assert " ".join(map(str, f[ds_name].shape)) == d.get("Dimensions")
    assert float(grids[2].find("Time").get("Value")) == pytest.approx(0.2)
    assert sorted(p.name for p in (tmp_path / "particles").iterdir() if p.name.startswith(".")) == []


def test_snapshot_requires_position(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="position"):
        write_snapshot(
            tmp_path, step=0, time=0.0, dx=1.0, h=1.0, phase_names=["w"], fields={"id": np.arange(3)}
        )
    with pytest.raises(ValueError, match="position"):
        write_snapshot(
            tmp_path, step=0, time=0.0, dx=1.0, h=1.0, phase_names=["w"], fields={"position": np.zeros(3)}
        )


# --- run.json, versions -----------------------------------------------------------------------------------


def test_versions_and_runinfo(tmp_path: Path) -> None:
    v = versions()
    for key in ("scourhpc", "warp", "numpy", "h5py", "xarray", "netCDF4", "mpi4py", "mpi_library", "python"):
        assert isinstance(v[key], str) and v[key], key
    assert v["numpy"] == np.__version__
    assert v["hostname"] and v["platform"]
    info = RunInfo(tmp_path / "run", {"scene": {"name": "dambreak", "dx": np.float32(0.01)}, "versions": v})
    info.write()
    data = json.loads((tmp_path / "run" / "run.json").read_text())
    assert data["status"] == "running" and data["steps"] == 0
    info.update(
        status="completed",
        ranks=2,
        steps=np.int64(1234),
        simulated_time=1.0,
        wall_time=12.5,
        time_per_pass={"neighbours": np.float64(1.25), "forces": 3.5},
        particles={"water": np.int64(1000), "sediment": 500},
        devices=["cuda:0", "cuda:1"],
    )
    info.write()
    data = json.loads((tmp_path / "run" / "run.json").read_text())
    assert data["status"] == "completed" and data["steps"] == 1234 and data["ranks"] == 2
    assert data["time_per_pass"] == {"neighbours": 1.25, "forces": 3.5}
    assert data["particles"] == {"water": 1000, "sediment": 500}
    assert data["scene"]["dx"] == pytest.approx(0.01)
    assert data["versions"] == v
    with pytest.raises(ValueError, match="status"):
        info.update(status="done")


# --- the contract checker ---------------------------------------------------------------------------------


def test_synthetic_run_dir_passes_checker(tmp_path: Path) -> None:
    if not CHECKER.exists():
        pytest.skip(f"checker not found at {CHECKER}")
    run = tmp_path / "run"
    info = RunInfo(run, {"scene": {"name": "dambreak"}, "versions": {"scourhpc": "0.1.0"}})
    info.update(status="completed", ranks=1, steps=10, wall_time=0.5, simulated_time=0.1)
    info.write()
    g = GaugeWriter(
        run / "gauges.nc",
        scene_name="dambreak",
        version="0.1.0",
        dim=3,
        gauge_names=["H1"],
        gauge_xy=[[0.5, 0.2]],
        probe_names=["P1"],
        probe_xyz=[[1.0, 0.2, 0.05]],
        has_front=True,
    )
    p = ProfileWriter(
        run / "profiles.nc",
        scene_name="dambreak",
        version="0.1.0",
        section_names=["c"],
        section_y=[0.2],
        x=np.linspace(0, 1, 4),
    )
    for k in range(4):
        g.append(0.025 * k, [0.3 - 0.01 * k], [2e3], 0.5 + 0.1 * k)
        p.append(0.025 * k, np.zeros((1, 4)), np.full((1, 4), 0.3))
    g.flush()
    p.flush()
    for k in range(2):
        write_snapshot(
            run,
            step=5 * k,
            time=0.05 * k,
            dx=0.01,
            h=0.013,
            phase_names=["water"],
            fields=_fields(30, 3, seed=k),
        )
    res = subprocess.run([sys.executable, str(CHECKER), str(run)], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "ERROR" not in res.stdout and "2 snapshots" in res.stdout


# --- progress ---------------------------------------------------------------------------------------------


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_plain_lines_when_not_a_tty() -> None:
    out = io.StringIO()
    prog = Progress(1.0, stream=out, log_interval_s=0.0)
    for step in range(1, 6):
        prog.update(0.1 * step, 1e-4, step)
    prog.close("completed")
    lines = out.getvalue().splitlines()
    assert "\r" not in out.getvalue()
    assert len(lines) >= 6
    assert lines[0].startswith("t=0.1 s  dt=0.0001 s  step=1  steps/s=")
    assert "eta=" in lines[0]
    assert lines[-1].startswith("completed: t=0.5 s  steps=5")


def test_progress_interval_and_disabled() -> None:
    out = io.StringIO()
    prog = Progress(1.0, stream=out, log_interval_s=3600.0)
    for step in range(2000):
        prog.update(step * 1e-4, 1e-4, step)
    assert out.getvalue() == ""  # nothing before the first interval has elapsed
    off = io.StringIO()
    prog = Progress(1.0, enabled=False, stream=off)
    prog.update(0.5, 1e-3, 10)
    prog.close("failed")
    assert off.getvalue() == ""


def test_progress_bar_on_a_tty() -> None:
    out = _Tty()
    prog = Progress(2.0, stream=out)
    prog.interval = 0.0  # redraw on every check, to see the bar without waiting
    prog.update(1.0, 2e-4, 100)
    prog.close("completed")
    text = out.getvalue()
    draws = text.split("\n")[0].split("\r")[1:]  # every redraw starts with '\r': lifecycle.Tee keeps it out of run.log
    assert text.startswith("\r") and len(draws) >= 2 and "\n" not in "".join(draws)
    assert draws[-1].startswith(" 50.0% |" + "#" * 12 + "-" * 12 + "| t=1/2 s  dt=0.0002 s")
    assert "steps/s  eta" in draws[-1]
    assert text.endswith("\n") and text.split("\n")[1].startswith("completed: t=1 s  steps=100  wall=")


def test_progress_reads_the_clock_sparingly(monkeypatch: pytest.MonkeyPatch) -> None:
    import scourhpc.io.progress as progress_mod

    calls = 0
    real = progress_mod._time.perf_counter

    def counting() -> float:
        nonlocal calls
        calls += 1
        return real()

    monkeypatch.setattr(progress_mod._time, "perf_counter", counting)
    prog = Progress(1.0, stream=io.StringIO(), log_interval_s=3600.0)
    for step in range(10_000):
        prog.update(step * 1e-4, 1e-4, step)
    assert calls < 200


def test_output_schedule_lands_on_every_output_time():
    """recorders.OutputSchedule (shared by the serial and MPI loops): steps capped to the next output time land on
    every gauge, snapshot and profile time exactly once, and the final record is taken once at the end."""
    from types import SimpleNamespace

    from scourhpc.recorders import OutputSchedule

    out = SimpleNamespace(gauge_interval=0.1, snapshot_interval=0.25, profile_times=[0.3, 0.05])
    sched = OutputSchedule(out, end=0.5)
    t, seen = 0.0, {"gauge": [], "snapshot": [], "profile": []}

    def record(final=False):
        for kind in ("gauge", "snapshot"):
            if sched.due(kind, t, final):
                seen[kind].append(round(t, 12))
        if sched.profile_due(t):
            seen["profile"].append(round(t, 12))

    record()
    while t < 0.5 * (1 - 1e-12):
        nxt = sched.next_time()
        t += min(0.03, nxt - t)  # a step capped to the next output time
        if sched.reached(t):
            record()
    record(final=True)  # already recorded at t = end: nothing twice
    assert seen["gauge"] == [0.0, 0.1, 0.2, 0.3, 0.4, 0.5]
    assert seen["snapshot"] == [0.0, 0.25, 0.5]
    assert seen["profile"] == [0.05, 0.3]


def test_output_schedule_of_a_resumed_run_starts_at_its_start_time():
    """A run resumed at t = 0.3 records the profile times from 0.3 on, each once (before, every earlier profile time
    fell due at the first record and was appended again at the same time: the writer refused the second)."""
    from types import SimpleNamespace

    from scourhpc.recorders import OutputSchedule

    out = SimpleNamespace(gauge_interval=0.1, snapshot_interval=0.25, profile_times=[0.0, 0.1, 0.3, 0.4])
    sched = OutputSchedule(out, end=0.5, start=0.3)
    assert sched.next_time() == pytest.approx(0.3)
    assert sched.profile_due(0.3) and not sched.profile_due(0.3)
    assert sched.due("snapshot", 0.3) and sched.next["snapshot"] == pytest.approx(0.5)
    assert not sched.profile_due(0.39) and sched.profile_due(0.4)

"""One short real run (dambreak2d on the CPU, 2 ms) and what people do with it: `scourhpc plot`, the XDMF series in
VTK's XDMF reader, `collect`, and what the console shows (issue 24, Deliver 7 and Found 6)."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from scourhpc.cli import main
from scourhpc.io import read_snapshot, write_snapshot

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> tuple[Path, subprocess.CompletedProcess]:
    out = tmp_path_factory.mktemp("run") / "db"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    r = subprocess.run([sys.executable, "-m", "scourhpc", "run", "dambreak2d", "--device", "cpu", "--out", str(out),
                        "--end-time", "0.002", "--set", "output.snapshot_interval=0.001",
                        "--set", "output.profile_times=[0.0, 0.002]"], capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stderr
    return out, r


# --------------------------------------------------------------------------------------------- console
def test_cpu_run_prints_no_cuda_warning(run):
    """Warp's C library warns about the missing CUDA driver at init; a run that asked for the CPU must not show it
    (on a machine without a GPU this fails without cli.init_warp's muting)."""
    _, r = run
    assert "CUDA" not in r.stderr and "CUDA" not in r.stdout, r.stderr


def test_completed_is_printed_once(run, tmp_path, capsys):
    _, r = run
    said = [ln for ln in (r.stdout + r.stderr).splitlines() if ln.startswith("completed")]
    assert len(said) == 1, r.stdout + r.stderr
    assert re.search(r"^outputs in .*: \d+ steps, t = 0.002 s", r.stdout, re.M), r.stdout
    # without the progress bar the CLI's own line is the one that says so
    assert main(["run", "dambreak2d", "--device", "cpu", "--end-time", "0.0005", "--no-progress",
                 "--out", str(tmp_path / "quiet")]) == 0
    cap = capsys.readouterr()
    said = [ln for ln in (cap.out + cap.err).splitlines() if ln.startswith("completed")]
    assert len(said) == 1 and "outputs in" in said[0], cap


# ------------------------------------------------------------------------------------------------- plot
def _png_ok(path: Path) -> None:
    import matplotlib.image as mpimg

    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", path
    img = mpimg.imread(path)
    assert img.shape[0] > 200 and img.shape[1] > 400
    colours = np.unique((img[..., :3] * 255).astype(np.uint8).reshape(-1, 3), axis=0)
    assert len(colours) > 20, f"{path} looks blank"


def test_plot_writes_pngs_and_prints_paths(run, tmp_path, capsys):
    out, _ = run
    assert main(["plot", str(out), "--out", str(tmp_path / "pics")]) == 0
    printed = capsys.readouterr().out.split()
    names = sorted(Path(p).name for p in printed)
    assert names == ["gauges.png", "particles.png", "probes.png", "profiles.png"], printed
    for p in printed:
        assert Path(p).parent == tmp_path / "pics"
        _png_ok(Path(p))
    # default folder RUN/plots, an earlier snapshot
    assert main(["plot", str(out), "--snapshot", "0"]) == 0
    assert all(Path(p).parent == out / "plots" for p in capsys.readouterr().out.split())


def test_plot_particles_colours_phases_and_speed(run, tmp_path, monkeypatch):
    """The particle figure has a phase panel (one scatter per phase, walls grey) and a speed panel (|v|)."""
    import matplotlib.figure

    from scourhpc import plot

    out, _ = run
    saved = []
    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", lambda fig, path, **k: saved.append(fig))
    plot.plot_particles(Path(sorted((out / "particles").glob("snap_*.h5"))[-1]), tmp_path, "t")
    ax_phase, ax_speed = saved[0].axes[:2]
    assert sorted(t.get_text() for t in ax_phase.get_legend().get_texts()) == ["wall", "water"]
    f, _ = read_snapshot(sorted((out / "particles").glob("snap_*.h5"))[-1])
    speed = np.sqrt((f["velocity"] ** 2).sum(axis=1))[f["phase"] == 0]
    coloured = ax_speed.collections[1].get_array()
    assert np.allclose(np.sort(coloured), np.sort(speed)) and speed.max() > 0


@pytest.mark.parametrize("case", ["missing", "empty", "snapshot"])
def test_plot_errors_are_one_line(run, tmp_path, capsys, case):
    out, _ = run
    argv = {"missing": ["plot", str(tmp_path / "nope")], "empty": ["plot", str(tmp_path)],
            "snapshot": ["plot", str(out), "--snapshot", "99", "--out", str(tmp_path / "p")]}[case]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and err.startswith("scourhpc: error: plot: ") and "Traceback" not in err


def test_make_run_ends_with_a_plot():
    recipe = re.search(r"^run:.*\n((?:\t.*\n)+)", (ROOT / "Makefile").read_text(), re.M).group(1).splitlines()
    runs = [k for k, ln in enumerate(recipe) if "scourhpc run dambreak2d" in ln]
    plots = [k for k, ln in enumerate(recipe) if "scourhpc plot runs/dambreak2d" in ln]
    assert runs and plots and plots[-1] > runs[-1] and plots[-1] == len(recipe) - 1, recipe


# ------------------------------------------------------------------------------------------------- XDMF
def _vtk_series(xdmf: Path) -> tuple[list[float], list]:
    """(times, [(points (N, 3), {name: array}) per time]) as VTK's XDMF reader sees them."""
    pytest.importorskip("vtkmodules.vtkIOXdmf2", reason="VTK's XDMF reader: pip install vtk (the dev extra)")
    from vtkmodules.util.numpy_support import vtk_to_numpy
    from vtkmodules.vtkCommonExecutionModel import vtkStreamingDemandDrivenPipeline
    from vtkmodules.vtkIOXdmf2 import vtkXdmfReader

    reader = vtkXdmfReader()
    reader.SetFileName(str(xdmf))
    reader.UpdateInformation()
    info = reader.GetOutputInformation(0)
    times = list(info.Get(vtkStreamingDemandDrivenPipeline.TIME_STEPS()))
    frames = []
    for t in times:
        reader.UpdateTimeStep(t)
        grid = reader.GetOutputDataObject(0)
        pd = grid.GetPointData()
        arrays = {pd.GetArrayName(i): vtk_to_numpy(pd.GetArray(i)) for i in range(pd.GetNumberOfArrays())}
        frames.append((vtk_to_numpy(grid.GetPoints().GetData()), arrays))
    return times, frames


def _check_series(run_dir: Path) -> None:
    snaps = sorted((run_dir / "particles").glob("snap_*.h5"))
    assert len(snaps) >= 2
    times, frames = _vtk_series(run_dir / "particles" / "particles.xdmf")
    want = [float(read_snapshot(s)[1]["time"]) for s in snaps]
    assert times == sorted(set(times)) and np.allclose(times, want), (times, want)  # every time, once
    for snap, (points, arrays) in zip(snaps, frames):
        f, _ = read_snapshot(snap)
        n, dim = f["position"].shape
        assert points.shape == (n, 3)
        assert np.array_equal(points[:, :dim], f["position"]) and not points[:, dim:].any()
        for name, data in f.items():
            if name == "position":
                continue
            if data.ndim == 2 and data.shape[1] == dim:  # vectors: 3 components, z = 0 in 2-D
                assert arrays[name].shape == (n, 3), name
                assert np.array_equal(arrays[name][:, :dim], data) and not arrays[name][:, dim:].any(), name
            elif data.ndim == 1:
                assert np.array_equal(arrays[name], data.astype(arrays[name].dtype)), name


def test_xdmf_of_a_2d_run_in_vtk(run):
    _check_series(run[0])


def test_xdmf_3d_and_flags_in_vtk(tmp_path):
    """3-D snapshots with a bool field (stored as uint8) and a count that changes between times."""
    rng = np.random.default_rng(1)
    for k, t in enumerate((0.0, 0.05, 0.1)):
        n = 40 + k
        write_snapshot(tmp_path, step=k, time=t, dx=0.01, h=0.015, phase_names=["water", "sand"],
                       fields={"position": rng.random((n, 3)), "velocity": rng.random((n, 3)),
                               "phase": rng.integers(0, 3, n).astype(np.int32), "id": np.arange(n, dtype=np.int32),
                               "yielded": rng.random(n) > 0.5, "density": 1000 + rng.random(n)})
    _check_series(tmp_path)


# ---------------------------------------------------------------------------------------------- collect
def test_collect_out_into_an_unwritable_place(run, tmp_path, capsys):
    out, _ = run
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    places = [blocker / "sub"]
    if os.geteuid() != 0:  # permissions do not bind root
        ro = tmp_path / "readonly"
        ro.mkdir()
        ro.chmod(0o555)
        places.append(ro)
    for where in places:
        assert main(["collect", str(out), "--out", str(where / "all.nc")]) == 2
        err = capsys.readouterr().err
        assert err.startswith("scourhpc collect: ") and err.endswith("; choose a writable --out\n"), err
        assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert main(["collect", str(out), "--out", str(tmp_path / "all.nc")]) == 0


def test_plot_of_a_3d_snapshot_shows_the_mid_plane_slab(tmp_path, monkeypatch, capsys):
    """3-D: x against z of the particles within 2 dx of the mid-plane across the flow."""
    import matplotlib.figure

    rng = np.random.default_rng(2)
    n = 2000
    pos = rng.random((n, 3)) * [1.0, 0.5, 0.3]
    write_snapshot(tmp_path / "r3", step=0, time=0.0, dx=0.01, h=0.015, phase_names=["water", "wall"],
                   fields={"position": pos, "velocity": rng.random((n, 3)), "phase": (pos[:, 0] > 0.9).astype(np.int32),
                           "id": np.arange(n, dtype=np.int32)})
    saved = []
    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", lambda fig, path, **k: saved.append(fig))
    assert main(["plot", str(tmp_path / "r3")]) == 0
    assert capsys.readouterr().out.split() == [str(tmp_path / "r3" / "plots" / "particles.png")]
    ax = saved[0].axes[0]
    shown = np.concatenate([c.get_offsets() for c in ax.collections])
    slab = np.abs(pos[:, 1] - 0.5 * (pos[:, 1].min() + pos[:, 1].max())) <= 0.02
    assert len(shown) == slab.sum() and 0 < slab.sum() < n / 5
    assert np.allclose(np.sort(shown[:, 1]), np.sort(pos[slab, 2]))  # the vertical axis is z
    assert ax.get_ylabel() == "z [m]"

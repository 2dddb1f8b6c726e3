"""The Python API (scourhpc/api.py): the README's example runs as written, and the API reads back what the CLI
writes."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from scourhpc import api
from scourhpc.scene import SceneError

ROOT = Path(__file__).resolve().parents[1]


def _readme_example() -> str:
    text = (ROOT / "README.md").read_text()
    section = text.split("## Python API", 1)[1]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


def test_readme_example_runs(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    ns: dict = {}
    exec(compile(_readme_example(), "README.md", "exec"), ns)
    run = ns["run"]
    assert run.status == "completed" and run.exit_code == 0
    assert run.dir == Path("runs/notebook") and (tmp_path / "runs/notebook/run.json").is_file()
    assert run.info["scene"]["output"]["gauge_interval"] == 0.005  # the change() reached the run
    assert run.info["dx"] == 0.005 and run.info["simulated_time"] == pytest.approx(0.02)
    assert "fast_math" in run.info
    assert ns["gauges"].water_level.dims == ("time", "gauge")
    assert ns["last"]["time"] == pytest.approx(0.02) and ns["last"]["step"] == run.info["steps"]
    assert ns["last"]["position"].shape[0] == sum(run.info["particles"].values())


def test_change_refuses_bad_keys_and_values():
    scene = api.load("dambreak2d", ["scene.dx=0.005"])
    with pytest.raises(SceneError):
        api.change(scene, {"scene.dx": -1.0})
    assert api.change(scene, {"scene.end_time": 0.5}).end_time == 0.5
    assert scene.end_time != 0.5  # change() returns a new scene


def test_end_time_as_the_cli_gives_it():
    with pytest.raises(SceneError, match="must be > 0"):
        api.load("dambreak2d", end_time=0.0)
    assert api.load("dambreak2d", end_time=0.03).end_time == 0.03


def _mpi_ready() -> bool:
    import importlib.util
    import shutil
    import sys

    return (importlib.util.find_spec("mpi4py") is not None
            and ((Path(sys.executable).parent / "mpiexec").exists() or shutil.which("mpiexec") is not None))


@pytest.mark.skipif(not _mpi_ready(), reason="needs mpi4py and an mpiexec")
def test_ranks_launch_mpiexec_and_match_one_rank(tmp_path):
    """ranks=2 runs the scene as change() left it under mpiexec: the final snapshot of the run in this process, to
    the rounding of sums taken in another order (one process sorts by cell, the slabs by (cell, id))."""
    import numpy as np

    scene = api.change(api.load("dambreak2d", {"scene.dx": 0.005}, end_time=0.004),
                            {"output.snapshot_interval": 0.004})
    one = api.run(scene, tmp_path / "one", device="cpu")
    two = api.run(scene, tmp_path / "two", device="cpu", ranks=2)
    assert two.status == "completed" and two.info["ranks"] == 2 and two.exit_code == 0
    a, b = one.snapshot(), two.snapshot()
    assert a["step"] == b["step"]
    ka, kb = np.argsort(a["id"]), np.argsort(b["id"])
    for f in ("position", "velocity", "density"):
        scale = np.max(np.abs(a[f]))
        assert np.max(np.abs(a[f][ka] - b[f][kb])) <= 1e-5 * scale, (f, np.max(np.abs(a[f][ka] - b[f][kb])), scale)
    with pytest.raises(SceneError, match="not empty"):
        api.run(scene, tmp_path / "two", device="cpu", ranks=2)  # bad input under mpiexec: SceneError
    scene.courant = 0.1  # an edit the ranks would not see
    with pytest.raises(ValueError, match="attribute edits"):
        api.run(scene, tmp_path / "three", device="cpu", ranks=2)

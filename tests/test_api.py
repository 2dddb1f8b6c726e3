"""The Python API (scourhpc/api.py): the README's example runs as written, and the API reads back what the CLI
writes."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

import scourhpc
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
    scene = scourhpc.load("dambreak2d", ["scene.dx=0.005"])
    with pytest.raises(SceneError):
        scourhpc.change(scene, {"scene.dx": -1.0})
    assert scourhpc.change(scene, {"scene.end_time": 0.5}).end_time == 0.5
    assert scene.end_time != 0.5  # change() returns a new scene


def test_end_time_as_the_cli_gives_it():
    with pytest.raises(SceneError, match="must be > 0"):
        scourhpc.load("dambreak2d", end_time=0.0)
    assert scourhpc.load("dambreak2d", end_time=0.03).end_time == 0.03

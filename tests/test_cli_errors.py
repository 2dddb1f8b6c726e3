"""Issue 24, Found 4 and 6: each user error that used to print a traceback or a misleading message, as a test.

In-process through `scourhpc.cli.main` where the path allows it (fast); a subprocess where the interpreter itself is
part of the behaviour (a broken pipe).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from scourhpc import cli
from scourhpc.cli import main
from scourhpc.scene import SceneError, apply_overrides, load_scene, load_scene_dict

ROOT = Path(__file__).resolve().parents[1]


def _err(capsys) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return err


def _one_line(capsys) -> str:
    err = _err(capsys)
    assert len(err.splitlines()) == 1, err
    return err


def _unwritable(tmp_path: Path) -> list[Path]:
    """Folders nothing can be written into: below a regular file (even for root), and a mode-555 folder where
    permissions apply (not for root, who ignores them)."""
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    out = [blocker / "sub"]
    if os.geteuid() != 0:
        ro = tmp_path / "readonly"
        ro.mkdir()
        ro.chmod(0o555)
        out.append(ro)
    return out


# ----------------------------------------------------------------------------------------------- Found 4
def test_resume_from_a_file_that_is_not_hdf5(tmp_path, capsys):
    bad = tmp_path / "notes.h5"
    bad.write_text("not HDF5\n")
    assert main(["run", "dambreak2d", "--device", "cpu", "--out", str(tmp_path / "r"), "--resume", str(bad)]) == 2
    err = _one_line(capsys)
    assert f"--resume {bad}: not a readable snapshot" in err and "particles/snap_*.h5" in err
    # an HDF5 file, but not a snapshot
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as f:
        f["x"] = np.zeros(3)
    assert main(["run", "dambreak2d", "--device", "cpu", "--out", str(tmp_path / "r"), "--resume", str(other)]) == 2
    assert "not a scourhpc snapshot (missing position" in _one_line(capsys)


def test_cases_copy_into_an_unwritable_place(tmp_path, capsys):
    for where in _unwritable(tmp_path):
        assert main(["cases", "copy", "dambreak2d", str(where / "db.toml")]) == 2
        err = _one_line(capsys)
        assert "cases copy: cannot write" in err and "choose a writable path" in err


def test_sweep_out_into_an_unwritable_place(tmp_path, capsys):
    for where in _unwritable(tmp_path):
        assert main(["sweep", str(ROOT / "workflows/resolution.toml"), "--dry-run", "--out", str(where / "s")]) == 2
        err = _one_line(capsys)
        assert err.startswith(f"scourhpc sweep: {where / 's'}: ") and err.endswith("; choose a writable --out\n")


def test_broken_pipe_is_quiet():
    """`scourhpc cases | head -1`: the reader closes the pipe before the listing is written."""
    env = dict(os.environ, PYTHONUNBUFFERED="1", PYTHONPATH=str(ROOT))
    p = subprocess.Popen([sys.executable, "-m", "scourhpc", "cases"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         env=env)
    p.stdout.close()  # before the child has printed anything (its imports take far longer than this)
    err = p.stderr.read().decode()
    assert p.wait(timeout=60) == 0, err
    assert err == "", err


def test_ctrl_c_during_start_up(monkeypatch, capsys):
    """A KeyboardInterrupt before the run loop (imports, scene, particles, kernels): one line, exit 130."""
    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "load_scene", interrupted)
    assert main(["check", "dambreak2d"]) == cli.EXIT_SIGINT == 130
    assert _one_line(capsys) == "scourhpc: error: interrupted\n"
    monkeypatch.undo()
    monkeypatch.setattr(cli, "pick_device", interrupted)
    assert main(["run", "dambreak2d", "--device", "cpu", "--no-progress"]) == 130
    assert "interrupted" in _one_line(capsys)


# ----------------------------------------------------------------------------------------------- Found 6
def test_set_into_an_array_of_tables(capsys):
    assert main(["check", "dambreak2d", "--set", "fluid.5.max=1"]) == 2
    err = _one_line(capsys)
    assert "--set fluid.5.max: fluid is an array of 1 table(s) (indices 0..0); '5' is not one of its indices" in err
    assert "is not a table" not in err
    # a valid index reaches the block (it used to be refused as "'fluid' is not a table")
    scene = load_scene("dambreak2d", ["fluid.0.max=[0.05, 0.1]"])
    assert scene.fluid[0].max == (0.05, 0.1)
    with pytest.raises(SceneError, match=r"scene.dx is a value \(0.0028575\), not a table"):
        apply_overrides(load_scene_dict("dambreak2d"), ["scene.dx.x=1"])


@pytest.mark.parametrize("bad", ["=1", " =1", ".dx=1", "scene..dx=1", "scene.=1"])
def test_set_with_an_empty_key(bad, capsys):
    assert main(["check", "dambreak2d", "--set", bad]) == 2
    err = _one_line(capsys)
    assert f"--set '{bad}': the key has an empty part; expected KEY=VALUE" in err and "unknown table" not in err


def test_set_needs_quoted_strings(capsys):
    assert main(["check", "dambreak2d", "--set", "physics.viscosity=artificial"]) == 2
    err = _one_line(capsys)
    assert "'artificial' is not a TOML value; strings need quotes" in err
    assert """--set physics.viscosity='"artificial"'""" in err
    assert main(["check", "dambreak2d", "--set", 'physics.viscosity="artificial"']) == 0
    capsys.readouterr()
    assert main(["check", "dambreak2d", "--set", "scene.dx=[1,"]) == 2
    assert "not a TOML value (a number" in _one_line(capsys)


def test_check_of_a_directory(tmp_path, capsys):
    assert main(["check", str(tmp_path)]) == 2
    err = _one_line(capsys)
    assert "is a directory, not a scene file" in err and "does not exist" not in err
    (tmp_path / "scene.toml").write_text("")
    assert main(["check", str(tmp_path)]) == 2
    assert f"give {tmp_path / 'scene.toml'}" in _one_line(capsys)


def test_usage_errors_are_one_line_and_collect_prefix_once(capsys):
    assert main(["check"]) == 2
    assert _one_line(capsys) == ("scourhpc: error: the following arguments are required: scene; "
                                 "see `scourhpc check --help`\n")
    assert main(["collect", "runs/x"]) == 2
    err = _one_line(capsys)
    assert err.count("scourhpc collect") == 2 and err.startswith("scourhpc collect: the following arguments")
    assert "scourhpc collect: scourhpc collect" not in err
    assert main(["sweep"]) == 2
    assert "scourhpc sweep: scourhpc sweep" not in _one_line(capsys)
    assert main(["check", "dambreak2d", "--set", "\r"]) == 2  # control characters cannot split the line
    assert "'\\r'" in _one_line(capsys)


def test_scene_size_guard(capsys):
    """A typo in dx or the domain is refused before billions of particles (or cells) are allocated."""
    assert main(["check", "dambreak2d", "--set", "scene.dx=1e-7"]) == 2
    assert "particles, more than the 2147483647" in _one_line(capsys)
    assert main(["check", "dambreak2d", "--set", "domain.max=[1e9, 1e9]"]) == 2
    assert "domain:" in _one_line(capsys)
    assert main(["check", "dambreak2d", "--set", "scene.dx=0.005"]) == 0
    capsys.readouterr()

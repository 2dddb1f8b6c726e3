"""No traceback on any user error (issue 24): hypothesis mutates every built-in scene (types, ranges, missing and
extra keys, geometry outside the domain, broken TOML, bad `--set` strings) and draws random command lines; each
goes in-process through `scourhpc.cli.main` with `check` (validation, no simulation). Every outcome must be exit 0
(valid, nothing on stderr) or 2/3 with exactly one line on stderr and no "Traceback".

Default run: 300 scene mutations + 150 command lines. `pytest -m fuzz tests/test_no_traceback.py`: 10x as many.
"""

from __future__ import annotations

import contextlib
import io
import math
import os
import tempfile
import tomllib
from pathlib import Path
from typing import Any

import pytest
import tomli_w
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from scourhpc.cli import main
from scourhpc.scene import case_names, case_text

CASES = case_names()
# the large scenes at a coarser dx, so that a valid mutation's `check` (which builds the particles) stays fast
COARSE = {"dambreak3d": 0.06, "erodible_dambreak2d": 0.008, "erodible_dambreak2d_shallow": 0.004,
          "droplet_impact2d": 4e-5}
SMALL = [c for c in CASES if c not in COARSE]
N_SCENES, N_ARGV = 300, 150
LONG = 10  # the fuzz-marked runs: 3000 + 1500


def _base(name: str) -> dict:
    d = tomllib.loads(case_text(name))
    if name in COARSE:
        d["scene"]["dx"] = COARSE[name]
    return d


BASES = {c: _base(c) for c in CASES}


def _call(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(argv)
    return rc, out.getvalue(), err.getvalue()


def _assert_clean(argv: list[str], rc: int, out: str, err: str) -> None:
    event(f"exit {rc}")  # --hypothesis-show-statistics: how many were valid
    assert isinstance(rc, int) and rc in (0, 2, 3), (argv, rc, err)
    assert "Traceback" not in err + out, (argv, err)
    lines = err.splitlines()
    if rc == 0:
        assert len(lines) <= 1, (argv, err)  # `--version` may print nothing, `check` prints nothing on stderr
    else:
        assert len(lines) == 1 and lines[0].startswith("scourhpc"), (argv, err)


# ---------------------------------------------------------------------------------------------- strategies
def _paths(node: Any, prefix: tuple = ()) -> list[tuple]:
    """Every key path of a TOML tree (tables, arrays and their items, leaves)."""
    out = []
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
    for k, v in items:
        out.append(prefix + (k,))
        out += _paths(v, prefix + (k,))
    return out


def _get(d: Any, path: tuple) -> Any:
    for k in path:
        d = d[k]
    return d


scalar = st.one_of(
    st.integers(min_value=-(2**63), max_value=2**63 - 1),
    st.sampled_from([0, -1, 1, 2, 3, 4, 7, 10**9]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, -1.0, 1e-300, 1e300, math.inf, -math.inf, math.nan, 0.5, 1.5, 90.0, 1e6]),
    st.booleans(),
    st.text(max_size=12),
    st.sampled_from(["auto", "liquid", "sediment", "wall", "box", "sphere", "tank", "laminar", "x-", "q+", "x"]),
)
value = st.recursive(scalar, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                     st.dictionaries(st.text(min_size=1, max_size=8), inner,
                                                                     max_size=3)), max_leaves=6)
KEYS = st.one_of(st.sampled_from(["name", "dx", "min", "max", "kind", "phase", "shape", "sides", "layers", "type",
                                  "position", "radius", "center", "velocity", "rho0", "viscosity", "end_time",
                                  "profile_times", "periodic", "open", "y", "check_every", "bogus"]),
                 st.text(min_size=1, max_size=10))


@st.composite
def mutated_scene(draw) -> tuple[str, dict]:
    name = draw(st.sampled_from(CASES))
    d = tomllib.loads(tomli_w.dumps(BASES[name]))  # a deep copy
    for _ in range(draw(st.integers(1, 3))):
        paths = _paths(d)
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        parent, key = _get(d, path[:-1]), path[-1]
        op = draw(st.sampled_from(["replace", "scale", "delete", "add", "shift", "swap"]))
        if op == "replace":
            parent[key] = draw(value)
        elif op == "scale" and isinstance(parent[key], int | float) and not isinstance(parent[key], bool):
            factor = draw(st.sampled_from([-1.0, 0.0, 0.5, 2.0, 10.0, 1e3, 1e12]))
            parent[key] = parent[key] * factor if math.isfinite(parent[key] * factor) else math.inf
        elif op == "delete":
            del parent[key]
        elif op == "add":
            target = parent[key] if isinstance(parent[key], dict) else parent if isinstance(parent, dict) else None
            if target is not None:
                target[draw(KEYS)] = draw(value)
            elif isinstance(parent[key], list):
                parent[key].append(draw(value))
        elif op == "shift" and isinstance(parent[key], list) and parent[key] and all(
                isinstance(x, int | float) and not isinstance(x, bool) for x in parent[key]):
            # geometry moved by a multiple of the domain's size: outside it, or partly
            span = max(abs(x) for x in d.get("domain", {}).get("max", [1.0]) if isinstance(x, int | float)) or 1.0
            k = draw(st.integers(0, len(parent[key]) - 1))
            parent[key][k] += draw(st.sampled_from([-3.0, -1.0, -0.5, 0.5, 1.0, 3.0])) * span
        elif op == "swap" and isinstance(parent, dict) and len(parent) > 1:
            other = draw(st.sampled_from(sorted(k for k in parent if k != key)))
            parent[key], parent[other] = parent[other], parent[key]
    return name, d


set_key = st.one_of(
    st.sampled_from(["scene.dx", "scene.dim", "scene.end_time", "fluid.0.max", "fluid.5.max", "fluid.x.max",
                     "walls.0.sides", "phases.water.rho0", "phases.nope.kind", "scene.dx.more", "", ".", "scene.",
                     ".dx", "scene..dx", "physics.viscosity", "output.profile_times", "domain.max", "gauges.0",
                     "=", "a=b", "probes.0.position", "stability.check_every", "phases"]),
    st.text(alphabet="abcdefghijklmnopqrstuvwxyz._0123456789[]= ", max_size=20),
)
set_value = st.one_of(
    st.sampled_from(["1", "-1", "0", "nan", "inf", "1e400", "true", "tru", '"laminar"', "laminar", '"', "'x'",
                     "[0.1, 0.2]", "[1,", "[]", "{a = 1}", "", "0x10", "1_000", "\"\"", "[\"a\", 1]", "2026-01-01"]),
    st.text(max_size=12),
)
set_string = st.one_of(st.builds(lambda k, v: f"{k}={v}", set_key, set_value), st.text(max_size=16))


@st.composite
def scene_case(draw) -> tuple[str, dict, str | None, list[str]]:
    name, d = draw(mutated_scene())
    text = None
    if draw(st.integers(0, 9)) == 0:  # broken TOML: cut the file or splice text into it
        full = tomli_w.dumps(d)
        cut = draw(st.integers(0, len(full)))
        text = full[:cut] + draw(st.sampled_from(["", "=", "[", "[[", "\"", "x = ", "\x00", "]]]", "é"])) + (
            full[cut:] if draw(st.booleans()) else "")
    sets = draw(st.lists(set_string, max_size=2))
    return name, d, text, sets


# --------------------------------------------------------------------------------------------------- tests
@pytest.fixture(scope="module")
def workdir():
    """A scratch folder with the odd files command lines point at (module scope: hypothesis runs many examples
    in one test function, and writes from `cases copy` land here, not in the checkout)."""
    old = os.getcwd()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        (root / "empty.toml").write_text("")
        (root / "notes.txt").write_text("not a scene\n")
        (root / "binary.toml").write_bytes(b"\xff\xfe\x00\x01")
        (root / "notdir").write_text("a file where a folder is expected\n")
        (root / "rundir").mkdir()
        (root / "rundir" / "gauges.nc").write_text("not netCDF\n")
        (root / "rundir" / "run.json").write_text("{not json")
        (root / "rundir" / "particles").mkdir()
        (root / "rundir" / "particles" / "snap_000000.h5").write_text("not HDF5\n")
        (root / "emptydir").mkdir()
        (root / "sweep.toml").write_text("[sweep]\nbase = 'dambreak2d'\ncombine = 'cube'\n")
        os.chdir(root)
        try:
            yield root
        finally:
            os.chdir(old)


def _check_scene(workdir: Path, case) -> None:
    name, d, text, sets = case
    path = workdir / "mutated.toml"
    path.write_text(text if text is not None else tomli_w.dumps(d))
    argv = ["check", str(path)] + [x for s in sets for x in ("--set", s)]
    _assert_clean(argv, *_call(argv))


FILES = ["empty.toml", "notes.txt", "binary.toml", "notdir", "notdir/x.toml", "rundir", "emptydir", "sweep.toml",
         "missing.toml", "missing", "rundir/particles/snap_000000.h5", "."]
token = st.one_of(
    st.sampled_from(["cases", "check", "plot", "sweep", "collect", "list", "show", "copy", "--set", "--out",
                     "--device", "--end-time", "--resume", "--no-progress", "--snapshot", "--param", "--x",
                     "--x-step", "--time-axis", "--dry-run", "--executor", "--parallel", "-1", "0", "nan", "tpu",
                     "cuda:x", "cuda:99", "slurm", "--", "-", "--bogus", "-x", "--set=scene.dx=0"]),
    st.sampled_from(SMALL + ["nosuchcase"]),
    st.sampled_from(FILES),
    set_string,
    st.text(max_size=10),
)


@st.composite
def argv_case(draw) -> list[str]:
    first = draw(st.sampled_from(["cases", "check", "plot", "sweep", "collect", "run", "--version", "--help", "-h",
                                  "", "nonsense", "--set"]))
    argv = [first] + draw(st.lists(token, max_size=6))
    if first == "run":
        # a valid command line would simulate: the last --device wins, and tpu is refused before any step
        argv += ["--device", "tpu"]
    if first == "sweep":
        # a valid sweep would run its members: only bad sweep files here
        argv = [a if not a.endswith(".toml") or a == "sweep.toml" else "sweep.toml" for a in argv]
        argv = [a for a in argv if a not in SMALL]
    return argv


def _check_argv(argv: list[str]) -> None:
    _assert_clean(argv, *_call(argv))


def _fuzz(n: int):
    return settings(max_examples=n, deadline=None, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                           HealthCheck.filter_too_much])


@_fuzz(N_SCENES)
@given(case=scene_case())
def test_mutated_scenes_never_traceback(workdir, case):
    _check_scene(workdir, case)


@_fuzz(N_ARGV)
@given(argv=argv_case())
def test_random_command_lines_never_traceback(workdir, argv):
    _check_argv(argv)


@pytest.mark.fuzz
@_fuzz(N_SCENES * LONG)
@given(case=scene_case())
def test_mutated_scenes_never_traceback_long(workdir, case):
    _check_scene(workdir, case)


@pytest.mark.fuzz
@_fuzz(N_ARGV * LONG)
@given(argv=argv_case())
def test_random_command_lines_never_traceback_long(workdir, argv):
    _check_argv(argv)


def test_every_builtin_scene_checks_clean(workdir):
    """The unmutated bases are valid (else the mutations above would test only the first error)."""
    for name in CASES:
        path = workdir / f"{name}.base.toml"
        path.write_text(tomli_w.dumps(BASES[name]))
        rc, out, err = _call(["check", str(path)])
        assert rc == 0 and out.rstrip().endswith("valid") and err == "", (name, err)

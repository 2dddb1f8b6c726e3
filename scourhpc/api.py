"""The Python API: load a scene, change it, run it (in this process or under mpiexec), read what it wrote. The
`scourhpc run` command is a thin layer over these functions.

    from scourhpc import api

    scene = api.load("dambreak2d", {"scene.dx": 0.02}, end_time=0.05)   # a built-in name or a TOML path
    scene = api.change(scene, {"output.gauge_interval": 0.005})          # --set style, validated again
    run = api.run(scene, "runs/notebook", device="cpu", overwrite=True)  # ranks=2: under mpiexec
    run.status, run.dir                    # "completed", Path("runs/notebook")
    run.gauges().water_level               # gauges.nc as an xarray Dataset
    run.snapshot()["position"]             # the last particle snapshot (numpy arrays, attributes too)
"""

from __future__ import annotations

import copy
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

from scourhpc import __version__
from scourhpc.device import EXIT_FAIL, EXIT_INPUT, exit_code, pick_device
from scourhpc.lifecycle import prepare_out, resolved_raw
from scourhpc.restart import plan_run, start_solver
from scourhpc.scene import Scene, SceneError, apply_overrides, load_scene, load_scene_dict, validate

Sets = Mapping[str, object] | Iterable[str]


def _set_strings(sets: Sets | None) -> list[str]:
    """{"a.b": 1} or ["a.b=1"] -> ["a.b=1"] (values as TOML literals, which is what --set parses)."""
    if not sets:
        return []
    if isinstance(sets, Mapping):
        return [f"{k}={_toml_literal(v)}" for k, v in sets.items()]
    return [str(s) for s in sets]


def _toml_literal(v: object) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        return repr(v)
    if isinstance(v, str | list | tuple):  # JSON strings and arrays read as TOML
        return json.dumps(list(v) if isinstance(v, tuple) else v)
    raise TypeError(f"{v!r}: give a number, bool, string or list (or a 'key=value' string)")


def load(scene: str | Path, sets: Sets | None = None, end_time: float | None = None) -> Scene:
    """A built-in scene (`scourhpc cases`) or a TOML file, with --set style overrides and, like --end-time, a new
    end time (a longer run may ask for profiles up to it; a shorter one skips those it does not reach)."""
    name = str(scene)
    sets = _set_strings(sets)
    if end_time is not None:
        if not end_time > 0:
            raise SceneError(f"--end-time {end_time}: must be > 0")
        own = apply_overrides(load_scene_dict(name), sets).get("scene", {}).get("end_time")
        if not isinstance(own, int | float) or end_time > own:
            sets.append(f"scene.end_time={end_time!r}")
    s = load_scene(name, sets)
    if end_time is not None:
        s.end_time = end_time
    return s


def change(scene: Scene, sets: Sets) -> Scene:
    """A new Scene: `scene` with --set style overrides, validated again (SceneError names a bad key or value)."""
    return validate(apply_overrides(copy.deepcopy(resolved_raw(scene)), _set_strings(sets)))


@dataclass
class Run:
    """A finished run: its directory, run.json, and the exit code the CLI would give."""

    dir: Path
    info: dict
    exit_code: int

    @property
    def status(self) -> str:
        return self.info["status"]

    def gauges(self):
        """gauges.nc as an xarray Dataset (loaded, the file closed)."""
        return _dataset(self.dir / "gauges.nc")

    def profiles(self):
        """profiles.nc as an xarray Dataset, or None for a scene without profile times."""
        p = self.dir / "profiles.nc"
        return _dataset(p) if p.exists() else None

    def bed_map(self):
        """bed.nc (output.bed_map) as an xarray Dataset, or None for a scene without the bed map."""
        p = self.dir / "bed.nc"
        return _dataset(p) if p.exists() else None

    def snapshots(self) -> list[Path]:
        return sorted((self.dir / "particles").glob("snap_*.h5"))

    def snapshot(self, k: int = -1) -> dict:
        """Snapshot k (default the last): its datasets (position, velocity, ...) and attributes (time, step, ...)."""
        from scourhpc.io import read_snapshot

        fields, attrs = read_snapshot(self.snapshots()[k])
        return {**attrs, **fields}


def _dataset(path: Path):
    import xarray as xr

    with xr.open_dataset(path) as ds:
        return ds.load()


def execute(scene: Scene, out: Path, device: str, resume: dict | None, meta: dict | None = None,
            progress: bool = False, announce: bool = True) -> dict:
    """Run `scene` in this process into the prepared directory `out`; returns run.json's content."""
    from scourhpc.solver import Solver

    solver = Solver(scene, device, particles=resume["particles"] if resume else None)
    resume = start_solver(solver, resume)
    if announce:
        print(f"scourhpc {__version__}: {scene.name} on {device}, {solver.state.n} particles -> {out}",
              file=sys.stderr)
    return solver.run(out, progress=progress, meta=meta, resume=resume)


def run(scene: Scene | str | Path, out: str | Path | None = None, *, device: str = "auto", ranks: int = 1,
        resume: str | Path | None = None, overwrite: bool = False, progress: bool = False,
        mpiexec: str | None = None) -> Run:
    """Run a scene (a Scene, or a name / path for load()) into `out` (default runs/<scene>-<timestamp>; with
    `resume` and no `out`, the resumed run directory itself). ranks > 1 launches `mpiexec -n ranks` on the
    resolved scene and waits. Bad input raises SceneError; a failed run raises RuntimeError; an unstable or
    interrupted run returns with its status."""
    if not isinstance(scene, Scene):
        scene = load(scene)
    if ranks > 1:
        return _run_mpi(scene, out, device, ranks, resume, overwrite, progress, mpiexec)
    dev = pick_device(device)
    dest, res = plan_run(scene, resume, out)
    prepare_out(dest, scene, None, res, overwrite)
    info = execute(scene, dest, dev, res, progress=progress, announce=False)
    return Run(dest, info, exit_code(info))


def _run_mpi(scene: Scene, out, device: str, ranks: int, resume, overwrite: bool, progress: bool,
             mpiexec: str | None) -> Run:
    """`mpiexec -n ranks python -m scourhpc run` on the scene's resolved TOML (so attribute edits that scene.raw
    does not hold are refused: make them with change())."""
    import tomli_w

    raw = resolved_raw(scene)
    if not _holds_every_edit(scene):
        raise ValueError("ranks > 1: the scene has attribute edits that its TOML (scene.raw) does not hold, and "
                         "the ranks read the TOML; make them with api.change(scene, {...}) instead")
    launcher = mpiexec or os.environ.get("SCOURHPC_MPIEXEC") or _default_mpiexec()
    dest = Path(out) if out else (Path(resume) if resume and Path(resume).is_dir()
                                  else Path(f"runs/{scene.name}-{time.strftime('%Y%m%d-%H%M%S')}"))
    with tempfile.TemporaryDirectory(prefix="scourhpc-") as tmp:
        path = Path(tmp) / f"{scene.name}.toml"
        path.write_text(tomli_w.dumps(raw), encoding="utf-8")
        cmd = [launcher, "-n", str(ranks), sys.executable, "-m", "scourhpc", "run", str(path), "--out", str(dest),
               "--device", device, *(["--resume", str(resume)] if resume else []),
               *(["--overwrite"] if overwrite else []), *([] if progress else ["--no-progress"])]
        root = str(Path(__file__).resolve().parents[1])
        env = dict(os.environ, PYTHONPATH=root + os.pathsep + os.environ.get("PYTHONPATH", ""))
        r = subprocess.run(cmd, env=env, stdout=None if progress else subprocess.PIPE, stderr=subprocess.PIPE,
                           text=True)
    err = (r.stderr or "").strip()
    if r.returncode == EXIT_INPUT:
        raise SceneError(err.splitlines()[-1].removeprefix("scourhpc: error: ") if err else "bad input")
    info_path = dest / "run.json"
    if r.returncode == EXIT_FAIL or not info_path.is_file():
        raise RuntimeError(f"{' '.join(cmd)} failed (exit {r.returncode}): {err[-2000:]}")
    info = json.loads(info_path.read_text())
    return Run(dest, info, r.returncode)


def _holds_every_edit(scene: Scene) -> bool:
    """Whether scene.raw (with the end time, which runs set apart) validates to this very scene."""
    raw = copy.deepcopy(scene.raw)
    raw.setdefault("scene", {})["end_time"] = scene.end_time
    again = validate(raw)
    again.raw = scene.raw  # compare what the scene holds, not where it came from
    return again == scene


def _default_mpiexec() -> str:
    cand = Path(sys.executable).parent / "mpiexec"
    return str(cand) if cand.exists() else (shutil.which("mpiexec") or "mpiexec")

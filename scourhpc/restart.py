"""Resume from a particle snapshot (the last good state an unstable or interrupted run leaves behind)."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from scourhpc.build import Particles
from scourhpc.io import latest_snapshot, read_snapshot
from scourhpc.scene import Scene, SceneError


def particles_from_snapshot(path: str | Path, scene: Scene) -> tuple[Particles, float, int]:
    """(particles, time, step) from a snapshot file or the newest snapshot of a run directory."""
    p = Path(path)
    if p.is_dir():
        snap = latest_snapshot(p)
        if snap is None:
            raise SceneError(f"--resume {path}: no particles/snap_*.h5 in that run directory")
        p = Path(snap)
    if not p.is_file():
        raise SceneError(f"--resume {path}: no such snapshot file")
    try:
        fields, attrs = read_snapshot(p)
    except OSError as e:  # h5py: not HDF5, truncated, unreadable
        raise SceneError(f"--resume {path}: not a readable snapshot ({e}); give a particles/snap_*.h5 file or a "
                         "run directory") from None
    missing = [k for k in ("position", "velocity", "density", "phase", "id") if k not in fields]
    if missing or "time" not in attrs or "phase_names" not in attrs:
        raise SceneError(f"--resume {path}: an HDF5 file but not a scourhpc snapshot (missing "
                         f"{', '.join(missing) or 'time/phase_names'}); give a particles/snap_*.h5 file")
    if fields["position"].shape[1] != scene.dim:
        raise SceneError(f"--resume {path}: the snapshot is {fields['position'].shape[1]}-D, the scene {scene.dim}-D")
    # particle masses, h and the wall layers follow dx: a snapshot continues only the resolution it was written at
    for key, want in (("dx", scene.dx), ("h", scene.h)):
        got = attrs.get(key)
        if got is not None and not np.isclose(float(got), want, rtol=1e-9, atol=0.0):
            fix = f"--set scene.dx={float(got):g}" if key == "dx" else "the snapshot's scene.h_over_dx"
            raise SceneError(f"--resume {path}: the snapshot was written at {key} = {float(got):g} m, the scene has "
                             f"{key} = {want:g} m; resume with {fix}, or start a new run without --resume")
    names = [str(n) for n in attrs["phase_names"]]
    phase = fields["phase"].astype(np.int32)
    # map snapshot phase ids onto this scene's table (walls are always last)
    expected = [ph.name for ph in scene.phases] + ["wall"]
    if names != expected:
        raise SceneError(f"--resume {path}: snapshot phases {names} differ from the scene's {expected}")
    parts = Particles(position=fields["position"].astype(np.float64), velocity=fields["velocity"].astype(np.float64),
                      density=fields["density"].astype(np.float64), phase=phase,
                      id=fields["id"].astype(np.int32), mirror=fields.get("wall_mirror"),
                      yielded=fields["yielded"].astype(np.float64) if "yielded" in fields else None,
                      anchor=fields.get("plug_anchor"), pressure=fields.get("pressure"),
                      velocity_half=fields.get("velocity_half"), density_half=fields.get("density_half"))
    return parts, float(attrs["time"]), int(attrs["step"])


def resume_source(spec: str) -> tuple[Path, Path | None]:
    """(snapshot file, run directory holding it or None) of --resume SPEC (a run directory or a snapshot)."""
    p = Path(spec)
    if p.is_dir():
        snap = latest_snapshot(p)
        if snap is None:
            raise SceneError(f"--resume {spec}: no particles/snap_*.h5 in that run directory")
        return Path(snap), p
    if not p.is_file():
        raise SceneError(f"--resume {spec}: no such snapshot file or run directory")
    return p, (p.parent.parent if p.parent.name == "particles" else None)


def plan_run(scene: Scene, resume_spec: str | Path | None, out: str | Path | None) -> tuple[Path, dict | None]:
    """Where the run writes and what it resumes: (out, resume) with resume = {"snapshot", "time", "step",
    "in_place", "particles"}. A resume without `out` continues in the run directory itself; without either, the
    run writes runs/<scene>-<timestamp>. Bad input: SceneError."""
    resume = None
    src_dir = None
    if resume_spec:
        snap, src_dir = resume_source(str(resume_spec))
        particles, t0, step0 = particles_from_snapshot(snap, scene)
        if not scene.end_time > t0 * (1 + 1e-12):
            raise SceneError(f"--resume {resume_spec}: the snapshot is at t = {t0:.6g} s, the run ends at "
                             f"{scene.end_time:.6g} s; give --end-time after {t0:.6g} s to continue it")
        resume = {"snapshot": str(snap.resolve()), "time": t0, "step": step0, "particles": particles}
    if out:
        dest = Path(out)
    elif src_dir is not None:
        dest = src_dir
    else:
        dest = Path(f"runs/{scene.name}-{time.strftime('%Y%m%d-%H%M%S')}")
    if resume is not None:
        resume["in_place"] = src_dir is not None and dest.resolve() == src_dir.resolve()
    return dest, resume


def start_solver(solver, resume: dict | None) -> dict | None:
    """Put a resumed run's clock on `solver` (steps count on across a resume); returns the resume entry the
    driver records (without the particles, which the solver has loaded)."""
    if not resume:
        return None
    solver.time, solver.step_count = resume["time"], resume["step"]
    return {k: v for k, v in resume.items() if k != "particles"}

"""`scourhpc` command line (also `python -m scourhpc`).

Exit codes: 0 ok, 1 failure, 2 bad input, 3 unstable, 4 interrupted by a stop signal (SIGTERM, SIGUSR1, SIGINT)
with a snapshot written and run.json `interrupted`: resumable with `scourhpc run SCENE --resume RUN`; 130 a Ctrl-C
before a run started (nothing written).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

from scourhpc import __version__
from scourhpc.scene import SceneError, apply_overrides, case_names, case_text, load_scene, load_scene_dict

EXIT_OK, EXIT_FAIL, EXIT_INPUT, EXIT_UNSTABLE, EXIT_INTERRUPTED = 0, 1, 2, 3, 4
EXIT_SIGINT = 130  # 128 + SIGINT, what shells report for a Ctrl-C
MPI_ENV = ("OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_RANK", "MPI_LOCALNRANKS", "SLURM_STEP_NUM_TASKS")


def one_line(msg: str) -> str:
    """The message with control characters escaped: a `--set $'\\r'` must not split the one error line."""
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in msg)


def _die(msg: str, code: int = EXIT_INPUT) -> int:
    print(f"scourhpc: error: {one_line(msg)}", file=sys.stderr)
    return code


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # exit 2 like argparse, but one line (no usage block): batch logs stay greppable
        raise SystemExit(_die(f"{message}; see `{self.prog} --help`"))


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="scourhpc", description="Two-phase liquid-sediment SPH on GPUs (Fourtakas & Rogers 2016)")
    p.add_argument("--version", action="version", version=f"scourhpc {__version__}")
    sub = p.add_subparsers(dest="cmd", required=True, parser_class=_Parser)
    c = sub.add_parser("cases", help="list, show or copy the built-in scenes")
    c.add_argument("action", nargs="?", choices=("list", "show", "copy"), default="list")
    c.add_argument("name", nargs="?")
    c.add_argument("path", nargs="?")
    k = sub.add_parser("check", help="validate a scene and print what a run would do")
    k.add_argument("scene")
    k.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    r = sub.add_parser("run", help="run a scene")
    r.add_argument("scene")
    r.add_argument("--out", help="run directory (default runs/<scene>-<timestamp>)")
    r.add_argument("--device", default="auto", help="auto | cpu | cuda | cuda:N")
    r.add_argument("--end-time", type=float)
    r.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    r.add_argument("--resume", metavar="RUN", help="continue from a run directory's last snapshot (in that directory, "
                   "unless --out says otherwise) or from a snapshot file (.h5)")
    r.add_argument("--overwrite", action="store_true", help="replace the outputs of an earlier run in --out")
    r.add_argument("--no-progress", action="store_true")
    pl = sub.add_parser("plot", help="write PNGs of a run directory (gauges, probes, profiles, particles)")
    pl.add_argument("run", help="run directory")
    pl.add_argument("--out", help="folder for the PNGs (default RUN/plots)")
    pl.add_argument("--snapshot", type=int, default=-1, metavar="K",
                    help="particle snapshot index, negative counts from the last (default -1, the last)")
    for name in ("sweep", "collect"):
        s = sub.add_parser(name, help=f"{name} parameter sweeps (see workflows/README.md)", add_help=False)
        s.add_argument("rest", nargs=argparse.REMAINDER)
    return p


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    try:
        return _main(argv)
    except BrokenPipeError:  # `scourhpc cases | head -1`: the reader left; nothing is wrong with us
        _stdout_to_devnull()
        return EXIT_OK
    except KeyboardInterrupt:  # Ctrl-C before or between runs (an interrupted run handles its own)
        return _die("interrupted", EXIT_SIGINT)


def _stdout_to_devnull() -> None:
    # the interpreter flushes stdout again at exit; point it at /dev/null so that flush cannot fail too
    try:
        fd = os.open(os.devnull, os.O_WRONLY)
        os.dup2(fd, sys.stdout.fileno())
        os.close(fd)
    except (OSError, ValueError):  # stdout replaced by an object without a descriptor (tests)
        pass


def _main(argv: list[str]) -> int:
    if argv and argv[0] in ("sweep", "collect"):
        from scourhpc.sweep import cli as sweep_cli

        return (sweep_cli.sweep_main if argv[0] == "sweep" else sweep_cli.collect_main)(argv[1:])
    try:
        args = _parser().parse_args(argv)
    except SystemExit as e:
        return int(e.code or 0)
    args.argv = list(argv)
    try:
        if args.cmd == "cases":
            return cmd_cases(args)
        if args.cmd == "check":
            return cmd_check(args)
        if args.cmd == "run":
            return cmd_run(args)
        if args.cmd == "plot":
            return cmd_plot(args)
    except SceneError as e:
        if _under_mpi() and _mpi_rank() > 0:  # every rank reads the same bad input: rank 0 says it, once
            return EXIT_INPUT
        return _die(str(e))
    return EXIT_FAIL


def cmd_cases(args) -> int:
    if args.action == "list":
        for n in case_names():
            d = load_scene_dict(n).get("scene", {})
            print(f"{n:24s} {d.get('description', '')}")
        return EXIT_OK
    if not args.name:
        return _die(f"cases {args.action}: give a scene name ({', '.join(case_names())})")
    text = case_text(args.name)
    if args.action == "show":
        print(text, end="")
        return EXIT_OK
    dest = Path(args.path or f"{args.name}.toml")
    if dest.is_dir():
        dest = dest / f"{args.name}.toml"
    if dest.exists():
        return _die(f"cases copy: {dest} exists; choose another path or remove it")
    try:
        dest.write_text(text)
    except OSError as e:
        return _die(f"cases copy: cannot write {dest} ({e.strerror or e}); choose a writable path")
    print(f"wrote {dest}")
    return EXIT_OK


def summary(scene) -> list[str]:
    """What `check` prints: particles, resolution, sound speeds, time step, effects, memory."""
    from scourhpc.build import build_particles
    from scourhpc.phases import build_table
    from scourhpc.plan import resolve

    table = build_table(scene)
    parts = build_particles(scene, table)
    plan, effects = resolve(scene)
    lines = [f"scene        {scene.name} ({scene.dim}-D): {scene.description}"]
    counts = {name: int((parts.phase == k).sum()) for k, name in enumerate(table.names)}
    lines.append("particles    " + ", ".join(f"{k} {v}" for k, v in counts.items()) + f"  (total {parts.n})")
    lines.append(f"resolution   dx = {scene.dx:g} m, h = {scene.h:g} m (h/dx = {scene.h_over_dx:g}), "
                 f"support 2h = {2 * scene.h:g} m")
    lines.append("sound speed  " + ", ".join(f"{n} c0 = {c:.4g} m/s" for n, c in zip(table.names, table.c0)))
    g = math.sqrt(sum(x * x for x in scene.gravity))
    lim = {"force": scene.courant * math.sqrt(scene.h / g) if g > 0 else math.inf,
           "sound": scene.courant * scene.h / float(table.c0.max())}
    nu = table.viscous_bound()[table.kind < 2].max() if plan.laminar else 0.0
    if nu > 0:
        lim["viscous"] = scene.viscous_number * scene.h**2 / nu
    crit = min(lim, key=lim.get)
    lines.append(f"time step    ~{lim[crit]:.3g} s, limited by the {crit} criterion (eq. 3.9); "
                 f"~{math.ceil(scene.end_time / lim[crit])} steps to t = {scene.end_time:g} s")
    lines.append("effects")
    for e in effects:
        lines.append(f"  {e.name:22s} {e.reason}")
    if scene.wall_probes:  # recorders, not effects: sampled on the device at their own rates (wallprobes.py)
        rates = sorted({w.interval for w in scene.wall_probes})
        lines.append(f"wall probes  {len(scene.wall_probes)} ({', '.join(w.name for w in scene.wall_probes)}), every "
                     f"{', '.join(f'{r:g}' for r in rates)} s: {math.ceil(scene.end_time / rates[0])} samples")
    bpp = 24 + 16 + 16 + 4 + 4  # posd, pos, vel, phase, id
    bpp = 2 * bpp + 24 + 16 + 12 + 4 + 16  # double buffers, step-start copy, rates, sort keys
    if plan.laminar:
        bpp += 24
    mem = bpp * parts.n
    from scourhpc.model import make_grid

    _, shape, _ = make_grid(scene)
    mem += 4 * int(shape[0] * shape[1] * shape[2])
    lines.append(f"memory       ~{mem / 2**20:.1f} MiB on the device ({bpp} B/particle + cell table "
                 f"{shape[0]}x{shape[1]}x{shape[2]})")
    return lines


def cmd_check(args) -> int:
    scene = load_scene(args.scene, args.set)
    print("\n".join(summary(scene)))
    print("valid")
    return EXIT_OK


def init_warp(cpu_only: bool) -> None:
    """wp.init(); with cpu_only, without the native "could not find the CUDA driver" warning.

    Warp always probes CUDA at init and its C library prints that warning itself (no setting turns it off), so for
    a run that asked for the CPU the native stderr is muted while Warp starts. Errors still raise in Python.
    """
    import warp as wp

    if not cpu_only:
        wp.init()
        return
    sys.stderr.flush()
    try:
        saved = os.dup(2)
    except OSError:  # no descriptor 2 to mute
        wp.init()
        return
    null = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(null, 2)
        wp.init()
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(null)


def pick_device(spec: str, local_rank: int = 0) -> str:
    import warp as wp

    init_warp(cpu_only=spec == "cpu")
    n = wp.get_cuda_device_count()
    if spec == "auto":
        return f"cuda:{local_rank % n}" if n else "cpu"
    if spec == "cpu":
        return "cpu"
    if spec.startswith("cuda"):
        if n == 0:
            raise SceneError(f"--device {spec}: no CUDA device here; use --device cpu or auto")
        if spec == "cuda":
            return f"cuda:{local_rank % n}"
        try:
            k = int(spec.split(":", 1)[1])
        except ValueError:
            raise SceneError(f"--device {spec}: expected cuda:N with N an integer") from None
        if not 0 <= k < n:
            raise SceneError(f"--device {spec}: only {n} CUDA device(s) here (cuda:0..cuda:{n - 1})")
        return spec
    raise SceneError(f"--device {spec}: use auto, cpu, cuda or cuda:N")


def _under_mpi() -> bool:
    return any(os.environ.get(k) for k in MPI_ENV)


def _mpi_rank() -> int:
    """This process's rank from the launcher's environment (0 outside MPI)."""
    for k in ("PMI_RANK", "OMPI_COMM_WORLD_RANK", "PMIX_RANK", "SLURM_PROCID"):
        v = os.environ.get(k, "")
        if v.isdigit():
            return int(v)
    return 0


def _resume_source(spec: str) -> tuple[Path, Path | None]:
    """(snapshot file, run directory holding it or None) of --resume SPEC (a run directory or a snapshot)."""
    from scourhpc.io import latest_snapshot

    p = Path(spec)
    if p.is_dir():
        snap = latest_snapshot(p)
        if snap is None:
            raise SceneError(f"--resume {spec}: no particles/snap_*.h5 in that run directory")
        return Path(snap), p
    if not p.is_file():
        raise SceneError(f"--resume {spec}: no such snapshot file or run directory")
    return p, (p.parent.parent if p.parent.name == "particles" else None)


def _resolved_raw(scene) -> dict:
    """The scene as it runs (end time included; profile times past it dropped: the run skips them)."""
    import copy

    raw = copy.deepcopy(scene.raw)
    raw.setdefault("scene", {})["end_time"] = scene.end_time
    out = raw.get("output")
    if isinstance(out, dict) and isinstance(out.get("profile_times"), list):
        out["profile_times"] = [t for t in out["profile_times"] if t <= scene.end_time * (1 + 1e-12)]
    return raw


def plan_run(args, scene) -> tuple[Path, dict | None]:
    """Where the run writes and what it resumes: (out, resume) with resume = {"snapshot", "time", "step",
    "in_place", "particles"}. `--resume RUN` without --out continues in RUN itself. Bad input: SceneError."""
    resume = None
    src_dir = None
    if args.resume:
        from scourhpc.restart import particles_from_snapshot

        snap, src_dir = _resume_source(args.resume)
        particles, t0, step0 = particles_from_snapshot(snap, scene)
        if not scene.end_time > t0 * (1 + 1e-12):
            raise SceneError(f"--resume {args.resume}: the snapshot is at t = {t0:.6g} s, the run ends at "
                             f"{scene.end_time:.6g} s; give --end-time after {t0:.6g} s to continue it")
        resume = {"snapshot": str(snap.resolve()), "time": t0, "step": step0, "particles": particles}
    if args.out:
        out = Path(args.out)
    elif src_dir is not None:
        out = src_dir
    else:
        out = Path(f"runs/{scene.name}-{time.strftime('%Y%m%d-%H%M%S')}")
    if resume is not None:
        resume["in_place"] = src_dir is not None and out.resolve() == src_dir.resolve()
    return out, resume


def prepare_out(args, scene, out: Path, resume: dict | None) -> None:
    from scourhpc.lifecycle import prepare_run_dir

    scene_file = Path(args.scene) if Path(args.scene).is_file() else None
    prepare_run_dir(out, _resolved_raw(scene), scene_file, overwrite=args.overwrite,
                    in_place=bool(resume and resume["in_place"]))


def cmd_run(args) -> int:
    import warp as wp

    from scourhpc.lifecycle import console_log, provenance

    wp.config.quiet = True
    wp.config.log_level = wp.LOG_WARNING  # no per-module load lines in users' logs
    meta = provenance(getattr(args, "argv", sys.argv[1:]))
    sets = list(args.set or [])
    if args.end_time is not None:
        if not args.end_time > 0:
            return _die(f"--end-time {args.end_time}: must be > 0")
        # A longer run may ask for profiles up to its new end; a shorter one skips those it does not reach.
        own = apply_overrides(load_scene_dict(args.scene), sets).get("scene", {}).get("end_time")
        if not isinstance(own, int | float) or args.end_time > own:
            sets.append(f"scene.end_time={args.end_time!r}")
    scene = load_scene(args.scene, sets)
    if args.end_time is not None:
        scene.end_time = args.end_time
    if args.device == "cpu":
        init_warp(cpu_only=True)  # before the MPI path initialises Warp its own way
    try:
        out, resume = plan_run(args, scene)
    except SceneError:
        if _mpi_rank() > 0:  # every rank finds the same bad input; rank 0 says it, once
            return EXIT_INPUT
        raise
    if _under_mpi():
        from scourhpc.parallel.run import run_parallel

        return run_parallel(scene, args, out, resume=resume, meta=meta)
    device = pick_device(args.device)  # bad input is refused before the run directory is touched
    prepare_out(args, scene, out, resume)
    from scourhpc import watch

    watch.start(out)  # marks run.json failed should this process be killed outright (SIGKILL, OOM)
    with console_log(out / "run.log"):
        return _run_serial(args, scene, out, resume, meta, device)


def _run_serial(args, scene, out: Path, resume: dict | None, meta: dict, device: str) -> int:
    from scourhpc.lifecycle import EXIT_INTERRUPTED
    from scourhpc.solver import Solver

    solver = Solver(scene, device, particles=resume["particles"] if resume else None)
    if resume:
        solver.time, solver.step_count = resume["time"], resume["step"]  # steps count on across a resume
        resume = {k: v for k, v in resume.items() if k != "particles"}
    print(f"scourhpc {__version__}: {scene.name} on {device}, {solver.state.n} particles -> {out}", file=sys.stderr)
    try:
        info = solver.run(out, progress=not args.no_progress, meta=meta, resume=resume)
    except KeyboardInterrupt:
        return _die("interrupted at once (second Ctrl-C); run.json says failed, the last snapshot is kept", EXIT_FAIL)
    except OSError as e:  # a snapshot or output that could not be written: the message names the file
        return _die(f"{e} (run.json marked failed; earlier outputs are intact)", EXIT_FAIL)
    except Exception as e:  # unexpected: keep the one-line message, the run.json already says failed
        return _die(f"{type(e).__name__}: {e} (run.json marked failed)", EXIT_FAIL)
    return report(info, out, args, EXIT_INTERRUPTED)


def report(info: dict, out: Path, args, exit_interrupted: int, ranks: str = "") -> int:
    """The closing lines of a run and its exit code (serial and MPI rank 0)."""
    if info["status"] == "unstable":
        d = info.get("diagnostic", {})
        print(f"scourhpc: unstable at step {d.get('step')} t = {d.get('time')}: {d.get('message')}", file=sys.stderr)
        for w in d.get("worst", [])[:5]:
            print(f"  particle {w}", file=sys.stderr)
        print(f"outputs in {out} (last good state in particles/)", file=sys.stderr)
        return EXIT_UNSTABLE
    if info["status"] == "interrupted":
        i = info["interrupted"]
        print(f"scourhpc: interrupted by {i['signal']} at step {i['step']}, t = {i['simulated_time']:.6g} s: "
              f"snapshot {i['snapshot']}; continue with: scourhpc run {out / 'scene.toml'} --resume {out}",
              file=sys.stderr)
        return exit_interrupted
    # the progress bar's last line already says "completed: ..."; this one says where the outputs are
    line = (f"outputs in {out}/ (gauges.nc, particles/, run.json): {info['steps']} steps, "
            f"t = {info['simulated_time']:.4g} s, wall {info['wall_time']:.1f} s{ranks}")
    print(f"completed: {line}" if args.no_progress else line)
    return EXIT_OK


def cmd_plot(args) -> int:
    from scourhpc.plot import PlotError, plot_run

    try:
        paths = plot_run(Path(args.run), Path(args.out) if args.out else None, snapshot=args.snapshot)
    except PlotError as e:
        return _die(f"plot: {e}")
    for path in paths:
        print(path)
    return EXIT_OK

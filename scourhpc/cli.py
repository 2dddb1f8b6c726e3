"""`scourhpc` command line (also `python -m scourhpc`): argument parsing and messages over the Python API
(api.py); device selection and the exit report are device.py's.

Exit codes: 0 ok, 1 failure, 2 bad input, 3 unstable, 4 interrupted by a stop signal (SIGTERM, SIGUSR1, SIGINT)
with a snapshot written and run.json `interrupted`: resumable with `scourhpc run SCENE --resume RUN`; 130 a Ctrl-C
before a run started (nothing written).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path

from scourhpc import __version__
from scourhpc.device import EXIT_FAIL, EXIT_INPUT, EXIT_OK, EXIT_SIGINT, init_warp, one_line, pick_device, report
from scourhpc.scene import SceneError, case_names, case_text, load_scene, load_scene_dict

MPI_ENV = ("OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_RANK", "MPI_LOCALNRANKS", "SLURM_STEP_NUM_TASKS")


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
    ky = sub.add_parser("keys", help="every scene key: default, units, meaning, sweepable (SCENE_KEYS.md)")
    ky.add_argument("match", nargs="?", help="only keys containing this text, e.g. hbp or output.")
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
        if args.cmd == "keys":
            return cmd_keys(args)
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
    from scourhpc.kernels.neighbours import CellList
    from scourhpc.model import Model, State, device_memory

    init_warp(cpu_only=True)
    model = Model(scene, "cpu")  # kernels are built, not compiled: they compile at their first launch
    table = model.table
    parts = build_particles(scene, table)
    lines = [f"scene        {scene.name} ({scene.dim}-D): {scene.description}"]
    counts = {name: int((parts.phase == k).sum()) for k, name in enumerate(table.names)}
    lines.append("particles    " + ", ".join(f"{k} {v}" for k, v in counts.items()) + f"  (total {parts.n})")
    lines.append(f"resolution   dx = {scene.dx:g} m, h = {scene.h:g} m (h/dx = {scene.h_over_dx:g}), "
                 f"support 2h = {2 * scene.h:g} m")
    lines.append("sound speed  " + ", ".join(f"{n} c0 = {c:.4g} m/s" for n, c in zip(table.names, table.c0)))
    # eq. 3.9 before the flow starts: the force limit from gravity alone, the viscous one from the phases' bound
    g = math.sqrt(sum(x * x for x in scene.gravity))
    lim = model.dt_limits(g)
    crit = min(lim, key=lim.get)
    lines.append(f"time step    ~{lim[crit]:.3g} s, limited by the {crit} criterion (eq. 3.9); "
                 f"~{math.ceil(scene.end_time / lim[crit])} steps to t = {scene.end_time:g} s")
    lines.append("effects")
    for e in model.effects:
        lines.append(f"  {e.name:22s} {e.reason}")
    if scene.wall_probes:  # recorders, not effects: sampled on the device at their own rates (wallprobes.py)
        rates = sorted({w.interval for w in scene.wall_probes})
        lines.append(f"wall probes  {len(scene.wall_probes)} ({', '.join(w.name for w in scene.wall_probes)}), every "
                     f"{', '.join(f'{r:g}' for r in rates)} s: {math.ceil(scene.end_time / rates[0])} samples")
    # the arrays a run allocates (model.device_memory): every State array, the step arena and the cell list
    st = State(model, parts)
    cells = CellList(st.capacity, model.grid_shape, "cpu", arena=st)
    m = device_memory(st, cells)
    bpp, mem = round(m["per_particle"]), m["total"]
    shape = model.grid_shape
    lines.append(f"memory       ~{mem / 2**20:.1f} MiB on the device ({bpp} B/particle + cell table "
                 f"{shape[0]}x{shape[1]}x{shape[2]})")
    n_wall = counts.get("wall", 0)
    lines += resolutions(scene, parts.n - n_wall, n_wall, bpp, cells.starts.capacity, lim)
    return lines


def resolutions(scene, n_fluid: int, n_wall: int, bpp: int, cell_bytes: int, lim: dict[str, float]) -> list[str]:
    """The same scene at 2 dx, dx, dx/2 and dx/4, scaled from the exact counts at dx: fluid and cells as dx^-dim,
    walls (a fixed number of layers) as dx^-(dim-1), the limits of eq. 3.9 as dx (sound), dx^2 (viscous) and
    dx^1/2 (force)."""
    dim = scene.dim
    power = {"sound": 1.0, "viscous": 2.0, "force": 0.5}
    out = ["per resolution (scaled from dx; `--set scene.dx=D` for the exact count)",
           f"  {'dx [m]':>8s} {'particles':>12s} {'memory [GiB]':>13s} {'dt [s]':>10s} {'steps':>10s}"]
    for f in (2.0, 1.0, 0.5, 0.25):
        n = n_fluid * f**-dim + n_wall * f ** -(dim - 1)
        mem = (bpp * n + cell_bytes * f**-dim) / 2**30
        dt = min(v * f ** power.get(k, 1.0) for k, v in lim.items())
        out.append(f"  {scene.dx * f:8.4g} {n:12.4g} {mem:13.3g} {dt:10.3g} {math.ceil(scene.end_time / dt):10d}")
    return out


def cmd_check(args) -> int:
    scene = load_scene(args.scene, args.set)
    print("\n".join(summary(scene)))
    print("valid")
    return EXIT_OK


def _under_mpi() -> bool:
    return any(os.environ.get(k) for k in MPI_ENV)


def _mpi_rank() -> int:
    """This process's rank from the launcher's environment (0 outside MPI)."""
    for k in ("PMI_RANK", "OMPI_COMM_WORLD_RANK", "PMIX_RANK", "SLURM_PROCID"):
        v = os.environ.get(k, "")
        if v.isdigit():
            return int(v)
    return 0


def cmd_run(args) -> int:
    import warp as wp

    from scourhpc import api
    from scourhpc.lifecycle import console_log, prepare_out, provenance
    from scourhpc.restart import plan_run

    wp.config.quiet = True
    wp.config.log_level = wp.LOG_WARNING  # no per-module load lines in users' logs
    meta = provenance(getattr(args, "argv", sys.argv[1:]))
    scene = api.load(args.scene, args.set, end_time=args.end_time)
    if args.device == "cpu":
        init_warp(cpu_only=True)  # before the MPI path initialises Warp its own way
    try:
        out, resume = plan_run(scene, args.resume, args.out)
    except SceneError:
        if _mpi_rank() > 0:  # every rank finds the same bad input; rank 0 says it, once
            return EXIT_INPUT
        raise
    if _under_mpi():
        from scourhpc.parallel.run import run_parallel

        return run_parallel(scene, args, out, resume=resume, meta=meta)
    device = pick_device(args.device)  # bad input is refused before the run directory is touched
    prepare_out(out, scene, args.scene, resume, args.overwrite)
    from scourhpc import watch

    watch.start(out)  # marks run.json failed should this process be killed outright (SIGKILL, OOM)
    with console_log(out / "run.log"):
        try:
            info = api.execute(scene, out, device, resume, meta, progress=not args.no_progress)
        except KeyboardInterrupt:
            return _die("interrupted at once (second Ctrl-C); run.json says failed, the last snapshot is kept",
                        EXIT_FAIL)
        except OSError as e:  # a snapshot or output that could not be written: the message names the file
            return _die(f"{e} (run.json marked failed; earlier outputs are intact)", EXIT_FAIL)
        except Exception as e:  # unexpected: keep the one-line message, the run.json already says failed
            return _die(f"{type(e).__name__}: {e} (run.json marked failed)", EXIT_FAIL)
        return report(info, out, args.no_progress)


def cmd_keys(args) -> int:
    """The scene-key reference generated from the parameter registry (scourhpc/params): all of it, or the table
    rows whose key contains `match`."""
    from scourhpc.params import reference_markdown

    text = reference_markdown()
    if args.match:  # each section's table header and its matching rows
        out: list[str] = []
        section: list[str] = []
        for ln in text.splitlines():
            if ln.startswith("#"):
                section = [ln]
            elif (ln.startswith("| ") and not ln.startswith("| `")) or ln.startswith("|---"):
                section.append(ln)
            elif ln.startswith("| `") and args.match in ln.split("|")[1]:
                if section:
                    out += ([""] if out else []) + section
                    section = []
                out.append(ln)
        if not out:
            return _die(f"keys: no scene key contains '{args.match}'; `scourhpc keys` lists them all")
        text = "\n".join(out)
    print(text)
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

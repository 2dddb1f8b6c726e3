"""`scourhpc sweep` and `scourhpc collect` (also `python -m scourhpc.sweep sweep|collect|status ...`).

Exit codes: 0 all well; 1 some member did not complete (the sweep still ran the others and collected);
2 bad input (one-line message on stderr); 130 interrupted.
"""

from __future__ import annotations

import argparse
import errno
import sys
from pathlib import Path

import numpy as np

from scourhpc.device import one_line
from scourhpc.sweep.spec import SweepError


class _Parser(argparse.ArgumentParser):
    # usage errors exit 2 with one line, like bad sweep files
    def error(self, message: str) -> None:  # type: ignore[override]
        # the callers prefix "scourhpc sweep: " / "scourhpc collect: " themselves
        raise SweepError(f"{message}; see `{self.prog} --help`")


def _sweep_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="scourhpc sweep", description="Run a (m, n, c, dx, ...) sweep of a base scene.")
    p.add_argument("file", help="sweep TOML (see workflows/README.md)")
    p.add_argument("--executor", choices=["local", "slurm", "pbs"], default=None,
                   help="where members run (default: [sweep] executor, else local)")
    p.add_argument("--dry-run", action="store_true",
                   help="print the members, write their scenes and job scripts, run nothing")
    p.add_argument("--out", default=None, help="sweep folder (default: [sweep] out, else runs/sweep-NAME)")
    p.add_argument("--parallel", type=int, default=None, help="local: members run at once (default 1)")
    p.add_argument("--mpiexec", default=None, help="local: MPI launcher for members with ranks > 1")
    p.add_argument("--python", default=None, help="interpreter members run with (default: this one)")
    p.add_argument("--no-collect", action="store_true", help="local: do not collect into sweep.nc at the end")
    p.add_argument("--collect-out", default=None, help="collected netCDF (default: SWEEP_FOLDER/sweep.nc)")
    return p


def _collect_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="scourhpc collect", description="Collect run directories into one netCDF dataset.")
    p.add_argument("rundirs", nargs="+", help="member run directories and/or sweep folders (with sweep.json)")
    p.add_argument("--out", required=True, help="output netCDF file")
    p.add_argument("--param", action="append", default=[], metavar="NAME=KEY",
                   help="for runs not made by `scourhpc sweep`: a parameter dimension read from each run's "
                        "scene (e.g. dx=scene.dx); repeatable")
    p.add_argument("--time-axis", choices=["first", "union"], default="first",
                   help="common time axis: the first completed member's (default) or the union of all")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--x-step", type=float, default=None, help="profiles on a uniform x grid of this step [m]")
    g.add_argument("--x", nargs=3, type=float, default=None, metavar=("START", "STOP", "NUM"),
                   help="profiles on linspace(START, STOP, NUM) [m]")
    return p


def _x_grid(args: argparse.Namespace, paths: list[str]) -> np.ndarray | None:
    if args.x is not None:
        a, b, n = args.x
        if n < 2 or n != int(n):
            raise SweepError("--x: NUM must be an integer >= 2")
        return np.linspace(a, b, int(n))
    if args.x_step is not None:
        if not args.x_step > 0:
            raise SweepError("--x-step must be positive")
        # uniform grid over the union of the members' x ranges
        from scourhpc.sweep.runs import member_dirs

        dirs, _ = member_dirs([Path(p) for p in paths])
        lo, hi = np.inf, -np.inf
        import xarray as xr

        for d in dirs:
            f = d / "profiles.nc"
            if f.exists():
                with xr.open_dataset(f) as ds:
                    if "x" in ds.coords and ds.sizes["x"]:
                        lo, hi = min(lo, float(ds["x"].min())), max(hi, float(ds["x"].max()))
        if not np.isfinite(lo):
            return None
        return lo + args.x_step * np.arange(int(np.floor((hi - lo) / args.x_step + 1e-9)) + 1)
    return None


def collect_main(argv: list[str]) -> int:
    try:
        args = _collect_parser().parse_args(argv)
        from scourhpc.sweep.collect import collect, summary, write_netcdf

        ds = collect(args.rundirs, time_axis=args.time_axis, x=_x_grid(args, args.rundirs), params=args.param)
        path = write_netcdf(ds, args.out)
    except SweepError as e:
        print(f"scourhpc collect: {one_line(str(e))}", file=sys.stderr)
        return 2
    except OSError as e:  # --out in a read-only place, a run directory that cannot be read
        print(f"scourhpc collect: {_os_message(e)}", file=sys.stderr)
        return 2
    print(f"wrote {path}: {summary(ds)}")
    if ds.attrs.get("failed_members"):
        print(f"not completed: {ds.attrs['failed_members']}")
    return 0


def sweep_main(argv: list[str]) -> int:
    try:
        return _sweep(argv)
    except SweepError as e:
        print(f"scourhpc sweep: {one_line(str(e))}", file=sys.stderr)
        return 2
    except OSError as e:  # --out (or --collect-out) in a read-only place, a launcher that is not there
        print(f"scourhpc sweep: {_os_message(e)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("scourhpc sweep: interrupted; completed members are kept, rerun the sweep to continue",
              file=sys.stderr)
        return 130


def _os_message(e: OSError) -> str:
    """One line for a file-system error, with the fix where it is the output folder's."""
    where = f"{e.filename}: " if e.filename else ""
    unwritable = e.errno in (errno.EACCES, errno.EPERM, errno.EROFS, errno.ENOTDIR, errno.EEXIST, errno.EISDIR)
    return f"{where}{e.strerror or e}" + ("; choose a writable --out" if unwritable else "")


def _sweep(argv: list[str]) -> int:
    from scourhpc.sweep import executors
    from scourhpc.sweep.members import expand, load_base, member_scene, prepare
    from scourhpc.sweep.spec import load_sweep

    args = _sweep_parser().parse_args(argv)
    spec = load_sweep(args.file)
    executor = args.executor or spec.executor
    parallel = args.parallel if args.parallel is not None else spec.parallel
    if parallel < 1:
        raise SweepError("--parallel must be >= 1")
    out = Path(args.out) if args.out else spec.default_out()
    members = expand(spec)
    base = load_base(spec)
    prepared = prepare(spec, out, members, base)

    invalid = _validate(base, prepared, member_scene) if args.dry_run else {}
    todo = [p for p in prepared if p.to_run]
    print(f"sweep {spec.name}: {len(prepared)} member(s) of {spec.base} ({spec.combine} over "
          f"{', '.join(spec.dims)}), {len(todo)} to run, folder {out}")
    for p in prepared:
        what = "skip (completed)" if not p.to_run else ("run" if p.state == "pending" else
                                                        f"rerun (was {p.previous})")
        note = f"  INVALID: {invalid[p.member.name]}" if p.member.name in invalid else ""
        print(f"  {p.member.name:<40s} ranks={p.member.ranks} device={p.member.device}  {what}{note}")

    if executor == "local":
        if args.dry_run:
            path = out / "commands.sh"
            from scourhpc.sweep.members import atomic_write

            atomic_write(path, executors.local_script(prepared, args.python, args.mpiexec))
            path.chmod(0o755)
            print(f"dry run: scenes in {out}/*/scene.toml, commands in {path}")
            return 0
        outcomes = executors.run_local(prepared, parallel=parallel, walltime_s=spec.walltime_s,
                                       python=args.python, mpiexec=args.mpiexec)
        rc = 0 if all(o.status == "completed" for o in outcomes) else 1
        if not args.no_collect:
            from scourhpc.sweep.collect import collect, summary, write_netcdf

            nc = Path(args.collect_out) if args.collect_out else out / "sweep.nc"
            ds = collect([out])
            write_netcdf(ds, nc)
            print(f"collected {nc}: {summary(ds)}")
        failed = [o for o in outcomes if o.status != "completed"]
        if failed:
            print(f"{len(failed)} member(s) did not complete: " + ", ".join(f"{o.name} ({o.status})"
                                                                            for o in failed))
        return rc

    scripts = executors.render_batch(spec, prepared, out, executor, python=args.python)
    if not scripts:
        print("all members completed; nothing to submit")
        return 0
    for s in scripts:
        print(f"wrote {s.path} ({len(s.members)} task(s), {s.ranks} rank(s) each, members in "
              f"{s.members_file.name})")
    rc = executors.submit_batch(scripts, executor, dry_run=args.dry_run)
    if not args.dry_run:
        print(f"when the jobs are done: scourhpc collect {out} --out {out / 'sweep.nc'}")
    return rc


def _validate(base: dict, prepared: list, member_scene) -> dict[str, str]:
    """Dry run: check each member scene with scourhpc.scene.validate where that exists."""
    try:
        from scourhpc import scene as scene_mod
    except ImportError:
        return {}
    validate = getattr(scene_mod, "validate", None)
    if validate is None:
        return {}
    bad: dict[str, str] = {}
    for p in prepared:
        try:
            validate(member_scene(base, p.member))
        except Exception as e:  # SceneError; any other failure is as telling for a dry run
            bad[p.member.name] = str(e).splitlines()[0] if str(e) else type(e).__name__
    return bad


def status_main(argv: list[str]) -> int:
    """Exit 0 if every given member folder holds a completed run (used by the job-array templates)."""
    from scourhpc.sweep.members import run_status

    p = _Parser(prog="scourhpc.sweep status")
    p.add_argument("dirs", nargs="+")
    p.add_argument("--quiet", action="store_true")
    try:
        args = p.parse_args(argv)
    except SweepError as e:
        print(f"scourhpc.sweep status: {one_line(str(e))}", file=sys.stderr)
        return 2
    ok = True
    for d in args.dirs:
        st = run_status(Path(d))
        ok &= st == "completed"
        if not args.quiet:
            print(f"{d}: {st}")
    return 0 if ok else 1


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    commands = {"sweep": sweep_main, "collect": collect_main, "status": status_main}
    if not argv or argv[0] not in commands:
        print("usage: python -m scourhpc.sweep {sweep|collect|status} ...", file=sys.stderr)
        return 2
    return commands[argv[0]](argv[1:])

"""Sweep files: parse and validate a `[sweep]` + `[parameters]` TOML into a `SweepSpec`.

Schema (documented with examples in workflows/README.md):

    [sweep]
    name = "hbp_mn"                 # required; used for the output folder and job names
    base = "erodible_dambreak2d"    # built-in scene name or a path (relative to this file)
    combine = "grid"                # "grid" (outer product) or "zip" (element-wise)
    ranks = 1                       # MPI ranks per member
    device = "auto"                 # auto | cpu | cuda | cuda:N
    walltime = "02:00:00"           # per member; [D-]HH:MM:SS, MM:SS or seconds
    end_time = 1.0                  # optional: scene.end_time for every member [s]
    phase = "sediment"              # optional default phase for m, n, c
    out = "runs/sweep-hbp_mn"       # optional output folder (relative to the working directory)
    parallel = 1                    # optional: members run at once by the local executor
    executor = "local"              # optional default executor: local | slurm | pbs

    [set]                           # optional fixed overrides for every member (dotted keys)
    "output.gauge_interval" = 0.01

    [parameters]                    # swept keys: m, n, c, dx, ranks, device or any dotted scene key
    m = { phase = "sediment", values = [5, 10, 20] }
    n = [1.0, 1.2, 1.4]
    dx = { range = [0.004, 0.002], num = 3 }
    "phases.water.viscosity" = { values = [1e-3, 2e-3], name = "nu", units = "Pa s" }

    [jobs]                          # optional batch settings (slurm/pbs)
    python = "python"               # interpreter on the compute nodes (default: this one)
    setup = ["module load cuda"]    # shell lines run before each task
    directives = ["--partition=gpu"]  # extra #SBATCH / #PBS lines (without the prefix)
    launcher = "srun"               # how a task starts its ranks
    max_concurrent = 4              # array throttle (slurm %N; ignored by pbs)
    gpus_per_task = 1               # GPUs per MPI rank (slurm --gpus-per-task, pbs ngpus in select)
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from scourhpc import params as registry
from scourhpc.sweep.errors import SweepError
from scourhpc.sweep.values import expand_values

# Short names for the first-class parameters, from the registry (scourhpc/params: Param.alias):
# name -> (scene key template, units, long name). m, n, c live in a phase table, so their key needs the phase name.
ALIASES: dict[str, tuple[str, str, str]] = {
    a: (p.key.replace("*", "{phase}"), p.units, p.doc) for a, p in registry.aliases().items()}
# Parameters that are not scene keys but how a member is run.
RUN_KEYS: dict[str, tuple[str, str]] = {
    "ranks": ("1", "MPI ranks"),
    "device": ("", "device"),
}

SWEEP_KEYS = {"name", "base", "combine", "ranks", "device", "walltime", "end_time", "phase", "out",
              "parallel", "executor"}
PARAM_KEYS = {"values", "range", "num", "spacing", "start", "stop", "step", "phase", "name", "units",
              "long_name"}
JOBS_KEYS = {"python", "setup", "directives", "launcher", "max_concurrent", "gpus_per_task", "slurm", "pbs"}
DEVICE_RE = re.compile(r"^(auto|cpu|cuda(:\d+)?)$")
# dotted scene keys; an all-digit part indexes an array of tables ("fluid.0.max")
KEY_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_-]*(\.([A-Za-z_][A-Za-z0-9_-]*|\d+))*$")


@dataclass(frozen=True)
class Parameter:
    """One swept quantity: its dimension name in the collected dataset and where it goes."""

    name: str            # dimension name (m, n, c, dx, ranks, device or a sanitized key)
    key: str             # dotted scene key, or "ranks"/"device" for run settings
    values: tuple        # values in sweep order
    units: str = ""
    long_name: str = ""

    @property
    def is_run_setting(self) -> bool:
        return self.key in RUN_KEYS


@dataclass
class JobsConfig:
    python: str | None = None
    setup: list[str] = field(default_factory=list)
    directives: list[str] = field(default_factory=list)
    launcher: str | None = None
    max_concurrent: int | None = None
    gpus_per_task: int = 0
    # scheduler-specific overrides ([jobs.slurm] / [jobs.pbs]) with the same keys
    per_scheduler: dict[str, dict[str, Any]] = field(default_factory=dict)

    def for_scheduler(self, sched: str) -> JobsConfig:
        extra = self.per_scheduler.get(sched, {})
        return JobsConfig(
            python=extra.get("python", self.python),
            setup=list(self.setup) + list(extra.get("setup", [])),
            directives=list(self.directives) + list(extra.get("directives", [])),
            launcher=extra.get("launcher", self.launcher),
            max_concurrent=extra.get("max_concurrent", self.max_concurrent),
            gpus_per_task=extra.get("gpus_per_task", self.gpus_per_task),
        )


@dataclass
class SweepSpec:
    name: str
    base: str                      # built-in name, or an absolute path to a scene TOML
    combine: str
    parameters: list[Parameter]
    ranks: int = 1
    device: str = "auto"
    walltime_s: float | None = None
    walltime: str | None = None    # as written, normalised to HH:MM:SS
    end_time: float | None = None
    sets: dict[str, Any] = field(default_factory=dict)
    out: str | None = None
    parallel: int = 1
    executor: str = "local"
    jobs: JobsConfig = field(default_factory=JobsConfig)
    source: str | None = None      # path of the sweep file

    @property
    def dims(self) -> list[str]:
        return [p.name for p in self.parameters]

    def default_out(self) -> Path:
        return Path(self.out) if self.out else Path("runs") / f"sweep-{self.name}"


def parse_walltime(value: Any) -> float:
    """Seconds from "[D-]HH:MM:SS", "MM:SS", "SS" or a number of seconds."""
    if isinstance(value, bool):
        raise SweepError(f"walltime {value!r}: expected HH:MM:SS or seconds")
    if isinstance(value, int | float):
        if value <= 0:
            raise SweepError(f"walltime {value!r}: must be positive")
        return float(value)
    if not isinstance(value, str):
        raise SweepError(f"walltime {value!r}: expected HH:MM:SS or seconds")
    m = re.fullmatch(r"(?:(\d+)-)?(\d+)(?::(\d+))?(?::(\d+))?", value.strip())
    if not m:
        raise SweepError(f"walltime {value!r}: expected [D-]HH:MM:SS, MM:SS or seconds")
    days = int(m.group(1) or 0)
    parts = [int(g) for g in m.group(2, 3, 4) if g is not None]
    while len(parts) < 3:
        parts.insert(0, 0)
    h, mi, s = parts
    if mi >= 60 or s >= 60:
        raise SweepError(f"walltime {value!r}: minutes and seconds must be < 60")
    total = ((days * 24 + h) * 60 + mi) * 60 + s
    if total <= 0:
        raise SweepError(f"walltime {value!r}: must be positive")
    return float(total)


def format_walltime(seconds: float) -> str:
    s = int(math.ceil(seconds))
    return f"{s // 3600:02d}:{s % 3600 // 60:02d}:{s % 60:02d}"


def sanitize_dim(key: str) -> str:
    """Dimension name for a dotted scene key: 'phases.water.viscosity' -> 'water_viscosity'."""
    parts = key.split(".")
    if parts[0] in ("phases", "scene") and len(parts) > 1:
        parts = parts[1:]
    return re.sub(r"[^A-Za-z0-9_]", "_", "_".join(parts))


def _check_scene_key(where: str, key: str, sweep: bool) -> None:
    """A swept or [set] key must be declared in the registry (SCENE_KEYS.md), and a swept one sweepable."""
    if key in RUN_KEYS:
        return
    p = registry.lookup(key)
    if p is None:
        raise SweepError(f"{where}: {key!r} is not a scene key{registry.suggest(key)}; the keys are listed in "
                         "SCENE_KEYS.md")
    if sweep and not p.sweep:
        raise SweepError(f"{where}: {key!r} cannot be swept (it changes what the scene is, not a value of it); "
                         "make one sweep per value")


def _check_keys(where: str, d: dict, allowed: set[str]) -> None:
    unknown = sorted(set(d) - allowed)
    if unknown:
        raise SweepError(f"{where}: unknown key(s) {', '.join(unknown)}; "
                         f"allowed: {', '.join(sorted(allowed))}")


def _parameter(name: str, raw: Any, default_phase: str | None) -> Parameter:
    where = f"[parameters] {name}"
    opts = raw if isinstance(raw, dict) else {}
    if opts:
        _check_keys(where, opts, PARAM_KEYS)
    values = expand_values(where, raw)
    phase = opts.get("phase", default_phase)
    if name in ALIASES:
        template, units, long_name = ALIASES[name]
        if "{phase}" in template:
            if not phase:
                raise SweepError(f"{where}: needs a phase name (phase = \"sediment\" here or in [sweep])")
            if not isinstance(phase, str) or not KEY_RE.match(phase) or "." in phase:
                raise SweepError(f"{where}: bad phase name {phase!r}")
            long_name = f"{long_name} of phase {phase}"
        elif "phase" in opts:
            raise SweepError(f"{where}: 'phase' does not apply to {name}")
        key = template.format(phase=phase)
        dim = name
    elif name in RUN_KEYS:
        key, dim = name, name
        units, long_name = RUN_KEYS[name]
        if "phase" in opts:
            raise SweepError(f"{where}: 'phase' does not apply to {name}")
    else:
        if not KEY_RE.match(name) or "." not in name:
            raise SweepError(f"{where}: not a known short name (m, n, c, dx, ranks, device) nor a dotted "
                             f"scene key like \"phases.water.viscosity\"")
        if "phase" in opts:
            raise SweepError(f"{where}: 'phase' only applies to m, n, c")
        key = name
        dim = name_from_key(key)
        units = key_units(key)
        long_name = key
    if name == "ranks":
        for v in values:
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise SweepError(f"{where}: ranks must be integers >= 1, got {v!r}")
    if name == "device":
        for v in values:
            if not isinstance(v, str) or not DEVICE_RE.match(v):
                raise SweepError(f"{where}: device must be auto, cpu, cuda or cuda:N, got {v!r}")
    dim = opts.get("name", dim)
    if not isinstance(dim, str) or not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", dim):
        raise SweepError(f"{where}: bad dimension name {dim!r}")
    return Parameter(name=dim, key=key, values=tuple(values), units=str(opts.get("units", units)),
                     long_name=str(opts.get("long_name", long_name)))


def key_units(key: str) -> str:
    """SI units of a scene key, as its declaration in the registry gives them ('' for an undeclared key)."""
    return registry.units(key)


def name_from_key(key: str) -> str:
    """Short dimension name of a scene key: scene.dx -> dx, phases.<p>.hbp_m -> m, others sanitized."""
    if key == "scene.dx":
        return "dx"
    parts = key.split(".")
    if len(parts) == 3 and parts[0] == "phases":
        for short, (template, _, _) in ALIASES.items():
            if template.startswith("phases.") and template.rsplit(".", 1)[-1] == parts[2]:
                return short
    return sanitize_dim(key)


def parse_sweep(d: dict, base_dir: Path | None = None, source: str | None = None) -> SweepSpec:
    """Validate a sweep dict (as read from TOML). Paths in it are relative to `base_dir`."""
    _check_keys("sweep file", d, {"sweep", "parameters", "set", "jobs"})
    sw = d.get("sweep")
    if not isinstance(sw, dict):
        raise SweepError("sweep file: missing [sweep] table")
    _check_keys("[sweep]", sw, SWEEP_KEYS)
    name = sw.get("name")
    if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.+-]*", name):
        raise SweepError(f"[sweep] name must be a simple name (letters, digits, _.+-), got {name!r}")
    base = sw.get("base")
    if not isinstance(base, str) or not base:
        raise SweepError("[sweep] base: give a built-in scene name or a scene file path")
    if base.endswith(".toml") or "/" in base or "\\" in base:
        p = Path(base).expanduser()
        if not p.is_absolute() and base_dir is not None:
            p = base_dir / p
        if not p.is_file():
            raise SweepError(f"[sweep] base: scene file {str(p)!r} not found")
        base = str(p.resolve())
    combine = sw.get("combine", "grid")
    if combine not in ("grid", "zip"):
        raise SweepError(f"[sweep] combine must be 'grid' or 'zip', got {combine!r}")
    ranks = sw.get("ranks", 1)
    if isinstance(ranks, bool) or not isinstance(ranks, int) or ranks < 1:
        raise SweepError(f"[sweep] ranks must be an integer >= 1, got {ranks!r}")
    device = sw.get("device", "auto")
    if not isinstance(device, str) or not DEVICE_RE.match(device):
        raise SweepError(f"[sweep] device must be auto, cpu, cuda or cuda:N, got {device!r}")
    walltime_s = parse_walltime(sw["walltime"]) if "walltime" in sw else None
    end_time = sw.get("end_time")
    if end_time is not None and (isinstance(end_time, bool) or not isinstance(end_time, int | float)
                                 or not end_time > 0):
        raise SweepError(f"[sweep] end_time must be a positive number of seconds, got {end_time!r}")
    parallel = sw.get("parallel", 1)
    if isinstance(parallel, bool) or not isinstance(parallel, int) or parallel < 1:
        raise SweepError(f"[sweep] parallel must be an integer >= 1, got {parallel!r}")
    executor = sw.get("executor", "local")
    if executor not in ("local", "slurm", "pbs"):
        raise SweepError(f"[sweep] executor must be local, slurm or pbs, got {executor!r}")
    out = sw.get("out")
    if out is not None and not isinstance(out, str):
        raise SweepError(f"[sweep] out must be a path, got {out!r}")
    phase = sw.get("phase")

    raw_params = d.get("parameters")
    if not isinstance(raw_params, dict) or not raw_params:
        raise SweepError("sweep file: [parameters] is missing or empty")
    params = [_parameter(k, v, phase) for k, v in raw_params.items()]
    seen: dict[str, str] = {}
    for p in params:
        if p.name in seen:
            raise SweepError(f"[parameters]: {seen[p.name]!r} and {p.key!r} both give dimension "
                             f"{p.name!r}; set name = \"...\" on one")
        if p.key in {q.key for q in params if q is not p}:
            raise SweepError(f"[parameters]: scene key {p.key!r} swept twice")
        seen[p.name] = p.key
    for p in params:
        _check_scene_key(f"[parameters] {p.name}", p.key, sweep=True)
    if combine == "zip":
        lengths = {p.name: len(p.values) for p in params}
        if len(set(lengths.values())) > 1:
            raise SweepError(f"combine = 'zip' needs lists of one length, got {lengths}")

    sets = d.get("set", {})
    if not isinstance(sets, dict):
        raise SweepError("[set] must be a table of dotted keys")
    flat_sets = _flatten(sets)
    for k in flat_sets:
        if not KEY_RE.match(k) or "." not in k:
            raise SweepError(f"[set] {k!r}: expected a dotted scene key like \"output.gauge_interval\"")
        if k in {p.key for p in params}:
            raise SweepError(f"[set] {k!r} is also swept in [parameters]")
        _check_scene_key(f"[set] {k!r}", k, sweep=False)
    if end_time is not None and "scene.end_time" in {p.key for p in params}:
        raise SweepError("[sweep] end_time and a swept scene.end_time conflict")

    jobs = _jobs(d.get("jobs", {}))
    return SweepSpec(name=name, base=base, combine=combine, parameters=params, ranks=ranks, device=device,
                     walltime_s=walltime_s, walltime=format_walltime(walltime_s) if walltime_s else None,
                     end_time=float(end_time) if end_time is not None else None, sets=flat_sets, out=out,
                     parallel=parallel, executor=executor, jobs=jobs, source=source)


def _flatten(d: dict, prefix: str = "") -> dict[str, Any]:
    # [set] may be written as nested tables or as quoted dotted keys; both mean the same
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


def _jobs(raw: Any) -> JobsConfig:
    if not isinstance(raw, dict):
        raise SweepError("[jobs] must be a table")
    _check_keys("[jobs]", raw, JOBS_KEYS)
    per: dict[str, dict[str, Any]] = {}
    for sched in ("slurm", "pbs"):
        if sched in raw:
            sub = raw[sched]
            if not isinstance(sub, dict):
                raise SweepError(f"[jobs.{sched}] must be a table")
            _check_keys(f"[jobs.{sched}]", sub, JOBS_KEYS - {"slurm", "pbs"})
            _check_job_values(f"[jobs.{sched}]", sub)
            per[sched] = sub
    _check_job_values("[jobs]", raw)
    return JobsConfig(python=raw.get("python"), setup=list(raw.get("setup", [])),
                      directives=list(raw.get("directives", [])), launcher=raw.get("launcher"),
                      max_concurrent=raw.get("max_concurrent"), gpus_per_task=raw.get("gpus_per_task", 0),
                      per_scheduler=per)


def _check_job_values(where: str, raw: dict) -> None:
    for k in ("setup", "directives"):
        v = raw.get(k, [])
        if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
            raise SweepError(f"{where} {k} must be a list of strings")
    for k in ("python", "launcher"):
        if k in raw and (not isinstance(raw[k], str) or not raw[k].strip()):
            raise SweepError(f"{where} {k} must be a non-empty string")
    mc = raw.get("max_concurrent")
    if mc is not None and (isinstance(mc, bool) or not isinstance(mc, int) or mc < 1):
        raise SweepError(f"{where} max_concurrent must be an integer >= 1")
    g = raw.get("gpus_per_task", 0)
    if isinstance(g, bool) or not isinstance(g, int) or g < 0:
        raise SweepError(f"{where} gpus_per_task must be an integer >= 0")


def load_sweep(path: str | Path) -> SweepSpec:
    p = Path(path)
    if not p.is_file():
        raise SweepError(f"sweep file {str(p)!r} not found")
    try:
        with open(p, "rb") as f:
            d = tomllib.load(f)
    except tomllib.TOMLDecodeError as e:
        raise SweepError(f"{p}: invalid TOML: {e}") from None
    return parse_sweep(d, base_dir=p.resolve().parent, source=str(p.resolve()))

"""The interaction passes of an effect plan, and their launches.

`make_passes(plan)` returns Warp kernels specialised with `wp.static` switches: the code of an effect the plan
does not name is dropped at code generation, so it is never compiled or run. Per-phase constants come from the
phase table (indexed by phase id), not from branches. Each pass's neighbour sum goes through the one loop of
kernels/loop.py.

Passes of one evaluation (kernels/evaluate.py), in order (cell-sorted arrays, positions relative to the grid
origin, 2-D runs with z = 0):
  wall_ghosts    (stress form or mirror-pressure walls) the walls' ghost velocity and/or pressure (kernels/walls.py)
  stress         (stress form) velocity gradient -> tau = 2 mu eps, yield flags (eqs. 3.12-3.13, kernels/stress.py)
  rates          d rho/dt (3.4, 3.16) and du/dt (3.5) (kernels/rates.py)
  plug_anchor, plug_velocity   (stress form with the yield criterion) how plugs move (kernels/plugs.py)

Launch arguments are bound by name (`launch`): a kernel parameter takes the State array, Model constant or cell
list buffer of that name (the declared fields, effects/layer.py); a struct parameter generated from the
declarations (the stress pass's outputs) is filled field by field the same way.
"""

from __future__ import annotations

import functools
import os
from typing import Any

import warp as wp

from scourhpc.effects.registry import DECLARATIONS, field_set
from scourhpc.kernels import FORWARD_ONLY
from scourhpc.kernels.plugs import make_plug_passes
from scourhpc.kernels.rates import make_rates
from scourhpc.kernels.stress import make_stress
from scourhpc.kernels.walls import make_wall_ghosts
from scourhpc.plan import Plan

ORDER = ("wall_ghosts", "stress", "rates", "plug_anchor", "plug_velocity")


class Passes:
    """The kernels of a plan (None where the plan has no such pass); only kernels are attributes (the MPI solver
    counts the neighbour passes from them)."""

    def __init__(self, stress, rates, wall_ghosts=None, plug_velocity=None, plug_anchor=None):
        self.stress = stress
        self.rates = rates
        self.wall_ghosts = wall_ghosts  # the walls' ghost velocity (stress form) and/or mirror pressure
        self.plug_velocity = plug_velocity
        self.plug_anchor = plug_anchor  # with plug_velocity: each plug's path length to the walls

    @property
    def mirror_passes(self) -> bool:
        """Whether a pass reads around the walls' mirror points (the MPI halo must reach past them)."""
        return self.wall_ghosts is not None


def fast_math_for(device: str, plan: Plan | None = None) -> bool:
    """fast_math (approximate division and sqrt) on CUDA: 1.45x faster passes on an H200 (BENCHMARKS.md), float32
    results within rounding of the exact build for water scenes. Off on the CPU, where the tests compare against
    float64 references, and off for sediment plans: erodible_dambreak2d turned NaN within 20 steps on an H200 with
    it (exact math ran clean; cause not yet found). SCOURHPC_FAST_MATH=0/1 overrides."""
    env = os.environ.get("SCOURHPC_FAST_MATH")
    if env in ("0", "1"):
        return env == "1"
    if plan is not None and plan.sediment:
        return False
    return str(device).startswith("cuda")


@functools.cache
def make_passes(plan: Plan, fast_math: bool = False) -> Passes:
    opts = {"fast_math": fast_math, **FORWARD_ONLY}
    lam = plan.laminar
    plugs = (None, None)
    if lam and plan.yield_dp:
        plugs = make_plug_passes(plan, opts)
    return Passes(stress=make_stress(plan, opts, field_set(plan), DECLARATIONS) if lam else None,
                  rates=make_rates(plan, opts),
                  wall_ghosts=make_wall_ghosts(plan, opts) if (lam or plan.mirror_boundary) else None,
                  plug_anchor=plugs[0], plug_velocity=plugs[1])


def _value(name: str, sources: tuple, extra: dict[str, Any]) -> Any:
    if name in extra:
        return extra[name]
    for s in sources:
        v = getattr(s, name, None)
        if v is not None:
            return v
    raise KeyError(f"no launch argument named {name!r}")


def launch(kernel: Any, n: int, *sources: Any, device: str, **extra: Any) -> None:
    """Launch `kernel` over n particles with each parameter bound by name to `extra` or the first of `sources`
    (State, Model, CellList) that has it; generated struct parameters are filled the same way field by field."""
    structs = getattr(kernel, "scour_structs", {})
    args = []
    for a in kernel.adj.args:
        if a.label in structs:
            st = structs[a.label]()
            for f in structs[a.label].vars:
                setattr(st, f, _value(f, sources, extra))
            args.append(st)
        else:
            args.append(_value(a.label, sources, extra))
    wp.launch(kernel, n, inputs=args, device=device)

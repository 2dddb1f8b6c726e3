"""Declarations of the effect layer: what an effect reads and writes, the per-particle arrays it owns, what of
them a snapshot records, and the terms it adds to a pass.

Each effect module states one `Declaration` next to its wp.funcs; effects/registry.py lists them. From the
declarations of the effects a plan switches on come the State's arrays (full size, or 1-element placeholders for
an absent effect's fields, which kernels still take as arguments), the fields that travel with the particles
(sort, migration, halos), the halo fields of an MPI rank and the snapshot fields (`FieldSet`). The passes bind
their launch arguments to those arrays by name (kernels/passes.py).

Terms are made by factories that take the pass's types (`PassTypes`: t.ctx, t.pair, t.acc, t.row, t.out), so
every wp.func has concrete argument types: Warp's module hash does not see the closure values of a generic
(typing.Any) function, and a kernel cached for one plan was then loaded for another (measured: the interface
viscosity's branch missing from a two-phase plan's rates pass).

Term of the rates pass (kernels/rates.py): `rate_pair(plan, t)` returns a wp.func (j, c, p, a) -> a, j's part of
d rho/dt (a.drho) and du/dt (a.acc, a.aif), c the pass context (i's values and the arrays), p the pair's shared
values (kernels/rates.py RatePair: xij, r2, f, gw = f xij, m_j, vol_j, rho_j, uij, p_j, jt, ph_j, rigid). The
terms run in registry order, so each sum keeps one order (continuity before delta-SPH; pressure, viscous,
artificial viscosity, seepage).

Terms of the stress pass (kernels/stress.py), for an effect that needs a sum over the neighbours there (each
a factory t -> wp.func):
  acc        its slot in the pass's accumulator: {name: warp type}, zero at the start of the loop
  pair       (j, c, p, a) -> a: j's part, c the pass context (c.yielded, ...), p the pair's shared values
             (p.vol_j = m_j / rho_j, p.jt = j's row of the phase table's jtab, p.ph_j), a the accumulator
  viscosity  (mu_s, y, nu_t, rho_i, row, a) -> mu_s: the sediment viscosity after the yield decision
  store      (i, out, a): writes the effect's outputs, out the struct of the pass's output arrays (`writes`)
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from scourhpc.plan import Plan


def _always(plan: Plan) -> bool:
    return True


@dataclass(frozen=True)
class Field:
    """A per-particle array of the State."""

    name: str
    dtype: Any
    fill: float = 0.0
    travels: bool = False  # permuted, migrated and sent to halos with the particles (State.fields)
    halo: tuple[str, ...] = ()  # "post_stress": a stress output that later passes read of neighbours (MPI
    # exchange mode); "refresh": changed within a step before neighbours read it again
    # full size only where this also holds of the plan (a 1-element placeholder otherwise), beyond the effect's own
    # activity: a field of the particles that only some plans read
    when: Callable[[Plan], bool] = _always
    # "step": written within a step before anything reads it, dead from the end of the step to the next cell sort
    # (not travelling): the State keeps it in its step arena, the memory the sort and permutation scratch reuse
    lifetime: str = "run"


@dataclass(frozen=True)
class Snapshot:
    """A State.host() entry: `key` from the first n values of field `field` through `convert(values, dim)`."""

    key: str
    field: str
    convert: Callable[[np.ndarray, int], np.ndarray]


@dataclass(frozen=True)
class PassTypes:
    """The types a pass gives its terms: context, pair values, accumulator, phase-table row, outputs."""

    ctx: Any
    pair: Any
    acc: Any
    row: Any = None
    out: Any = None


@dataclass(frozen=True)
class StressTerms:
    acc: dict[str, Any]
    pair: Any = None
    viscosity: Any = None
    store: Any = None


@dataclass(frozen=True)
class Declaration:
    name: str
    active: Callable[[Plan], bool] = _always
    reads_i: tuple[str, ...] = ()  # the particle's own values it reads
    reads_j: tuple[str, ...] = ()  # what it reads of the neighbours
    writes: tuple[str, ...] = ()
    fields: tuple[Field, ...] = ()
    snapshots: tuple[Snapshot, ...] = ()
    rate_pair: Callable[[Plan], Any] | None = None
    stress: StressTerms | None = None
    extra: dict[str, Any] = field(default_factory=dict)


class FieldSet:
    """The arrays, travelling fields, halo fields and snapshot fields of a plan, from the declarations."""

    def __init__(self, plan: Plan, declarations: tuple[Declaration, ...]):
        self.plan = plan
        self.active = tuple(d for d in declarations if d.active(plan))
        on = {d.name for d in self.active}
        self.all: tuple[Field, ...] = tuple(f for d in declarations for f in d.fields)
        self.full = frozenset(f.name for d in declarations if d.name in on for f in d.fields if f.when(plan))
        self.travel = tuple(f.name for f in self.all if f.travels and f.name in self.full)
        self.post_stress = tuple(f.name for f in self.all if "post_stress" in f.halo and f.name in self.full)
        self.refresh = tuple(f.name for f in self.all if "refresh" in f.halo and f.name in self.full)
        self.snapshots = tuple(s for d in self.active for s in d.snapshots)
        # the full-size fields that live within a step only (Field.lifetime): the State's step arena
        self.step = tuple(f for f in self.all if f.lifetime == "step" and f.name in self.full)
        bad = [f.name for f in self.step if f.travels or any(s.field == f.name for s in self.snapshots)]
        if bad:
            raise ValueError(f"step-lifetime fields must neither travel nor be recorded: {bad}")
        self.stress_terms = tuple((d.name, d.stress) for d in self.active if d.stress is not None)
        self.rate_terms = tuple(d.rate_pair for d in self.active if d.rate_pair is not None)  # factories

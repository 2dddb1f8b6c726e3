"""Settings of the slab decomposition. The CLI has no flags for them (cli.py is not ours), so they come from the
environment, with a dataclass for programmatic use:

  SCOURHPC_SLAB_AXIS      x | y | z          slab normal (default: the domain's longest horizontal axis)
  SCOURHPC_SLAB_INIT      balanced | uniform  initial cuts at particle-count quantiles, or equal widths
  SCOURHPC_BALANCE_EVERY  N                   move the cuts every N steps (0 = never; default 100)
  SCOURHPC_BALANCE_BY     count | time        weigh particles equally, or by their rank's measured time
  SCOURHPC_HALO_SKIN      s                   halo width is 2h + s*h (default s = 0.25, see halo_width)
  SCOURHPC_HALO_MODE      auto | exchange | deep
                          exchange: 2h halos, refreshed between the stress and rates passes (the known pipeline);
                          deep: halos k * 2h deep for the k neighbour passes of an evaluation, computed locally,
                          no exchange inside an evaluation; auto: exchange where the plan's passes are the known
                          ones, deep as soon as the plan has another pass (whose outputs we know nothing of)
  SCOURHPC_HALO_OVERLAP   off | on          on: the halo refresh before the corrector's evaluation is sent
                          non-blocking while that evaluation runs on the whole rank (exact wherever no halo value
                          reaches); then the band within reach of the slab faces is evaluated again on the arrived
                          halos (slab.py, "overlap"). Results bit for bit those of off. Default off.

Fault injection for the failure tests (never set in production):
  SCOURHPC_FAULT_RANK=r, SCOURHPC_FAULT_STEP=k   rank r raises RuntimeError at the start of step k
"""

from __future__ import annotations

import os
from dataclasses import dataclass

from scourhpc.scene import AXES, Scene, SceneError


@dataclass
class ParallelConfig:
    axis: int | None = None  # None = longest horizontal axis
    init: str = "balanced"
    balance_every: int = 100
    balance_by: str = "count"
    halo_skin: float = 0.25  # in units of h
    halo_mode: str = "auto"
    halo_overlap: bool = False
    fault_rank: int | None = None
    fault_step: int | None = None

    @classmethod
    def from_env(cls, env: dict[str, str] | None = None) -> ParallelConfig:
        e = os.environ if env is None else env
        c = cls()
        if e.get("SCOURHPC_SLAB_AXIS"):
            a = e["SCOURHPC_SLAB_AXIS"].strip().lower()
            if a not in AXES:
                raise SceneError(f"SCOURHPC_SLAB_AXIS={a}: use x, y or z")
            c.axis = AXES.index(a)
        c.init = e.get("SCOURHPC_SLAB_INIT", c.init).strip().lower()
        if c.init not in ("balanced", "uniform"):
            raise SceneError(f"SCOURHPC_SLAB_INIT={c.init}: use balanced or uniform")
        c.balance_every = _int(e, "SCOURHPC_BALANCE_EVERY", c.balance_every)
        if c.balance_every < 0:
            raise SceneError("SCOURHPC_BALANCE_EVERY: must be >= 0 (0 = never rebalance)")
        c.balance_by = e.get("SCOURHPC_BALANCE_BY", c.balance_by).strip().lower()
        if c.balance_by not in ("count", "time"):
            raise SceneError(f"SCOURHPC_BALANCE_BY={c.balance_by}: use count or time")
        if e.get("SCOURHPC_HALO_SKIN"):
            try:
                c.halo_skin = float(e["SCOURHPC_HALO_SKIN"])
            except ValueError:
                raise SceneError("SCOURHPC_HALO_SKIN: expected a number (in units of h)") from None
            if not c.halo_skin >= 0.0:
                raise SceneError("SCOURHPC_HALO_SKIN: must be >= 0")
        c.halo_mode = e.get("SCOURHPC_HALO_MODE", c.halo_mode).strip().lower()
        if c.halo_mode not in ("auto", "exchange", "deep"):
            raise SceneError(f"SCOURHPC_HALO_MODE={c.halo_mode}: use auto, exchange or deep")
        ov = e.get("SCOURHPC_HALO_OVERLAP", "").strip().lower()
        if ov not in ("", "off", "on", "0", "1"):
            raise SceneError(f"SCOURHPC_HALO_OVERLAP={ov}: use on or off")
        c.halo_overlap = ov in ("on", "1")
        if e.get("SCOURHPC_FAULT_RANK") is not None and e.get("SCOURHPC_FAULT_RANK") != "":
            c.fault_rank = _int(e, "SCOURHPC_FAULT_RANK", 0)
            c.fault_step = _int(e, "SCOURHPC_FAULT_STEP", 0)
        return c

    def slab_axis(self, scene: Scene) -> int:
        if self.axis is not None:
            if self.axis >= scene.dim:
                raise SceneError(f"SCOURHPC_SLAB_AXIS={AXES[self.axis]}: the scene is {scene.dim}-D")
            return self.axis
        ext = [scene.domain_max[a] - scene.domain_min[a] for a in range(scene.dim - 1)]
        return int(max(range(len(ext)), key=lambda a: ext[a]))

    def halo_width(self, scene: Scene, depth: int = 1) -> float:
        """depth x 2h (the kernel support, once per chained neighbour pass computed on the halo) plus a skin:
        halos are chosen at the start of a step and reused at the half step, so the skin must cover the
        relative motion of a pair over a step (u_max dt, checked by the monitor); WCSPH keeps u_max dt <=
        Co h / 10, far below 0.25 h."""
        return (2.0 * depth + self.halo_skin) * scene.h


def _int(e, key: str, default: int) -> int:
    v = e.get(key)
    if v is None or v == "":
        return default
    try:
        return int(v)
    except ValueError:
        raise SceneError(f"{key}={v}: expected an integer") from None

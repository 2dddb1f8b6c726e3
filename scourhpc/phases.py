"""The phase table: per-phase constants indexed by a particle's phase id (paper section 4: a memory lookup
instead of a branch per phase). Walls are one more row, added after the declared phases. The columns, their
order (that of the kernels' PhaseRow) and the values of rows they do not apply to are declared in
scourhpc/params/columns.py; what is computed here is how a column follows from the scene."""

from __future__ import annotations

import math

import numpy as np

from scourhpc.effects import eos
from scourhpc.effects.seepage import darcy_k, permeability_from_d50
from scourhpc.effects.yield_dp import dp_alpha_kappa, dp_alpha_kappa_plane_strain
from scourhpc.params import BY_KEY, NO_CAP, TABLE_COLUMNS
from scourhpc.scene import Scene

KIND_CODE = {"liquid": 0, "sediment": 1, "wall": 2}


def estimate_max_velocity(scene: Scene) -> float:
    """u_max for eq. 3.8: the dam-break front speed 2 sqrt(g H) of the tallest fluid, or the initial speed."""
    if scene.max_velocity is not None:
        return scene.max_velocity
    v = scene.vertical
    g = abs(scene.gravity[v])
    lo = min(b.min[v] for b in scene.fluid)
    hi = max(b.max[v] for b in scene.fluid)
    u_grav = 2.0 * math.sqrt(g * (hi - lo))
    u_init = max(math.sqrt(sum(c * c for c in b.velocity)) for b in scene.fluid)
    return max(u_grav, u_init, 1e-3)


class PhaseTable:
    """One array per column of the registry (scourhpc/params/columns.py: its meaning, units and the value of the
    rows it does not apply to), indexed by phase id; `names` and `wall_index` besides."""

    def __init__(self, names: list[str], columns: dict[str, np.ndarray]):
        self.names = names
        self.wall_index = len(names) - 1
        missing = {c.table for c in TABLE_COLUMNS} - set(columns)
        if missing:
            raise ValueError(f"PhaseTable: columns {sorted(missing)} missing")
        for k, v in columns.items():
            setattr(self, k, v)

    @property
    def n(self) -> int:
        return len(self.names)

    def viscous_bound(self) -> np.ndarray:
        """Per row, the kinematic viscosity that bounds the viscous limit of eq. 3.9 before the flow is known:
        mu / rho0, or for sediment with a cap mu_max / rho0 (the apparent viscosity of eq. 3.35 never exceeds it;
        without a cap it is unbounded at rest, and the stress pass measures it)."""
        capped = (self.sed > 0.5) & (self.mu_max < NO_CAP)
        return np.where(capped, np.maximum(self.mu, self.mu_max), self.mu) / self.rho0

    def pressure(self, rho: np.ndarray, phase: np.ndarray) -> np.ndarray:
        return eos.tait_pressure_np(rho, self.rho0[phase], self.B[phase], self.gamma[phase])

    def density_from_pressure(self, p: np.ndarray, phase: np.ndarray) -> np.ndarray:
        return eos.tait_density_np(p, self.rho0[phase], self.B[phase], self.gamma[phase])


def _copy_keys(scene: Scene, cols: dict[str, np.ndarray]) -> None:
    """Columns fed straight from a phase key (Column.key): each phase's row takes its value, where the key
    applies to the phase's kind and is given (None keeps the column's fill). The value is checked against the
    key's declaration again, for scenes built in Python rather than validated from a file."""
    for c in TABLE_COLUMNS:
        if not c.key:
            continue
        param = BY_KEY[f"phases.*.{c.key}"]
        for p in scene.phases:
            v = getattr(p, c.key)
            if v is None or (param.only and param.only != p.kind):
                continue
            param.check(f"phases.{p.name}.{c.key}", v)
            cols[c.table][p.index] = v


def build_table(scene: Scene) -> PhaseTable:
    n = len(scene.phases) + 1  # the walls are the last row
    w = n - 1
    cols = {c.table: np.full(n, c.fill, dtype=np.int32 if c.dtype is int else np.float64) for c in TABLE_COLUMNS}
    _copy_keys(scene, cols)
    u_max = estimate_max_velocity(scene)
    for p in scene.phases:
        cols["kind"][p.index] = KIND_CODE[p.kind]
        if p.c0 is None:
            cols["c0"][p.index] = 10.0 * u_max  # eq. 3.8
    # walls take the constants of the first liquid phase (or the first phase): they press on that fluid
    ref = next((p.index for p in scene.phases if p.kind == "liquid"), 0)
    for k in ("rho0", "c0", "gamma", "mu"):
        cols[k][w] = cols[k][ref]
    cols["kind"][w] = KIND_CODE["wall"]
    cols["mobile"][w], cols["rho_min"][w], cols["delta"][w] = 0.0, cols["rho0"][ref], 0.0
    cols["B"] = eos.tait_b(cols["rho0"], cols["c0"], cols["gamma"])
    cols["mass"] = cols["rho0"] * scene.dx**scene.dim
    cols["les"] = (cols["kind"] == 0).astype(np.float64)
    liquid = next((p for p in scene.phases if p.kind == "liquid"), None)
    g = float(np.sqrt(sum(x * x for x in scene.gravity)))
    for p in scene.phases:
        if p.kind != "sediment":
            continue
        k = p.index
        cols["sed"][k] = 1.0
        if p.yield_stress is not None:
            cols["alpha_dp"][k], cols["kappa_dp"][k] = 0.0, p.yield_stress
        else:
            fit = dp_alpha_kappa_plane_strain if p.yield_fit == "plane_strain" else dp_alpha_kappa
            cols["alpha_dp"][k], cols["kappa_dp"][k] = fit(p.friction_angle, p.cohesion)
        if liquid is None:
            # the solids fraction (1 - n_r) c_v of a saturated mixture (effects/suspension.py); a dry scene has no
            # pore water, and its grains fill the whole particle: c_v as printed
            cols["porosity"][k] = 0.0
            continue
        lw = liquid.index
        cols["gamma_pore"][k], cols["mu_liquid"][k] = cols["gamma"][lw], cols["mu"][lw]
        if p.wets_to:
            cols["wet_phase"][k] = scene.phase(p.wets_to).index
        if not p.saturated:  # drained: no pore water, so no pore pressure (b_pore = 0) and no seepage
            continue
        cols["b_pore"][k] = cols["B"][lw]
        if scene.physics.sediment.get("seepage") and g > 0:
            kc = p.permeability or permeability_from_d50(p.d50, p.porosity, liquid.rho0, g, liquid.viscosity)
            cols["darcy"][k] = darcy_k(p.porosity, liquid.rho0, g, kc)
    return PhaseTable([p.name for p in scene.phases] + ["wall"], cols)

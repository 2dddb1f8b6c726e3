"""The phase table: per-phase constants indexed by a particle's phase id (paper section 4: a memory lookup
instead of a branch per phase). Walls are one more row, added after the declared phases."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from scourhpc.effects import eos
from scourhpc.effects.seepage import darcy_k, permeability_from_d50
from scourhpc.effects.suspension import check_vand_threshold
from scourhpc.effects.yield_dp import dp_alpha_kappa, dp_alpha_kappa_plane_strain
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


@dataclass
class PhaseTable:
    names: list[str]
    kind: np.ndarray  # 0 liquid, 1 sediment, 2 wall
    rho0: np.ndarray
    c0: np.ndarray
    gamma: np.ndarray
    B: np.ndarray  # eq. 3.7
    mass: np.ndarray
    mu: np.ndarray  # dynamic viscosity
    mobile: np.ndarray  # 1 = integrated, 0 = wall (prescribed motion)
    rho_min: np.ndarray  # walls never drop below rho0 (DBC particles must not attract fluid)
    delta: np.ndarray  # 1 where delta-SPH applies (fluid phases), 0 for walls
    wall_index: int
    # sediment (section 3.4); zeros for the other rows
    sed: np.ndarray = None  # 1 for sediment rows: selects the sediment constitutive law, no branch
    alpha_dp: np.ndarray = None  # eq. 3.29 (or 0 with a constant yield stress)
    kappa_dp: np.ndarray = None  # eq. 3.29 (or the constant yield stress)
    hbp_m: np.ndarray = None
    hbp_n: np.ndarray = None
    b_pore: np.ndarray = None  # B of the water, eq. 3.34
    gamma_pore: np.ndarray = None
    darcy: np.ndarray = None  # K, eq. 3.37
    c_threshold: np.ndarray = None  # eq. 3.42 validity limit
    mu_liquid: np.ndarray = None  # the liquid viscosity that Vand's law multiplies (eq. 3.41)
    les: np.ndarray = None  # 1 for liquid rows (LES applies to the liquid, section 3.3.1)
    mu_max: np.ndarray = None  # cap of the sediment's apparent viscosity (effects/rheology.py); 1e30 = none
    porosity: np.ndarray = None  # n_r of sediment rows: the solids fraction of eq. 3.40 (effects/suspension.py)

    @property
    def n(self) -> int:
        return len(self.names)

    def viscous_bound(self) -> np.ndarray:
        """Per row, the kinematic viscosity that bounds the viscous limit of eq. 3.9 before the flow is known:
        mu / rho0, or for sediment with a cap mu_max / rho0 (the apparent viscosity of eq. 3.35 never exceeds it;
        without a cap it is unbounded at rest, and the stress pass measures it)."""
        capped = (self.sed > 0.5) & (self.mu_max < 1.0e30)
        return np.where(capped, np.maximum(self.mu, self.mu_max), self.mu) / self.rho0

    def pressure(self, rho: np.ndarray, phase: np.ndarray) -> np.ndarray:
        return eos.tait_pressure_np(rho, self.rho0[phase], self.B[phase], self.gamma[phase])

    def density_from_pressure(self, p: np.ndarray, phase: np.ndarray) -> np.ndarray:
        return eos.tait_density_np(p, self.rho0[phase], self.B[phase], self.gamma[phase])


def build_table(scene: Scene) -> PhaseTable:
    u_max = estimate_max_velocity(scene)
    c_auto = 10.0 * u_max  # eq. 3.8
    rows = []
    for p in scene.phases:
        c0 = p.c0 if p.c0 is not None else c_auto
        rows.append((p.name, KIND_CODE[p.kind], p.rho0, c0, p.gamma, p.viscosity, 1.0, 0.0, 1.0))
    # walls take the constants of the first liquid phase (or the first phase): they press on that fluid
    ref = next((r for r in rows if r[1] == 0), rows[0])
    rows.append(("wall", 2, ref[2], ref[3], ref[4], ref[5], 0.0, ref[2], 0.0))
    names = [r[0] for r in rows]
    col = lambda k: np.array([r[k] for r in rows], dtype=np.float64)  # noqa: E731
    rho0, c0, gamma = col(2), col(3), col(4)
    n = len(rows)
    t = PhaseTable(
        names=names, kind=np.array([r[1] for r in rows], np.int32), rho0=rho0, c0=c0, gamma=gamma,
        B=eos.tait_b(rho0, c0, gamma), mass=rho0 * scene.dx**scene.dim, mu=col(5), mobile=col(6),
        rho_min=col(7), delta=col(8), wall_index=n - 1)
    z = lambda: np.zeros(n)  # noqa: E731
    t.sed, t.alpha_dp, t.kappa_dp, t.hbp_m, t.hbp_n = z(), z(), z(), z(), np.ones(n)
    t.b_pore, t.gamma_pore, t.darcy, t.c_threshold, t.mu_liquid = z(), np.full(n, 7.0), z(), np.full(n, 0.3), z()
    t.les = (t.kind == 0).astype(np.float64)
    t.mu_max, t.porosity = np.full(n, 1.0e30), z()
    liquid = next((p for p in scene.phases if p.kind == "liquid"), None)
    g = float(np.sqrt(sum(x * x for x in scene.gravity)))
    for p in scene.phases:
        if p.kind != "sediment":
            continue
        k = p.index
        t.sed[k] = 1.0
        if p.yield_stress is not None:
            t.alpha_dp[k], t.kappa_dp[k] = 0.0, p.yield_stress
        else:
            fit = dp_alpha_kappa_plane_strain if p.yield_fit == "plane_strain" else dp_alpha_kappa
            t.alpha_dp[k], t.kappa_dp[k] = fit(p.friction_angle, p.cohesion)
        t.hbp_m[k], t.hbp_n[k] = p.hbp_m, p.hbp_n
        if p.max_viscosity is not None:
            t.mu_max[k] = p.max_viscosity
        # the solids fraction (1 - n_r) c_v of a saturated mixture (effects/suspension.py); a dry scene has no
        # pore water, and its grains fill the whole particle: c_v as printed
        t.porosity[k] = p.porosity if liquid is not None else 0.0
        t.c_threshold[k] = check_vand_threshold(p.suspension_threshold)
        if liquid is not None:
            w = liquid.index
            t.b_pore[k], t.gamma_pore[k], t.mu_liquid[k] = t.B[w], t.gamma[w], t.mu[w]
            if scene.physics.sediment.get("seepage") and g > 0:
                kc = p.permeability or permeability_from_d50(p.d50, p.porosity, liquid.rho0, g, liquid.viscosity)
                t.darcy[k] = darcy_k(p.porosity, liquid.rho0, g, kc)
    return t

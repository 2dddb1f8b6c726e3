"""Suspended sediment: volume fraction and Vand suspension viscosity, eqs. 3.40-3.42.

c_v,i = sum_{j yielded sediment in 2h} m_j / rho_j / sum_{j in 2h} m_j / rho_j (eq. 3.40): plain volume sums over
the kernel support as printed (no W); the caller accumulates both sums in the interaction pass (i counts as its
own neighbour). mu_susp = mu exp(2.5 c_v / (1 - 39/64 c_v)) (eqs. 3.41-3.42, Vand 1948), mu the viscosity of
eq. 3.14. Vand is valid only for c_v <= 0.3; its pole is at c_v = 64/39 ~ 1.64, so c_v is clamped to the threshold
(<= 0.3, checked on the host) before the exponent and the function never evaluates past it.

Solids, not saturated mixture (a departure in what eq. 3.40's fraction is compared with). Eq. 3.40 counts the
volume of *saturated* sediment, a mixture of grains and pore water, while Vand's law (3.42) and its 0.3 validity
limit are for the volume fraction of *solid* spheres. A saturated particle holds (1 - n_r) solids, so the solids
fraction is c_s = (1 - n_r) c_v (a packed bed: c_s = 1 - n_r = 0.58 for n_r = 0.42). c_s is what is compared
with the threshold and fed to eq. 3.42; the snapshots' `concentration` stays c_v as printed. Why it matters: on the
lattice of a flat bed (2h = 3 dx) eq. 3.40 gives c_v = 5/25 = 0.2 for the top particle of one yielded row,
10/25 = 0.4 for two and 15/25 = 0.6 for three (measured before: the two rows the old interface criterion yielded
never reached 0.3, issue 22). With c_s a sheared-off layer of up to two rows is a suspension (0.12, 0.23), a thicker
one a granular flow (0.35), whatever dx (tests/test_suspension_onset.py).
"""

from typing import Any

import numpy as np
import warp as wp
from numpy.typing import ArrayLike

from scourhpc.effects.layer import Declaration, Field, Snapshot, StressTerms

VAND_MAX = 0.3  # upper validity limit of eq. 3.42


def check_vand_threshold(threshold: float = VAND_MAX) -> float:
    """Host check of the suspension threshold passed to vand_viscosity: 0 < threshold <= 0.3 (eq. 3.42)."""
    if not 0.0 < threshold <= VAND_MAX:
        raise ValueError(f"Vand threshold {threshold}: eq. 3.42 is valid only up to c_v = {VAND_MAX}")
    return float(threshold)


@wp.func
def concentration(vol_sat_sum: float, vol_sum: float) -> float:
    """c_v of eq. 3.40 from the two volume sums; 0 for an empty support, clamped to [0, 1] against round-off."""
    if vol_sum <= 0.0:
        return 0.0
    return wp.clamp(vol_sat_sum / vol_sum, 0.0, 1.0)


@wp.func
def solids_fraction(c_v: float, porosity: float) -> float:
    """c_s = (1 - n_r) c_v: the solids volume fraction of eq. 3.40's saturated-sediment fraction (docstring)."""
    return (1.0 - porosity) * c_v


def solids_fraction_np(c_v: ArrayLike, porosity: ArrayLike) -> np.ndarray:
    """Float64 reference of solids_fraction."""
    return (1.0 - np.asarray(porosity, np.float64)) * np.asarray(c_v, np.float64)


@wp.func
def vand_viscosity(mu: float, c_v: float, threshold: float) -> float:
    """mu_susp of eq. 3.42 with c_v clamped to [0, threshold] (threshold <= 0.3 by check_vand_threshold)."""
    c = wp.clamp(c_v, 0.0, threshold)
    return mu * wp.exp(2.5 * c / (1.0 - (39.0 / 64.0) * c))


def concentration_np(vol_sat_sum: ArrayLike, vol_sum: ArrayLike) -> np.ndarray:
    """Float64 reference of concentration, eq. 3.40."""
    a = np.asarray(vol_sat_sum, np.float64)
    b = np.asarray(vol_sum, np.float64)
    safe = np.where(b > 0.0, b, 1.0)
    return np.where(b > 0.0, np.clip(a / safe, 0.0, 1.0), 0.0)


def vand_viscosity_np(mu: ArrayLike, c_v: ArrayLike, threshold: float = VAND_MAX) -> np.ndarray:
    """Float64 reference of vand_viscosity, eq. 3.42 (checks the threshold)."""
    c = np.clip(np.asarray(c_v, np.float64), 0.0, check_vand_threshold(threshold))
    return np.asarray(mu, np.float64) * np.exp(2.5 * c / (1.0 - 39.0 / 64.0 * c))


def volume_pair(t: Any) -> Any:
    @wp.func
    def volume_term(j: int, c: t.ctx, p: t.pair, a: t.acc) -> t.acc:
        """Stress-pass pair term: j's volume into both sums of eq. 3.40, a.vols = (all, yielded saturated
        sediment)."""
        a.vols += wp.vec2(p.vol_j, p.vol_j * p.jt[2] * c.yielded[j])
        return a

    return volume_term


def suspension_viscosity(t: Any) -> Any:
    @wp.func
    def vand_term(mu_s: float, y: float, nu_t: float, rho_i: float, row: t.row, a: t.acc) -> float:
        """Yielded sediment whose solids fraction is below the threshold takes Vand's viscosity (3.42) of the
        liquid's laminar + eddy viscosity (3.41: "mu the viscosity of eq. 3.14")."""
        c_s = solids_fraction(concentration(a.vols[1], a.vols[0]), row.porosity)
        if y > 0.5 and c_s < row.c_threshold:
            mu_s = vand_viscosity(row.mu_liquid + rho_i * nu_t, c_s, row.c_threshold)
        return mu_s

    return vand_term


def store_concentration(t: Any) -> Any:
    @wp.func
    def store_term(i: int, out: t.out, a: t.acc):
        out.conc[i] = concentration(a.vols[1], a.vols[0])

    return store_term


# c_v is an output of the stress pass that snapshots record: it travels with the particles and halos copy it
DECLARATION = Declaration(
    name="suspension",
    active=lambda plan: plan.suspension,
    reads_i=("phase",),
    reads_j=("pos", "phase", "yielded"),
    writes=("conc",),
    fields=(Field("conc", float, travels=True, halo=("post_stress",)),),
    snapshots=(Snapshot("concentration", "conc", lambda a, dim: a.astype(np.float64)),),
    stress=StressTerms(acc={"vols": wp.vec2}, pair=volume_pair, viscosity=suspension_viscosity,
                       store=store_concentration),
)

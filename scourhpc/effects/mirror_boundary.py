"""Mirror-pressure boundary particles (modified DBC; English et al. 2021), physics.boundary = "mdbc".

Why. Plain DBC walls (effects/boundary.py) integrate their own continuity equation, so a wall's density
remembers its history: a wall that starts dry (no fluid within 2h) and is then flowed over gains the density of
the whole arriving neighbourhood, and the fluid stands off until the wall's kernel sum is back near its dry
value. Measured in sediment_collapse2d at dx = 0.005: under the runout (x > 0.24 m) the floor's top-layer
pressure was 3-15 x lithostatic (15 kPa under a 4 cm deposit) and the sand rode 1.6 dx above the floor, out of
reach of its friction, so the deposit never came to rest (BENCHMARKS.md, "Does the deposit come to rest?").

What. Each wall particle takes the fluid pressure at its mirror point across the wall (the same mirror points as
the no-slip ghost velocity, kernels/walls.py wall_ghosts), extrapolated back to the particle:
p_w = p~(x_m) + grad p~ . (x_w - x_m), from the weighted least-squares linear fit (Wendland weights) of the
mobile particles' pressure around x_m. The fit is clamped, as the ghost velocity is, into the range of the
pressures it is fitted to widened by the hydrostatic head rho g . (x_w - x_m), so a thin film cannot extrapolate
a new extremum, and p_w >= 0 (a wall never pulls fluid onto itself). A wall with no fluid around its mirror point
(weight sum below DRY_WEIGHT) is at rest density. The wall density is the inverse of its row's Tait EOS
(eq. 3.6, effects/eos.py tait_density), and walls do not integrate continuity with this boundary. Not in the
paper (it uses DBC, section 3.2.2): the scenes that ask for it say why.
"""

from __future__ import annotations

import numpy as np
import warp as wp
from numpy.typing import ArrayLike

DRY_WEIGHT = wp.constant(0.05)  # sum_j V_j W(x_m - x_j) below this: no fluid at the mirror point (full support ~1)


@wp.func
def mirror_fit(s0: wp.vec2, sd: wp.vec3, sdd: wp.mat33, spd: wp.vec3, d_w: wp.vec3) -> float:
    """Value at d_w of the weighted linear fit p~ = p_bar + g . (d - d_bar) through the moments sum w (p, 1),
    sum w d, sum w d d^T, sum w p d (d in units of h, around the mirror point; s0[1] > 0)."""
    inv_w = 1.0 / s0[1]
    pb = s0[0] * inv_w
    db = sd * inv_w
    cov = sdd * inv_w - wp.outer(db, db) + wp.diag(wp.vec3(1.0e-4, 1.0e-4, 1.0e-4))
    g = wp.inverse(cov) * (spd * inv_w - pb * db)
    return pb + wp.dot(g, d_w - db)


@wp.func
def wall_pressure_value(s0: wp.vec2, sd: wp.vec3, sdd: wp.mat33, spd: wp.vec3, d_w: wp.vec3, p_lo: float,
                        p_hi: float, head: float) -> float:
    """p_w of the module docstring: the fit at the wall particle, clamped, >= 0; 0 for a dry wall."""
    if s0[1] < DRY_WEIGHT:
        return 0.0
    p = mirror_fit(s0, sd, sdd, spd, d_w)
    p = wp.min(wp.max(p, p_lo + wp.min(head, 0.0)), p_hi + wp.max(head, 0.0))
    return wp.max(p, 0.0)


def wall_pressure_np(x_m: ArrayLike, x_w: ArrayLike, xj: ArrayLike, pj: ArrayLike, wj: ArrayLike, h: float,
                     head: float) -> float:
    """Float64 reference of wall_pressure_value for one wall particle: xj, pj, wj are the fluid neighbours'
    positions, pressures and weights V_j W (x_m - x_j)."""
    xj, pj, wj = (np.asarray(a, np.float64) for a in (xj, pj, wj))
    if wj.sum() < 0.05:
        return 0.0
    d = (xj - np.asarray(x_m, np.float64)) / h
    wsum = wj.sum()
    pb = (wj * pj).sum() / wsum
    db = (wj[:, None] * d).sum(0) / wsum
    cov = (wj[:, None, None] * d[:, :, None] * d[:, None, :]).sum(0) / wsum - np.outer(db, db)
    cov += 1.0e-4 * np.eye(len(db))
    g = np.linalg.solve(cov, (wj[:, None] * pj[:, None] * d).sum(0) / wsum - pb * db)
    d_w = (np.asarray(x_w, np.float64) - np.asarray(x_m, np.float64)) / h
    p = pb + g @ (d_w - db)
    p = min(max(p, pj.min() + min(head, 0.0)), pj.max() + max(head, 0.0))
    return max(p, 0.0)

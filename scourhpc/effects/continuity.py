"""Continuity, eq. 3.4: d rho_i / dt = rho_i sum_j (m_j / rho_j) (u_i - u_j) . grad_i W_ij."""

from typing import Any

import numpy as np
import warp as wp

from scourhpc.effects.layer import Declaration


@wp.func
def continuity_pair(rho_i: float, vol_j: float, u_ij: wp.vec3, grad_w: wp.vec3) -> float:
    return rho_i * vol_j * wp.dot(u_ij, grad_w)


def continuity_np(rho_i, vol_j, u_ij, grad_w):
    return rho_i * np.sum(vol_j * np.sum(u_ij * grad_w, axis=-1))


def rate_pair(plan: Any, t: Any) -> Any:
    @wp.func
    def continuity_term(j: int, c: t.ctx, p: t.pair, a: t.acc) -> t.acc:
        a.drho += (1.0 - p.rigid) * continuity_pair(c.rho_i, p.vol_j, p.uij, p.gw)  # eq. 3.4
        return a

    return continuity_term


DECLARATION = Declaration(name="continuity", reads_i=("pos", "vel"), reads_j=("pos", "vel", "phase"),
                          writes=("drho",), rate_pair=rate_pair)

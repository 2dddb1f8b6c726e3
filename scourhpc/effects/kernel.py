"""Wendland C2 kernel, eq. 2.2: W(q) = a_d (1 - q/2)^4 (2q + 1), q = r/h, support 2h,
a_d = 7 / (4 pi h^2) in 2-D and 21 / (16 pi h^3) in 3-D."""

from __future__ import annotations

import math

import numpy as np
import warp as wp


def alpha_d(dim: int, h: float) -> float:
    if dim == 2:
        return 7.0 / (4.0 * math.pi * h * h)
    if dim == 3:
        return 21.0 / (16.0 * math.pi * h**3)
    raise ValueError(f"dim must be 2 or 3, got {dim}")


@wp.func
def wendland_w(q: float, ad: float) -> float:
    t = 1.0 - 0.5 * q
    t2 = t * t
    return ad * t2 * t2 * (2.0 * q + 1.0)


@wp.func
def wendland_f(q: float, ad: float, inv_h2: float) -> float:
    """F with grad_i W_ij = F x_ij (x_ij = x_i - x_j): dW/dr / r = -5 a_d (1 - q/2)^3 / h^2 (no 1/r)."""
    t = 1.0 - 0.5 * q
    return -5.0 * ad * t * t * t * inv_h2


def w_np(r: np.ndarray, h: float, dim: int) -> np.ndarray:
    q = np.asarray(r, dtype=np.float64) / h
    return np.where(q < 2.0, alpha_d(dim, h) * (1 - q / 2) ** 4 * (2 * q + 1), 0.0)


def grad_w_np(xij: np.ndarray, h: float, dim: int) -> np.ndarray:
    """grad_i W(x_i - x_j) for rows of x_ij (float64)."""
    r = np.linalg.norm(xij, axis=-1, keepdims=True)
    q = r / h
    f = np.where(q < 2.0, -5.0 * alpha_d(dim, h) * (1 - q / 2) ** 3 / h**2, 0.0)
    return f * xij

"""Time filters applied on the host when a record is written (gauges.nc's filtered wall-sensor traces)."""

from __future__ import annotations

import numpy as np


def moving_average(t: np.ndarray, y: np.ndarray, window: float) -> np.ndarray:
    """Centred moving average of y(t) over |t' - t| <= window / 2, NaN samples skipped (NaN where none)."""
    t = np.asarray(t, np.float64)
    y = np.asarray(y, np.float64)
    ok = np.isfinite(y)
    cs = np.concatenate([[0.0], np.cumsum(np.where(ok, y, 0.0))])
    cn = np.concatenate([[0], np.cumsum(ok)])
    eps = 1e-9 * max(window, 1e-30)
    lo = np.searchsorted(t, t - 0.5 * window - eps, "left")
    hi = np.searchsorted(t, t + 0.5 * window + eps, "right")
    cnt = cn[hi] - cn[lo]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(cnt > 0, (cs[hi] - cs[lo]) / np.maximum(cnt, 1), np.nan)

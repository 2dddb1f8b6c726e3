"""Water level on a vertical sample line from the SPH fractions on it (gauges.nc water_level, profiles.nc
free_surface): one function, three modes (scene key output.gauge_mode, issue 27).

The line's samples z (going up, evenly spaced) carry the kernel sums of sampling.py: fluid sum_j V_j W over liquid
+ sediment, sediment alone, and the wall fraction. Fluid and sediment are divided by the share of the support the
walls leave (1 - wall fraction; 0 inside walls), so they read ~1 in water next to a wall as well as in the bulk.

- "highest": the highest z where the fluid fraction crosses 1/2 (linear between samples). A splash sheet or a
  drop above the water is the reading when its fraction reaches 1/2.
- "column": the top of the continuous water column on the floor: going up from its first wet sample (fraction >= 1/2
  within a skin of 2h, the kernel support, above the floor top: where the support meets the floor the fraction
  dips below 1/2, down to ~0.1 on the floor at dx = 0.04 in dambreak3d's surge, as the wall-share correction falls
  short and the boundary particles hold the fluid off), the first z where the fluid fraction falls below 1/2. What
  lies above an air gap (splash, sheets, a jet) is not the water level.
- "depth": floor top + the integral of the fluid fraction along the line above the floor (volume per unit area: no
  threshold; splash counts as depth; a partly wet line reads its equivalent depth). On a wet floor the column's
  band within 2h of the floor (the wall's deficit, as for "column") counts as full.

The floor top is the top of the lowest solid layer the line crosses (floor_top, the wall fraction's 1/2 crossing).
A dry line reads the floor top in every mode; a line that meets no wall reads NaN when dry.
"""

from __future__ import annotations

import numpy as np

MODES = ("highest", "column", "depth")


def _cross(z: np.ndarray, f: np.ndarray, k: int, level: float) -> float:
    """Height where f crosses `level` between samples k (>= level) and k + 1 (< level), linear."""
    if k == len(f) - 1:
        return float(z[k])
    f0, f1 = f[k], f[k + 1]
    return float(z[k] + (z[k + 1] - z[k]) * (f0 - level) / (f0 - f1))


def crossing_height(z: np.ndarray, f: np.ndarray, level: float = 0.5) -> float:
    """Highest z where f crosses `level` from above (going up), linear between samples; NaN if f < level."""
    above = np.nonzero(f >= level)[0]
    if len(above) == 0:
        return float("nan")
    return _cross(z, f, int(above[-1]), level)


def floor_top(z: np.ndarray, f: np.ndarray, level: float = 0.5) -> float:
    """Top of the lowest solid layer: where f first drops below `level` going up from the first sample >= level
    (a tank's lid above is ignored); NaN if the line meets no wall."""
    inside = np.nonzero(f >= level)[0]
    if len(inside) == 0:
        return float("nan")
    k = int(inside[0])
    while k + 1 < len(f) and f[k + 1] >= level:
        k += 1
    return _cross(z, f, k, level)


def column_top(z: np.ndarray, f: np.ndarray, floor: float, level: float = 0.5, skin: float = 0.0) -> float:
    """Top of the continuous column on the floor: from the first sample >= `level` no higher than `skin` above
    `floor`, going up, the first z where f falls below `level` (linear); `floor` itself when no sample in that
    skin reaches `level` (dry). The skin spans the wall's deficit: where the kernel support meets the floor the
    fluid fraction stays below 1/2 over a band up to ~h thick, so a wet floor's first samples can read dry.
    Without a floor (NaN) the column starts at the lowest sample >= level (NaN if there is none)."""
    if np.isnan(floor):
        wet = np.nonzero(f >= level)[0]
        if len(wet) == 0:
            return float("nan")
        kw = int(wet[0])
    else:
        kw = _first_wet(z, f, floor, level, skin)[1]
        if kw is None:
            return float(floor)
    below = np.nonzero(f[kw:] < level)[0]
    if len(below) == 0:
        return float(z[-1])
    return _cross(z, f, kw + int(below[0]) - 1, level)


def _first_wet(z: np.ndarray, f: np.ndarray, floor: float, level: float, skin: float) -> tuple[int, int | None]:
    """(k0, kw): the first sample above `floor`, and the first sample >= `level` at most `skin` above it (at
    least k0 itself is looked at; None: none, the floor is dry)."""
    k0 = int(np.searchsorted(z, floor, side="right"))
    k1 = max(int(np.searchsorted(z, floor + skin, side="right")), k0 + 1)
    wet = np.nonzero(f[k0:k1] >= level)[0]
    return k0, (k0 + int(wet[0]) if len(wet) else None)


def integrated_depth(z: np.ndarray, f: np.ndarray, floor: float, skin: float = 0.0, level: float = 0.5) -> float:
    """`floor` + the integral of f (clipped at 0) from `floor` to the top of the line, f linear between samples
    and, below the first sample above the floor, equal to it (the samples inside the wall carry no fluid). On a wet
    floor (column_top above it) the column's samples within `skin` of the floor count as full (at least 1): the
    deficit there is the wall's (the kernel meets the wall; the boundary particles hold the fluid off), not air.
    Without a floor (NaN): the integral from the line's bottom, added to it, NaN where f is 0 throughout."""
    f = np.maximum(f, 0.0)
    if np.isnan(floor):
        if not np.any(f > 0):
            return float("nan")
        return float(z[0] + np.trapezoid(f, z))
    k0 = int(np.searchsorted(z, floor, side="right"))
    if k0 >= len(z):
        return float(floor)
    top = column_top(z, f, floor, level, skin)
    if top > floor:  # a wet floor: the column's part within the skin counts as full
        f = f.copy()
        f[k0:][z[k0:] < min(top, floor + skin)] = np.maximum(f[k0:][z[k0:] < min(top, floor + skin)], 1.0)
    return float(floor + f[k0] * (z[k0] - floor) + np.trapezoid(f[k0:], z[k0:]))


def water_level(z: np.ndarray, fluid: np.ndarray, floor: float, mode: str = "column", skin: float = 0.0) -> float:
    """The water level of one line under `mode` (MODES): fluid is the wall-corrected fluid fraction at z, floor the
    line's floor top (NaN: none), skin the near-floor band where "column" and "depth" look for the first wet
    sample (the recorders give 2h, the kernel support). A dry line reads the floor top."""
    if mode == "highest":
        h = crossing_height(z, fluid)
        return floor if np.isnan(h) else h
    if mode == "column":
        return column_top(z, fluid, floor, skin=skin)
    if mode == "depth":
        return integrated_depth(z, fluid, floor, skin)
    raise ValueError(f"gauge mode {mode!r}: use one of {', '.join(MODES)}")


def fractions(sums: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Kernel sums (..., 4: fluid, sediment, wall, pressure) -> wall-corrected fluid and sediment fractions, and
    the wall fraction. Next to a wall the support is half wall and the plain fluid fraction (~0.5 there) put a
    line on an end wall's face below its water; the share is 0 inside walls (free share < 1/4)."""
    free = 1.0 - sums[..., 2]
    share = np.where(free > 0.25, 1.0 / np.maximum(free, 0.25), 0.0)
    return (sums[..., 0] + sums[..., 1]) * share, sums[..., 1] * share, sums[..., 2]


def _crossing(z: np.ndarray, f: np.ndarray, k: np.ndarray, level: float) -> np.ndarray:
    """Height where f crosses `level` between samples k and k + 1 of each row (z[k] at the top sample), with
    crossing_height's arithmetic."""
    nz = len(z)
    rows = np.arange(len(f))
    k1 = np.minimum(k + 1, nz - 1)
    f0, f1 = f[rows, k], f[rows, k1]
    with np.errstate(divide="ignore", invalid="ignore"):
        mid = z[k] + (z[k1] - z[k]) * (f0 - level) / (f0 - f1)
    return np.where(k == nz - 1, z[k], mid)


def crossing_heights(z: np.ndarray, f: np.ndarray, level: float = 0.5) -> np.ndarray:
    """crossing_height of every row of f (n, nz): the highest crossing of `level`; NaN where f < level."""
    above = f >= level
    k = len(z) - 1 - np.argmax(above[:, ::-1], axis=1)
    return np.where(above.any(axis=1), _crossing(z, f, k, level), np.nan)


def floor_tops(z: np.ndarray, f: np.ndarray, level: float = 0.5) -> np.ndarray:
    """floor_top of every row of f (n, nz): the top of the lowest run of samples >= `level`."""
    inside = f >= level
    first = np.argmax(inside, axis=1)
    gap = ~inside & (np.arange(len(z))[None, :] > first[:, None])
    k = np.where(gap.any(axis=1), np.argmax(gap, axis=1) - 1, len(z) - 1)
    return np.where(inside.any(axis=1), _crossing(z, f, k, level), np.nan)


def column_levels(z: np.ndarray, sums: np.ndarray, mode: str = "column", skin: float = 0.0
                  ) -> tuple[np.ndarray, np.ndarray]:
    """(water level under `mode`, bed level) of lines (n_lines, len(z), 4) of kernel sums (`skin`: column_top's).
    The bed is the highest 1/2 crossing of the sediment fraction in every mode; dry lines give the floor top, NaN
    if no wall either. Floors, beds and "highest" are vectorised over the lines (a bed map has ~1e4-1e5)."""
    fluid, sed, wall = fractions(sums)
    floors = floor_tops(z, wall)
    if mode == "highest":
        surf = crossing_heights(z, fluid)
        surf = np.where(np.isnan(surf), floors, surf)
    else:
        surf = np.array([water_level(z, fluid[k], floors[k], mode, skin) for k in range(len(sums))])
    bed = crossing_heights(z, sed)
    bed = np.where(np.isnan(bed), floors, bed)
    return surf, bed

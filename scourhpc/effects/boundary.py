"""Dynamic boundary particles (DBC, Crespo et al. 2007; paper section 3.2.2): walls obey the continuity and
state equations like the fluid, but their position and velocity are prescribed. Table-driven, no branch:
the phase row's `mobile` factor (0 for walls) multiplies the velocity update, and `rho_min` (rho0 for walls)
keeps a wall from dropping below its rest density, which would pull fluid onto it."""

from __future__ import annotations

import warp as wp


@wp.func
def dbc_density(rho: wp.float64, rho_min: float) -> wp.float64:
    """The floor on the integrator's float64 density (kernels/integrate.py)."""
    return wp.max(rho, wp.float64(rho_min))

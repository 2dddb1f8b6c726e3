"""The per-run constants (`Sim`) and the per-phase table row (`PhaseRow`) that every pass reads: wp.structs
indexed by the particle's phase id (no per-phase branches, section 4). The passes themselves are generated per
effect plan in kernels/passes.py."""

from __future__ import annotations

import warp as wp


@wp.struct
class Sim:
    h: float
    inv_h: float
    inv_h2: float
    ad: float  # Wendland normalisation a_d
    support2: float  # (2h)^2
    eta2_delta: float  # 0.1 h^2 (eq. 3.17)
    eta2_av: float  # 0.01 h^2
    delta_h: float  # delta_d h (eq. 3.16)
    alpha: float  # artificial viscosity
    gravity: wp.vec3
    cs_delta2: float  # (C_s dx)^2 of the Smagorinsky model, eq. 3.14
    hold_len: float  # h / 2: the lever of the holding stress of resting sediment (effects/yield_dp.py)
    p_back: float  # background pressure p_b of the momentum equation (effects/pressure.py), with the plan's flag
    anchor_reach: float  # path length to a wall past which a plug floats (effects/plug_anchor.py)
    face: float  # dx^(dim-1): the face a particle shows the flow (effects/interface_traction.py)


@wp.struct
class PhaseRow:
    rho0: float
    b: float
    gamma: float
    c0: float
    mass: float
    mu: float
    mobile: float
    rho_min: float
    delta: float
    kind: int
    sed: float  # 1 for sediment rows (section 3.4)
    alpha_dp: float
    kappa_dp: float
    hbp_m: float
    hbp_n: float
    b_pore: float
    gamma_pore: float
    darcy: float
    c_threshold: float
    mu_liquid: float
    les: float
    skel_floor: float  # 1: the skeleton carries no tension, p >= p_pw (sediment with the yield criterion)
    b_floor: float  # B of that floor's pore pressure (0 for dry sediment: p >= 0)
    mu_max: float  # cap of the apparent viscosity (effects/rheology.py); 1e30 = none
    porosity: float  # n_r: the solids fraction of eq. 3.40 (effects/suspension.py)

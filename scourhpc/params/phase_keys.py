"""Keys of a [phases.<name>] table (section 3.4 for the sediment ones), in the order they are checked."""

from __future__ import annotations

from scourhpc.params.core import NON_NEGATIVE, POSITIVE, REQUIRED, Param, Range

VAND_MAX = 0.3  # upper validity limit of Vand's law, eq. 3.42: the bound and default of suspension_threshold

PHASE: list[Param] = [
    Param("phases.*.kind", str, REQUIRED, "", "liquid or sediment (walls are added by the builder)", "Phase.kind",
          choices=("liquid", "sediment"), sweep=False),
    Param("phases.*.rho0", float, REQUIRED, "kg m-3", "reference density (saturated density for sediment)",
          "Phase.rho0", POSITIVE, column="rho0", eq="eq. 3.6"),
    Param("phases.*.viscosity", float, REQUIRED, "Pa s", "dynamic viscosity mu (the HBP consistency for sediment)",
          "Phase.viscosity", NON_NEGATIVE, column="mu", eq="eqs. 3.12, 3.35"),
    Param("phases.*.gamma", float, 7.0, "1", "polytropic index of the Tait equation of state", "Phase.gamma",
          Range(1.0, 7.0, say="the polytropic index must lie in [1, 7]"), column="gamma", eq="eq. 3.6"),
    Param("phases.*.c0", float, None, "m s-1", "speed of sound; \"auto\": 10 u_max (scene.max_velocity)",
          "Phase.c0", Range(0.0, lo_open=True, say="the speed of sound must be > 0"), words=("auto",),
          say_words="give a speed in m/s or \"auto\" (eq. 3.8)", column="c0", eq="eq. 3.8"),
    Param("phases.*.cohesion", float, 0.0, "Pa", "cohesion c of the Mohr-Coulomb fit", "Phase.cohesion",
          NON_NEGATIVE, column="alpha_dp, kappa_dp", only="sediment", alias="c", eq="eq. 3.29"),
    Param("phases.*.yield_stress", float, None, "Pa", "constant yield stress tau_y instead of Drucker-Prager "
          "(HBP/Bingham benchmarks); none = from cohesion and friction_angle", "Phase.yield_stress",
          Range(0.0, say="must be >= 0 Pa"), column="kappa_dp", only="sediment", eq="eq. 3.35"),
    Param("phases.*.friction_angle", float, 30.0, "degree", "internal friction angle phi", "Phase.friction_angle",
          Range(0.0, 90.0, True, True, say="must lie in (0, 90) deg"), column="alpha_dp, kappa_dp",
          only="sediment", eq="eq. 3.29"),
    Param("phases.*.yield_fit", str, "compression", "", "Drucker-Prager cone fitted to Mohr-Coulomb in triaxial "
          "compression or plane strain", "Phase.yield_fit", choices=("compression", "plane_strain"),
          column="alpha_dp, kappa_dp", only="sediment", eq="eq. 3.29"),
    Param("phases.*.hbp_m", float, 100.0, "s", "Papanastasiou exponential growth m", "Phase.hbp_m", POSITIVE,
          column="hbp_m", only="sediment", alias="m", eq="eq. 3.35"),
    Param("phases.*.hbp_n", float, 1.0, "1", "Herschel-Bulkley power-law index n", "Phase.hbp_n", POSITIVE,
          column="hbp_n", only="sediment", alias="n", eq="eq. 3.35"),
    Param("phases.*.max_viscosity", float, None, "Pa s", "cap mu_max of the apparent viscosity; none = uncapped",
          "Phase.max_viscosity", Range(0.0, lo_open=True, say="the cap of the apparent viscosity must be > 0 Pa s "
                                       "(or remove the key for no cap)"),
          column="mu_max", only="sediment", eq="eq. 3.35"),
    Param("phases.*.porosity", float, 0.4, "1", "porosity n_r", "Phase.porosity", Range(0.0, 1.0, True, True),
          column="porosity", only="sediment", eq="eqs. 3.37, 3.40"),
    Param("phases.*.permeability", float, 0.0, "m s-1", "hydraulic conductivity k; 0 = from d50",
          "Phase.permeability", NON_NEGATIVE, column="darcy", only="sediment", eq="eq. 3.37"),
    Param("phases.*.d50", float, 0.0, "m", "median grain size, for the permeability correlation", "Phase.d50",
          NON_NEGATIVE, column="darcy", only="sediment", eq="eq. 3.37"),
    Param("phases.*.suspension_threshold", float, VAND_MAX, "1", "volume fraction c_v up to which Vand's law "
          "applies", "Phase.suspension_threshold",
          Range(0.0, VAND_MAX, lo_open=True,
                say=f"must lie in (0, {VAND_MAX}], the validity range of Vand's law (eq. 3.42)"),
          column="c_threshold", only="sediment", eq="eq. 3.42"),
    Param("phases.*.saturated", bool, True, "", "false: drained sand above the water table, no pore water: p_pw = 0 "
          "(the skeleton carries the whole load, eq. 3.31 with p_pw = 0) and no Darcy seepage "
          "(effects/wetting.py)", "Phase.saturated", column="b_pore, darcy", only="sediment", sweep=False,
          eq="eqs. 3.31-3.33"),
    Param("phases.*.wets_to", str, "", "", "the saturated sediment phase a particle of this drained phase becomes "
          "once liquid reaches its kernel support (same rho0, c0, gamma); \"\" = stays drained",
          "Phase.wets_to", column="wet_phase", only="sediment", sweep=False),
]

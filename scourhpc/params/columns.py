"""The phase table's columns (scourhpc/phases.py), in PhaseRow field order (kernels/rows.py builds the
wp.struct from this list, so its order is the struct's layout)."""

from __future__ import annotations

from scourhpc.params.core import Column
from scourhpc.params.phase_keys import VAND_MAX

NO_CAP = 1.0e30  # mu_max of a row without a cap

COLUMNS: list[Column] = [
    Column("rho0", "rho0", float, 0.0, "reference density", "kg m-3", key="rho0", eq="eq. 3.6"),
    Column("b", "B", float, 0.0, "Tait stiffness B = c0^2 rho0 / gamma", "Pa", eq="eq. 3.7"),
    Column("gamma", "gamma", float, 7.0, "polytropic index", key="gamma", eq="eq. 3.6"),
    Column("c0", "c0", float, 0.0, "speed of sound", "m s-1", key="c0", eq="eq. 3.8"),
    Column("mass", "mass", float, 0.0, "particle mass rho0 dx^dim", "kg"),
    Column("mu", "mu", float, 0.0, "dynamic viscosity (HBP consistency for sediment)", "Pa s", key="viscosity",
           eq="eqs. 3.12, 3.35"),
    Column("mobile", "mobile", float, 1.0, "1 = integrated, 0 = wall (prescribed motion)"),
    Column("rho_min", "rho_min", float, 0.0, "density floor: walls never drop below rho0", "kg m-3"),
    Column("delta", "delta", float, 1.0, "1 where delta-SPH applies (fluid phases), 0 for walls", eq="eq. 3.16"),
    Column("kind", "kind", int, 0, "0 liquid, 1 sediment, 2 wall"),
    Column("sed", "sed", float, 0.0, "1 for sediment rows: selects the sediment law, no branch", eq="section 3.4"),
    Column("alpha_dp", "alpha_dp", float, 0.0, "Drucker-Prager alpha (0 with a constant yield stress)",
           eq="eq. 3.29"),
    Column("kappa_dp", "kappa_dp", float, 0.0, "Drucker-Prager kappa (or the constant yield stress)", "Pa",
           eq="eq. 3.29"),
    Column("hbp_m", "hbp_m", float, 0.0, "Papanastasiou m", "s", key="hbp_m", eq="eq. 3.35"),
    Column("hbp_n", "hbp_n", float, 1.0, "power-law index n", key="hbp_n", eq="eq. 3.35"),
    Column("b_pore", "b_pore", float, 0.0, "B of the pore water", "Pa", eq="eq. 3.34"),
    Column("gamma_pore", "gamma_pore", float, 7.0, "gamma of the pore water", eq="eq. 3.34"),
    Column("darcy", "darcy", float, 0.0, "Darcy coefficient K", "s-1", eq="eq. 3.37"),
    Column("c_threshold", "c_threshold", float, VAND_MAX, "c_v up to which Vand's law applies",
           key="suspension_threshold", eq="eq. 3.42"),
    Column("mu_liquid", "mu_liquid", float, 0.0, "the liquid viscosity Vand's law multiplies", "Pa s",
           eq="eq. 3.41"),
    Column("les", "les", float, 0.0, "1 for liquid rows (LES applies to the liquid)", eq="section 3.3.1"),
    Column("skel_floor", "", float, 0.0, "1: the skeleton carries no tension, p >= p_pw (sediment with the yield "
           "criterion; from the effect plan)"),
    Column("b_floor", "", float, 0.0, "B of that floor's pore pressure (0 for dry sediment: p >= 0; from the plan)",
           "Pa"),
    Column("mu_max", "mu_max", float, NO_CAP, f"cap of the apparent viscosity; {NO_CAP:g} = none", "Pa s",
           key="max_viscosity", eq="eq. 3.35"),
    Column("porosity", "porosity", float, 0.0, "n_r: the solids fraction of eq. 3.40 (0 for a dry scene)",
           key="porosity", eq="eq. 3.40"),
    Column("wet_phase", "wet_phase", int, -1, "the saturated phase a drained sediment row becomes when wetted; -1 = "
           "none (effects/wetting.py)"),
]

ROW_FIELDS: list[Column] = [c for c in COLUMNS if c.row]  # the PhaseRow struct, in order
TABLE_COLUMNS: list[Column] = [c for c in COLUMNS if c.table]  # the PhaseTable's per-row arrays

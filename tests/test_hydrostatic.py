"""hydrostatic2d: a column at rest stays at rest with hydrostatic pressure (FORMULAS.md section 4)."""

from references import assert_scene_mass

from scourhpc.scene import load_scene
from scourhpc.solver import Solver


def test_hydrostatic_column_settles(tmp_path):
    scene = load_scene("hydrostatic2d", ["scene.dx=0.02", "scene.end_time=0.5"])
    s = Solver(scene, "cpu")
    info = s.run(tmp_path / "run", progress=False)
    assert info["status"] == "completed"
    h = s.state.host()
    water = h["phase"] == 0
    y = h["position"][water, 1]
    bottom = y < y.min() + 0.5 * scene.dx
    H = 0.4
    p_ref = 1000.0 * 9.81 * (H - 0.5 * scene.dx)  # the lowest layer sits dx/2 above the bed
    p_bed = h["pressure"][water][bottom].mean()
    assert abs(p_bed - p_ref) / p_ref < 0.02, (p_bed, p_ref)
    # mid-depth probe (Shepard interpolation, full support) against rho g (H - y)
    import xarray as xr

    ds = xr.open_dataset(tmp_path / "run" / "gauges.nc")
    p_mid = float(ds.pressure.sel(probe="mid_depth").isel(time=-1))
    assert abs(p_mid - 1000 * 9.81 * 0.2) / (1000 * 9.81 * 0.2) < 0.02
    level = float(ds.water_level.isel(time=-1, gauge=0))
    assert abs(level - H) < 0.5 * scene.dx
    assert_scene_mass(info, scene)
    # kinetic energy bounded: velocities stay far below the gravity-wave speed sqrt(gH) ~ 2 m/s
    assert info["diagnostics"]["max_speed"] < 0.02
    assert info["diagnostics"]["kinetic_energy"] < 1e-3
    assert abs(y.max() - (H - 0.5 * scene.dx)) < 0.1 * scene.dx


def test_initial_lattice_has_the_volumes_of_its_densities():
    """build.settle_offsets: each fluid cell is dx rho0 / rho tall, so m / rho is the volume the particle fills:
    the lowest particle sits dx rho0 / (2 rho) above the floor and neighbours in a column are the mean of their
    two cell heights apart. Walls stay on the lattice."""
    import numpy as np

    from scourhpc.build import build_particles
    from scourhpc.model import Model

    scene = load_scene("hydrostatic2d", ["scene.dx=0.02"])
    table = Model(scene, "cpu").table
    p = build_particles(scene, table)
    fluid = p.phase != table.wall_index
    dx = scene.dx
    ratio = table.rho0[p.phase] / p.density
    assert ratio[fluid].min() < 0.998  # the column is compressible enough for the shift to matter
    for x in np.unique(p.position[fluid, 0]):
        k = np.nonzero(fluid & (p.position[:, 0] == x))[0]
        k = k[np.argsort(p.position[k, 1])]
        y, r = p.position[k, 1], ratio[k]
        assert abs(y[0] - 0.5 * dx * r[0]) < 1e-12
        assert np.allclose(np.diff(y), 0.5 * dx * (r[1:] + r[:-1]), rtol=0, atol=1e-12)
    q = p.position[~fluid] / dx - 0.5
    assert np.allclose(q, np.round(q), rtol=0, atol=1e-9)

"""Sediment effects (eqs. 3.27-3.42): Warp functions against float64 numpy references, plus physical properties:
Drucker-Prager strength and yield flag, pore/skeleton pressure, HBP rheology limits, Darcy seepage drag, Vand."""

import math

import numpy as np
import pytest
import warp as wp

from scourhpc.effects import eos, kernel, pore_pressure, rheology, seepage, suspension, yield_dp

DEV = "cpu"
RNG = np.random.default_rng(7)


def f32(a):
    """Inputs as the Warp kernels see them, back in float64 for the references."""
    return np.asarray(a, np.float64).astype(np.float32).astype(np.float64)


def arr(a, dtype=float):
    return wp.array(np.asarray(a, np.float32), dtype=dtype, device=DEV)


# --- Warp wrappers -------------------------------------------------------------------------------------------------

@wp.kernel
def _k_yield(alpha: float, kappa: float, p: wp.array(dtype=float), mu: wp.array(dtype=float),
             ii: wp.array(dtype=float), tau: wp.array(dtype=float), flag: wp.array(dtype=float)):
    i = wp.tid()
    tau[i] = yield_dp.yield_strength(alpha, kappa, p[i])
    flag[i] = yield_dp.is_yielded(tau[i], mu[i], ii[i])


@wp.kernel
def _k_flag(tau: wp.array(dtype=float), mu: wp.array(dtype=float), ii: wp.array(dtype=float),
            flag: wp.array(dtype=float)):
    i = wp.tid()
    flag[i] = yield_dp.is_yielded(tau[i], mu[i], ii[i])


@wp.kernel
def _k_pore(rho: wp.array(dtype=float), p_t: wp.array(dtype=float), rho0: float, b: float, gamma: float,
            p_pw: wp.array(dtype=float), p_eff: wp.array(dtype=float)):
    i = wp.tid()
    p_pw[i] = pore_pressure.pore_pressure(rho[i], rho0, b, gamma)
    p_eff[i] = pore_pressure.effective_pressure(p_t[i], p_pw[i])


@wp.kernel
def _k_hbp(tau_y: wp.array(dtype=float), mu: wp.array(dtype=float), m: wp.array(dtype=float),
           n: wp.array(dtype=float), ii: wp.array(dtype=float), f1: wp.array(dtype=float),
           mu_eff: wp.array(dtype=float)):
    i = wp.tid()
    f1[i] = rheology.hbp_f1(tau_y[i], mu[i], m[i], n[i], ii[i])
    mu_eff[i] = rheology.hbp_viscosity(tau_y[i], mu[i], m[i], n[i], ii[i])


@wp.kernel
def _k_seepage(x: wp.array(dtype=wp.vec3), u: wp.array(dtype=wp.vec3), m: wp.array(dtype=float),
               rho: wp.array(dtype=float), k_i: float, h: float, ad: float, n: int, out: wp.array(dtype=wp.vec3)):
    # particle 0 is the sediment particle i, 1..n-1 its neighbours; brute-force sum as in an interaction pass
    acc = wp.vec3(0.0, 0.0, 0.0)
    for j in range(1, n):
        xij = x[0] - x[j]
        r2 = wp.dot(xij, xij)
        q = wp.sqrt(r2) / h
        if q < 2.0:
            w = kernel.wendland_w(q, ad)
            acc += seepage.seepage_pair(m[j], rho[0], rho[j], k_i, u[0] - u[j], xij, r2, h * h, w)
    out[0] = acc


@wp.kernel
def _k_susp(mu: float, c: wp.array(dtype=float), thr: float, a: wp.array(dtype=float), b: wp.array(dtype=float),
            vis: wp.array(dtype=float), conc: wp.array(dtype=float)):
    i = wp.tid()
    vis[i] = suspension.vand_viscosity(mu, c[i], thr)
    conc[i] = suspension.concentration(a[i], b[i])


def run_yield(alpha, kappa, p, mu, ii):
    n = len(p)
    tau, flag = wp.zeros(n, dtype=float, device=DEV), wp.zeros(n, dtype=float, device=DEV)
    wp.launch(_k_yield, n, inputs=[alpha, kappa, arr(p), arr(mu), arr(ii)], outputs=[tau, flag], device=DEV)
    return tau.numpy().astype(np.float64), flag.numpy()


def run_flag(tau, mu, ii):
    out = wp.zeros(len(tau), dtype=float, device=DEV)
    wp.launch(_k_flag, len(tau), inputs=[arr(tau), arr(mu), arr(ii)], outputs=[out], device=DEV)
    return out.numpy()


def run_hbp(tau_y, mu, m, n, ii):
    k = len(ii)
    cols = [np.broadcast_to(np.asarray(v, np.float64), (k,)) for v in (tau_y, mu, m, n, ii)]
    f1, me = wp.zeros(k, dtype=float, device=DEV), wp.zeros(k, dtype=float, device=DEV)
    wp.launch(_k_hbp, k, inputs=[arr(c) for c in cols], outputs=[f1, me], device=DEV)
    return f1.numpy().astype(np.float64), me.numpy().astype(np.float64)


def run_seepage(x, u, m, rho, k_i, h, dim):
    out = wp.zeros(1, dtype=wp.vec3, device=DEV)
    wp.launch(_k_seepage, 1, inputs=[arr(x, wp.vec3), arr(u, wp.vec3), arr(m), arr(rho), k_i, h,
                                     kernel.alpha_d(dim, h), len(x)], outputs=[out], device=DEV)
    return out.numpy()[0].astype(np.float64)


def run_susp(mu, c, thr, a=None, b=None):
    k = len(c)
    a = np.zeros(k) if a is None else a
    b = np.ones(k) if b is None else b
    vis, conc = wp.zeros(k, dtype=float, device=DEV), wp.zeros(k, dtype=float, device=DEV)
    wp.launch(_k_susp, k, inputs=[mu, arr(c), thr, arr(a), arr(b)], outputs=[vis, conc], device=DEV)
    return vis.numpy().astype(np.float64), conc.numpy().astype(np.float64)


# --- Drucker-Prager, eqs. 3.28-3.30 -----------------------------------------------------------------------------

def test_dp_alpha_kappa_hand_values():
    alpha, kappa = yield_dp.dp_alpha_kappa(30.0, 100.0)
    assert alpha == pytest.approx(-2 * math.sqrt(3) * 0.5 / 2.5, rel=1e-12)
    assert alpha == pytest.approx(-0.69282032, rel=1e-8)
    assert kappa == pytest.approx(120.0, rel=1e-12)
    a0, k0 = yield_dp.dp_alpha_kappa(0.0, 30.0)  # frictionless: pure cohesion, kappa = 2 c / sqrt(3)
    assert a0 == 0.0 and k0 == pytest.approx(2 * 30.0 / math.sqrt(3), rel=1e-12)
    assert yield_dp.dp_alpha_kappa(19.8, 0.0)[1] == 0.0
    with pytest.raises(ValueError):
        yield_dp.dp_alpha_kappa(95.0, 0.0)
    with pytest.raises(ValueError):
        yield_dp.dp_alpha_kappa(30.0, -1.0)


def test_dp_plane_strain_fit_hand_values():
    alpha, kappa = yield_dp.dp_alpha_kappa_plane_strain(30.0, 100.0)  # tan 30 = 1/sqrt(3): sqrt(9 + 4) = sqrt(13)
    assert alpha == pytest.approx(-math.sqrt(3.0) / math.sqrt(13.0), rel=1e-12)
    assert alpha == pytest.approx(-0.48038446, rel=1e-8)
    assert kappa == pytest.approx(300.0 / math.sqrt(13.0), rel=1e-12)
    a19, _ = yield_dp.dp_alpha_kappa_plane_strain(19.8, 0.0)  # the collapse's sand: a friction of 18.4 deg
    assert math.degrees(math.atan(-a19)) == pytest.approx(18.389, abs=1e-3)
    assert abs(a19) < abs(yield_dp.dp_alpha_kappa(19.8, 0.0)[0])  # inside the compression cone of eq. 3.29
    with pytest.raises(ValueError):
        yield_dp.dp_alpha_kappa_plane_strain(90.0, 0.0)


def test_yield_fit_selects_the_table_constants():
    from scourhpc.phases import build_table
    from scourhpc.scene import SceneError, load_scene

    t = build_table(load_scene("sediment_collapse2d", ["phases.sand.yield_fit=\"plane_strain\""]))
    assert t.alpha_dp[0] == pytest.approx(yield_dp.dp_alpha_kappa_plane_strain(19.8, 0.0)[0], rel=1e-6)
    t = build_table(load_scene("sediment_collapse2d", ["phases.sand.yield_fit=\"compression\""]))
    assert t.alpha_dp[0] == pytest.approx(yield_dp.dp_alpha_kappa(19.8, 0.0)[0], rel=1e-6)
    with pytest.raises(SceneError, match="phases.sand.yield_fit"):
        load_scene("sediment_collapse2d", ["phases.sand.yield_fit=\"cone\""])


def test_yield_strength_matches_numpy_and_clamps_tension():
    alpha, kappa = yield_dp.dp_alpha_kappa(31.0, 100.0)
    p = RNG.uniform(-2e3, 2e4, 400)
    mu = RNG.uniform(1.0, 5e3, 400)
    ii = 10 ** RNG.uniform(-6, 2, 400)
    tau, flag = run_yield(alpha, kappa, p, mu, ii)
    ref = yield_dp.yield_strength_np(f32(alpha), f32(kappa), f32(p))
    assert np.allclose(tau, ref, rtol=1e-5, atol=1e-4)
    assert tau[p > 0] == pytest.approx(-alpha * p[p > 0] + kappa, rel=1e-5)
    # tension: the friction part vanishes, the cohesion stays, never negative
    assert np.allclose(tau[p < 0], kappa, rtol=1e-6)
    t0, _ = run_yield(*yield_dp.dp_alpha_kappa(31.0, 0.0), np.array([-5e3, -1.0, 0.0]), np.ones(3), np.ones(3))
    assert np.all(t0 == 0.0)
    # away from the criterion (1e-3 margin) the flag agrees with the float64 reference
    crit = 2 * mu * np.sqrt(ii)
    clear = np.abs(tau / crit - 1) > 1e-3
    assert clear.sum() > 300 and 0 < flag.sum() < len(flag)
    assert np.array_equal(flag[clear], yield_dp.is_yielded_np(ref, mu, ii)[clear])


def test_yield_flag_flips_at_the_criterion():
    # tau_y = 2 Pa, mu = 0.5 Pa s: 2 mu sqrt(II_D) = tau_y at II_D = 4 s^-2 exactly (eq. 3.30, strict)
    ii = np.array([4.0 * (1 - 1e-5), 4.0, 4.0 * (1 + 1e-5), 0.0, 1e3])
    tau, mu = np.full(5, 2.0), np.full(5, 0.5)
    expect = np.array([0.0, 0.0, 1.0, 0.0, 1.0])
    assert np.array_equal(run_flag(tau, mu, ii), expect)
    assert np.array_equal(yield_dp.is_yielded_np(tau, mu, ii), expect)
    # with a zero strength any shearing yields, a sediment at rest does not
    assert np.array_equal(run_flag(np.zeros(2), np.ones(2), np.array([0.0, 1e-8])), [0.0, 1.0])


# --- pore and skeleton pressure, eqs. 3.31-3.34 -----------------------------------------------------------------

def test_pore_pressure_matches_numpy_and_vanishes_at_rest():
    rho0_w, c0_w, g_w = 1000.0, 40.0, 7.0
    rho0_s = 1540.0
    b_w = pore_pressure.pore_b(rho0_w, c0_w, g_w)
    assert b_w == pytest.approx(c0_w**2 * rho0_w / g_w)
    rho = np.r_[rho0_s, rho0_s * RNG.uniform(0.97, 1.03, 199)]
    b_s = eos.tait_b(rho0_s, 40.0, 7.0)
    p_t = eos.tait_pressure_np(rho, rho0_s, b_s, 7.0)
    n = len(rho)
    p_pw, p_eff = wp.zeros(n, dtype=float, device=DEV), wp.zeros(n, dtype=float, device=DEV)
    wp.launch(_k_pore, n, inputs=[arr(rho), arr(p_t), rho0_s, b_w, g_w], outputs=[p_pw, p_eff], device=DEV)
    ref_pw = pore_pressure.pore_pressure_np(f32(rho), rho0_s, b_w, g_w)
    assert np.allclose(p_pw.numpy(), ref_pw, rtol=1e-5, atol=1e-5 * b_w)
    assert p_pw.numpy()[0] == 0.0
    ref_eff = pore_pressure.effective_pressure_np(f32(p_t), ref_pw)
    assert np.allclose(p_eff.numpy(), ref_eff, rtol=1e-5, atol=1e-5 * b_s)
    # the skeleton carries the part of the total stress above the pore water's share: same sign as compression
    # when the sediment's stiffness exceeds the water's (b_s > b_w), zero at rest
    comp = rho > rho0_s
    assert np.all(ref_eff[comp] > 0) and np.all(ref_eff[~comp & (rho < rho0_s)] < 0)
    assert ref_eff[0] == 0.0


# --- HBP rheology, eq. 3.35 -------------------------------------------------------------------------------------

def test_hbp_matches_numpy_on_random_inputs():
    k = 600
    tau_y = RNG.uniform(0.0, 500.0, k)
    mu = 10 ** RNG.uniform(-3, 3, k)
    m = 10 ** RNG.uniform(-1, 4, k)
    n = RNG.uniform(0.4, 1.6, k)
    ii = np.r_[0.0, 10 ** RNG.uniform(-16, 4, k - 1)]
    f1, me = run_hbp(tau_y, mu, m, n, ii)
    ref = rheology.hbp_f1_np(f32(tau_y), f32(mu), f32(m), f32(n), f32(ii))
    assert np.all(np.isfinite(f1))
    assert np.allclose(f1, ref, rtol=1e-5, atol=0)
    assert np.allclose(me, 0.5 * ref, rtol=1e-5, atol=0)


def test_hbp_newtonian_limit():
    ii = np.r_[0.0, 10 ** np.linspace(-12, 4, 30)]
    _, me = run_hbp(0.0, 0.37, 10.0, 1.0, ii)
    assert np.allclose(me, 0.37, rtol=1e-6)  # tau = 2 mu eps, eq. 3.13
    assert np.allclose(rheology.hbp_viscosity_np(0.0, 0.37, 10.0, 1.0, ii), 0.37, rtol=1e-15)


@pytest.mark.parametrize("n", [0.6, 1.0, 1.2])
def test_hbp_tends_to_herschel_bulkley_for_large_m(n):
    tau_y, mu = 120.0, 3.0
    ii = 10 ** np.linspace(-4, 2, 25)  # m sqrt(II_D) >= 1e4: exp(-m s) underflows
    hb = tau_y / np.sqrt(ii) + 2 * mu * np.abs(4 * ii) ** ((n - 1) / 2)
    f1, _ = run_hbp(tau_y, mu, 1e6, n, ii)
    assert np.allclose(f1, hb, rtol=1e-5)
    assert np.allclose(rheology.hbp_f1_np(tau_y, mu, 1e6, n, ii), hb, rtol=1e-12)


def test_hbp_bingham_at_n_one():
    tau_y, mu, m = 80.0, 2.0, 10.0
    ii = 10 ** np.linspace(-8, 3, 40)
    s = np.sqrt(ii)
    bingham = tau_y * (1 - np.exp(-m * s)) / s + 2 * mu
    f1, _ = run_hbp(tau_y, mu, m, 1.0, ii)
    assert np.allclose(f1, bingham, rtol=1e-5)
    assert np.allclose(rheology.hbp_f1_np(tau_y, mu, m, 1.0, ii), bingham, rtol=1e-9)


@pytest.mark.parametrize("n", [0.5, 1.0, 1.2])
def test_hbp_zero_strain_rate_is_finite_and_continuous(n):
    tau_y, mu, m = 100.0, 5.0, 10.0
    f0, _ = run_hbp(tau_y, mu, m, n, np.array([0.0]))
    floor = 2 * mu * (4e-12) ** ((n - 1) / 2) if n < 1 else (2 * mu if n == 1 else 0.0)
    assert np.isfinite(f0[0]) and f0[0] == pytest.approx(tau_y * m + floor, rel=1e-6)
    # approaching zero: the yield part tends to |tau_y| m, the power-law part to its (floored) value at 0
    iis = np.array([1e-8, 1e-12, 1e-16, 1e-20])
    fy, _ = run_hbp(tau_y, 0.0, m, n, iis)
    assert np.all(np.diff(fy) > 0) and fy[-1] == pytest.approx(tau_y * m, rel=1e-6)
    ft, _ = run_hbp(tau_y, mu, m, n, iis)
    assert np.allclose(ft, rheology.hbp_f1_np(tau_y, mu, m, n, f32(iis)), rtol=1e-5)
    if n > 1:  # (4 II_D)^((n-1)/2) -> 0 slowly (0.11 of 2 mu at II_D = 1e-20 for n = 1.2): approach from above
        assert np.all(np.diff(ft - f0[0]) < 0) and np.all(ft > f0[0])
    else:  # n = 1 exact, n < 1 at the floor already below II_D = 1e-12
        assert ft[-1] == pytest.approx(f0[0], rel=1e-6)
    # m s across the series switch (0.25): the Warp value follows expm1 on both sides, no jump
    s = 0.25 / m * np.array([0.5, 0.9, 0.999, 1.0, 1.001, 1.1, 2.0])
    f1, _ = run_hbp(tau_y, 0.0, m, n, s**2)
    exact = tau_y * -np.expm1(-m * f32(s**2) ** 0.5) / f32(s**2) ** 0.5
    assert np.allclose(f1, exact, rtol=2e-6)
    # nothing blows up at zero for any n, m, tau_y (no NaN from 0/0 or 0^negative)
    grid = np.array(np.meshgrid([0.0, 50.0], [0.0, 1e-3, 1e3], [0.0, 10.0, 1e6], [0.2, 0.5, 1.0, 1.5])).reshape(4, -1)
    fz, _ = run_hbp(*grid, np.zeros(grid.shape[1]))
    assert np.all(np.isfinite(fz))


@pytest.mark.parametrize("n", [0.5, 1.0, 1.2, 1.5])
@pytest.mark.parametrize("m", [10.0, 1e3])
def test_hbp_shear_stress_grows_with_strain_rate(n, m):
    # sqrt(J2) = f1 sqrt(II_D) (tau = f1 eps, eqs. 3.23, 3.26) must increase with the strain rate
    ii = 10 ** np.linspace(-14, 4, 73)
    f1, _ = run_hbp(100.0, 2.0, m, n, ii)
    stress = f1 * np.sqrt(ii)
    assert np.all(np.diff(stress) > 0)
    ref = rheology.hbp_f1_np(100.0, 2.0, m, n, ii) * np.sqrt(ii)
    assert np.all(np.diff(ref) > 0)
    assert stress[-1] > 100.0  # beyond the yield stress at high rates


# --- seepage, eqs. 3.36-3.39 ------------------------------------------------------------------------------------

def test_darcy_k_and_kozeny_carman_hand_values():
    assert seepage.darcy_k(0.4, 1000.0, 9.81, 0.01) == pytest.approx(0.4 * 9810 / 0.01, rel=1e-12)
    # d50 = 1 mm, n = 0.4: k = 9.81e6 * 1e-6 * 0.064 / (180 * 0.36) = 9.6889e-3 m/s (coarse sand)
    assert seepage.permeability_from_d50(1e-3, 0.4) == pytest.approx(9.81 * 0.064 / 64.8, rel=1e-12)
    assert seepage.permeability_from_d50(2e-3, 0.4) == pytest.approx(4 * seepage.permeability_from_d50(1e-3, 0.4))
    for bad in [(0.0, 1000.0, 9.81, 0.01), (0.4, 1000.0, 9.81, 0.0)]:
        with pytest.raises(ValueError):
            seepage.darcy_k(*bad)
    with pytest.raises(ValueError):
        seepage.permeability_from_d50(1e-3, 1.0)


def _cloud(kind, dx, h, dim, rng):
    if kind == "lattice":
        k = np.arange(-3, 4) * dx
        g = np.stack(np.meshgrid(k, k, indexing="ij"), -1).reshape(-1, 2)
        pts = g[np.any(g != 0, axis=1)] + rng.uniform(-0.1, 0.1, (len(g) - 1, 2)) * dx
    elif kind == "below":  # i on top of a water/sediment layer
        k = np.arange(-3, 4) * dx
        g = np.stack(np.meshgrid(k, -np.arange(1, 4) * dx, indexing="ij"), -1).reshape(-1, 2)
        pts = g
    elif kind == "ring":
        a = np.linspace(0, 2 * np.pi, 9)[:-1] + 0.3
        pts = 1.1 * dx * np.c_[np.cos(a), np.sin(a)]
    else:  # random 3-D cloud in the support
        pts = rng.uniform(-1.9 * h, 1.9 * h, (40, 3)) / np.sqrt(3)
    if pts.shape[1] == 2:
        pts = np.c_[pts, np.zeros(len(pts))]
    return np.r_[np.zeros((1, 3)), pts]


@pytest.mark.parametrize("kind,dim", [("lattice", 2), ("below", 2), ("ring", 2), ("cloud", 3)])
def test_seepage_is_a_drag_against_the_relative_velocity(kind, dim):
    rng = np.random.default_rng(3)
    dx, h = 0.01, 0.015
    x = _cloud(kind, dx, h, dim, rng) + 0.3  # off the origin: positions not exact in float32
    nb = len(x)
    rho = np.r_[1540.0, rng.choice([1000.0, 1540.0], nb - 1) * rng.uniform(0.99, 1.01, nb - 1)]
    m = rho * dx**dim
    k_i = seepage.darcy_k(0.4, 1000.0, 9.81, seepage.permeability_from_d50(1e-3, 0.4))
    u_w = np.array([0.2, -0.05, 0.0 if dim == 2 else 0.1])
    for _ in range(5):
        u_s = rng.normal(0.0, 0.3, 3) * (np.array([1, 1, 0]) if dim == 2 else 1)
        u = np.r_[u_s[None, :], np.tile(u_w, (nb - 1, 1))]
        acc = run_seepage(x, u, m, rho, k_i, h, dim)
        xij = x[0] - x[1:]
        w = kernel.w_np(np.linalg.norm(xij, axis=1), h, dim)
        ref = seepage.seepage_np(f32(m[1:]), f32(rho[0]), f32(rho[1:]), f32(k_i), f32(u[0] - u[1:]), xij, h, w)
        assert np.allclose(acc, ref, rtol=1e-5, atol=1e-5 * np.abs(ref).max())
        assert np.dot(acc, u_s - u_w) < 0  # removes relative kinetic energy: S along u_w - u_s (eq. 3.36)
        assert np.dot(ref, u_s - u_w) < 0
    # no relative velocity, no force
    u = np.tile(u_w, (nb, 1))
    assert np.all(run_seepage(x, u, m, rho, k_i, h, dim) == 0.0)


def test_seepage_pair_projects_on_the_line_of_centres():
    dx, h, dim = 0.01, 0.015, 2
    x = np.array([[0.3, 0.3, 0.0], [0.3 - dx, 0.3, 0.0]])  # j on the left of i
    rho, m = np.array([1540.0, 1000.0]), np.array([1540.0, 1000.0]) * dx**2
    along = run_seepage(x, np.array([[0.1, 0.0, 0.0], [0.0, 0.0, 0.0]]), m, rho, 5e4, h, dim)
    across = run_seepage(x, np.array([[0.0, 0.1, 0.0], [0.0, 0.0, 0.0]]), m, rho, 5e4, h, dim)
    assert along[0] < 0 and abs(along[1]) < 1e-12 * abs(along[0])
    assert np.all(np.abs(across) <= 1e-12)
    w = kernel.w_np(dx, h, dim)
    hand = -(m[1] / (rho[0] * rho[1])) * 5e4 * (0.1 * dx) / (dx**2 + 0.01 * h**2) * dx * w
    assert along[0] == pytest.approx(hand, rel=1e-5)


# --- suspension, eqs. 3.40-3.42 ---------------------------------------------------------------------------------

def test_vand_viscosity_values_and_threshold():
    mu = 1e-3
    c = np.array([0.0, 0.1, 0.2, 0.3, 0.31, 0.5, 1.0, 64 / 39, 2.0, 10.0, -0.2])
    vis, _ = run_susp(mu, c, 0.3)
    at03 = mu * math.exp(2.5 * 0.3 / (1 - 39 / 64 * 0.3))
    assert at03 == pytest.approx(2.5039e-3, rel=1e-4)
    assert vis[0] == pytest.approx(mu, rel=1e-7)  # f(0) = 1
    assert vis[3] == pytest.approx(at03, rel=1e-5)
    assert np.allclose(vis, suspension.vand_viscosity_np(mu, f32(c), 0.3), rtol=1e-5)
    assert np.allclose(vis[4:10], vis[3], rtol=1e-6)  # above the threshold: the threshold value, never past it
    assert vis[10] == pytest.approx(mu, rel=1e-7)
    # a lower threshold caps lower
    v2, _ = run_susp(mu, np.array([0.25]), 0.2)
    assert v2[0] == pytest.approx(mu * math.exp(0.5 / (1 - 39 / 64 * 0.2)), rel=1e-5)
    for bad in (0.31, 0.0, 1.0):
        with pytest.raises(ValueError):
            suspension.check_vand_threshold(bad)
    assert suspension.check_vand_threshold() == 0.3


def test_vand_finite_and_monotonic_on_unit_interval():
    c = np.linspace(0.0, 1.0, 1001)
    vis, _ = run_susp(2.0, c, 0.3)
    assert np.all(np.isfinite(vis)) and np.all(np.diff(vis) >= 0)
    assert vis.max() == pytest.approx(2.0 * math.exp(0.75 / (1 - 39 / 64 * 0.3)), rel=1e-5)


def test_concentration_ratio_and_empty_support():
    k = 300
    b = RNG.uniform(0.0, 2e-4, k)
    a = b * RNG.uniform(0.0, 1.0, k)
    b[:3] = 0.0
    a[:3] = [0.0, 0.0, 1e-5]
    a[3] = b[3] * (1 + 3e-7)  # round-off in the sums: a hair above b reads as all sediment, not more
    _, conc = run_susp(1.0, np.zeros(k), 0.3, a, b)
    assert np.all(np.isfinite(conc)) and np.all(conc[:3] == 0.0)  # an empty support holds no sediment
    a32, b32 = f32(a).astype(np.float64), f32(b).astype(np.float64)
    ref = np.divide(a32, b32, out=np.zeros(k), where=b32 > 0)  # eq. 3.40 in float64: the volume ratio
    assert np.allclose(conc[4:], ref[4:], rtol=2e-7, atol=0.0)
    assert conc[3] == 1.0
    assert np.allclose(conc, suspension.concentration_np(f32(a), f32(b)), rtol=1e-5, atol=1e-7)


def test_concentration_at_a_flat_bed():
    # eq. 3.40 on a 2-D lattice: sediment below y = 0, water above; plain volume sums within 2h, i included
    dx, h = 0.01, 0.015
    k = np.arange(-10, 11) * dx
    g = np.stack(np.meshgrid(k, k, indexing="ij"), -1).reshape(-1, 2)
    sed = g[:, 1] < 0
    vol = np.full(len(g), dx * dx)

    def cv(p):
        inside = np.linalg.norm(g - p, axis=1) < 2 * h
        return suspension.concentration_np(np.sum(vol[inside & sed]), np.sum(vol[inside]))

    assert cv(np.array([0.0, -5 * dx])) == 1.0
    assert cv(np.array([0.0, 5 * dx])) == 0.0
    profile = [cv(np.array([0.0, j * dx])) for j in range(-3, 4)]
    assert np.all(np.diff(profile) <= 0) and 0 < profile[3] < 1  # falls across the bed surface
    _, conc = run_susp(1.0, np.zeros(1), 0.3, np.array([profile[3] * 3.0]), np.array([3.0]))
    assert conc[0] == pytest.approx(profile[3], rel=1e-6)


@wp.kernel
def _k_hold(rho: wp.array(dtype=float), a: wp.array(dtype=wp.vec3), tau_y: wp.array(dtype=float), lever: float,
            hold: wp.array(dtype=float), flag: wp.array(dtype=float)):
    i = wp.tid()
    hold[i] = yield_dp.holding_stress(rho[i], a[i], lever)
    flag[i] = yield_dp.is_unheld(tau_y[i], hold[i])


def test_holding_stress_matches_numpy_and_releases_only_beyond_the_strength():
    """tau_hold = rho |a| h / 2 against float64 numpy; a particle in equilibrium (a = 0) is held whatever its
    strength, one whose holding traction exceeds tau_y is released (strict)."""
    rng = np.random.default_rng(5)
    n, h = 400, 3e-3
    rho = rng.uniform(1000, 2700, n)
    a = rng.normal(0, 20, (n, 3))
    a[:5] = 0.0
    ref = yield_dp.holding_stress_np(rho, a, h)
    tau_y = ref * rng.uniform(0.5, 1.5, n)
    tau_y[:5] = 0.0
    hold, flag = wp.zeros(n, dtype=float, device=DEV), wp.zeros(n, dtype=float, device=DEV)
    wp.launch(_k_hold, n, inputs=[arr(rho), arr(a, wp.vec3), arr(tau_y), 0.5 * h], outputs=[hold, flag], device=DEV)
    assert np.allclose(hold.numpy(), ref, rtol=1e-5)
    assert np.allclose(ref[5:], rho[5:] * np.linalg.norm(a[5:], axis=1) * h / 2)
    clear = np.abs(tau_y / np.maximum(ref, 1e-30) - 1) > 1e-4
    assert np.array_equal(flag.numpy()[clear], (ref > tau_y)[clear].astype(float))
    assert np.all(flag.numpy()[:5] == 0.0)  # at rest in equilibrium: held even with no strength

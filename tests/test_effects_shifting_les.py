"""Smagorinsky eddy viscosity (eq. 3.14), particle shifting (eqs. 3.18-3.19) and free-surface detection: Warp
functions against float64 numpy references and lattice properties (uniform lattice: no shift; perturbed lattice:
one shift evens it out; flat free surface: top row flagged and not shifted, normal shift removed in the band)."""

import numpy as np
import pytest
import warp as wp

from scourhpc.effects import free_surface, kernel, les, shifting, viscosity

DEV = "cpu"
DX = 2.0**-7  # lattice positions k dx are exact in float32, so x_ij carries no round-off on a perfect lattice


def arr(a, dtype=float):
    return wp.array(np.asarray(a, np.float32), dtype=dtype, device=DEV)


# --- Warp wrappers -------------------------------------------------------------------------------------------------

@wp.kernel
def _k_les(g: wp.array(dtype=wp.mat33), rho: float, cs_delta2: float, nu: wp.array(dtype=float),
           mu: wp.array(dtype=float)):
    i = wp.tid()
    e = viscosity.strain_rate(g[i])
    nu[i] = les.smagorinsky_nu(e, cs_delta2)
    mu[i] = les.smagorinsky_mu(rho, e, cs_delta2)


@wp.kernel
def _k_fields(x: wp.array(dtype=wp.vec3), vol: wp.array(dtype=float), h: float, ad: float, inv_h2: float,
              support2: float, n: int, grad_c: wp.array(dtype=wp.vec3), div_r: wp.array(dtype=float)):
    # brute-force neighbour loop, as the interaction pass does per cell
    i = wp.tid()
    gc = wp.vec3(0.0, 0.0, 0.0)
    dv = float(0.0)
    for j in range(n):
        xij = x[i] - x[j]
        r2 = wp.dot(xij, xij)
        if r2 < support2 and r2 > 0.0:
            f = kernel.wendland_f(wp.sqrt(r2) / h, ad, inv_h2)
            gc += shifting.grad_c_pair(vol[j], f, xij)
            dv += free_surface.div_r_pair(vol[j], f, r2)
    grad_c[i] = gc
    div_r[i] = dv


@wp.kernel
def _k_shift(x: wp.array(dtype=wp.vec3), vol: wp.array(dtype=float), grad_c: wp.array(dtype=wp.vec3),
             div_r: wp.array(dtype=float), u: wp.array(dtype=wp.vec3), a: float, h: float, ad: float, dt: float,
             threshold: float, support2: float, max_len: float, n: int, fs: wp.array(dtype=float),
             near: wp.array(dtype=float), normal: wp.array(dtype=wp.vec3), dr: wp.array(dtype=wp.vec3)):
    # second neighbour pass: band flag and kernel-averaged grad C for the normal (i itself included)
    i = wp.tid()
    fs[i] = free_surface.is_free_surface(div_r[i], threshold)
    band = float(0.0)
    g_avg = wp.vec3(0.0, 0.0, 0.0)
    for j in range(n):
        xij = x[i] - x[j]
        r2 = wp.dot(xij, xij)
        if r2 < support2:
            band = wp.max(band, free_surface.is_free_surface(div_r[j], threshold))
            g_avg += free_surface.normal_pair(vol[j], kernel.wendland_w(wp.sqrt(r2) / h, ad), grad_c[j])
    near[i] = band
    nrm = free_surface.surface_normal(g_avg)
    normal[i] = nrm
    d = shifting.shift_coef(a, h, u[i], dt)
    dr[i] = shifting.cap_shift(shifting.shift_vector(grad_c[i], nrm, band, fs[i], d), max_len)


@wp.kernel
def _k_vec(g: wp.array(dtype=wp.vec3), nrm: wp.array(dtype=wp.vec3), near: wp.array(dtype=float),
           surf: wp.array(dtype=float), d: float, max_len: float, n_out: wp.array(dtype=wp.vec3),
           dr: wp.array(dtype=wp.vec3), capped: wp.array(dtype=wp.vec3)):
    i = wp.tid()
    n_out[i] = free_surface.surface_normal(g[i])
    dr[i] = shifting.shift_vector(g[i], nrm[i], near[i], surf[i], d)
    capped[i] = shifting.cap_shift(g[i], max_len)


def run_les(g, rho, cs_delta2):
    n = len(g)
    nu, mu = wp.zeros(n, dtype=float, device=DEV), wp.zeros(n, dtype=float, device=DEV)
    wp.launch(_k_les, n, inputs=[arr(g, wp.mat33), rho, cs_delta2], outputs=[nu, mu], device=DEV)
    return nu.numpy().astype(np.float64), mu.numpy().astype(np.float64)


def run_fields(x, vol, h, dim):
    n = len(x)
    gc, dv = wp.zeros(n, dtype=wp.vec3, device=DEV), wp.zeros(n, dtype=float, device=DEV)
    wp.launch(_k_fields, n, inputs=[arr(x, wp.vec3), arr(vol), h, kernel.alpha_d(dim, h), 1.0 / h**2,
                                    (2 * h) ** 2, n], outputs=[gc, dv], device=DEV)
    return gc.numpy().astype(np.float64), dv.numpy().astype(np.float64)


def run_shift(x, vol, u, h, dim, a, dt, max_len=1.0):
    """(grad C, div r, fs, near, normal, delta r) for every particle, all in Warp float32."""
    gc, dv = run_fields(x, vol, h, dim)
    n = len(x)
    outs = [wp.zeros(n, dtype=float, device=DEV), wp.zeros(n, dtype=float, device=DEV),
            wp.zeros(n, dtype=wp.vec3, device=DEV), wp.zeros(n, dtype=wp.vec3, device=DEV)]
    wp.launch(_k_shift, n, inputs=[arr(x, wp.vec3), arr(vol), arr(gc, wp.vec3), arr(dv), arr(u, wp.vec3), a, h,
                                   kernel.alpha_d(dim, h), dt, free_surface.free_surface_threshold(dim),
                                   (2 * h) ** 2, max_len, n],
              outputs=outs, device=DEV)
    return (gc, dv) + tuple(o.numpy().astype(np.float64) for o in outs)


def lattice(shape, jitter=0.0, seed=0):
    dim = len(shape)
    g = np.stack(np.meshgrid(*[np.arange(k) for k in shape], indexing="ij"), -1).reshape(-1, dim) * DX
    g = g + np.random.default_rng(seed).uniform(-jitter, jitter, g.shape) * DX
    return np.c_[g, np.zeros((len(g), 3 - dim))] if dim == 2 else g


def inside(x, shape, margin, sides=None):
    """Particles farther than margin from the lattice faces (sides: which axis faces count, (lo, hi) per axis)."""
    ok = np.ones(len(x), bool)
    for ax, k in enumerate(shape):
        lo, hi = (True, True) if sides is None else sides[ax]
        if lo:
            ok &= x[:, ax] > margin - 1e-12
        if hi:
            ok &= x[:, ax] < (k - 1) * DX - margin + 1e-12
    return ok


# --- LES, eq. 3.14 ------------------------------------------------------------------------------------------------

def test_smagorinsky_constant_and_random_gradients():
    assert les.smagorinsky_cs_delta2(0.01) == pytest.approx((0.12 * 0.01) ** 2, rel=1e-15)
    with pytest.raises(ValueError):
        les.smagorinsky_cs_delta2(0.0)
    rng = np.random.default_rng(5)
    g = rng.normal(0.0, 3.0, (300, 3, 3))
    g[:150, 2, :] = g[:150, :, 2] = 0.0  # 2-D gradients (z = 0)
    cd2 = les.smagorinsky_cs_delta2(0.005)
    nu, mu = run_les(g, 1000.0, cd2)
    ref = les.smagorinsky_nu_np(viscosity.strain_rate_np(g.astype(np.float32).astype(np.float64)), cd2)
    assert np.allclose(nu, ref, rtol=1e-5)
    assert np.allclose(mu, 1000.0 * ref, rtol=1e-5)


def test_smagorinsky_zero_without_deformation():
    cd2 = les.smagorinsky_cs_delta2(0.01)
    w = np.array([[0.0, -2.0, 1.5], [2.0, 0.0, -0.7], [-1.5, 0.7, 0.0]])  # rigid rotation: antisymmetric G
    dil = 0.8 * np.eye(3)  # isotropic expansion: removed by the deviator of eq. 3.12
    w2 = np.pad(w[:2, :2], ((0, 1), (0, 1)))  # 2-D rotation
    nu, _ = run_les(np.stack([np.zeros((3, 3)), w, w2, dil]), 1e3, cd2)
    assert np.all(nu == 0.0)


@pytest.mark.parametrize("gamma", [0.5, -3.0, 40.0])
def test_smagorinsky_hand_values(gamma):
    cd2 = les.smagorinsky_cs_delta2(0.02)
    shear = np.zeros((3, 3))
    shear[0, 1] = gamma  # u = (gamma y, 0, 0): eps_xy = gamma / 2, 2 eps:eps = gamma^2
    strain = np.diag([gamma, -gamma, 0.0])  # u = (gamma x, -gamma y): 2 eps:eps = 4 gamma^2
    nu, mu = run_les(np.stack([shear, strain, shear - shear.T]), 998.0, cd2)
    assert nu[0] == pytest.approx(cd2 * abs(gamma), rel=1e-6)
    assert mu[0] == pytest.approx(998.0 * cd2 * abs(gamma), rel=1e-6)
    assert nu[1] == pytest.approx(2 * cd2 * abs(gamma), rel=1e-6)
    assert nu[2] == 0.0  # shear minus its transpose: a rotation


def test_smagorinsky_on_an_sph_velocity_gradient():
    # G^ab_i = sum_j V_j (u_j - u_i)^a dW/dx_i^b (viscosity.py) for simple shear on a 2-D lattice, h = 1.5 dx
    shape, h, gamma = (16, 16), 1.5 * DX, 2.0
    x = lattice(shape)
    u = np.c_[gamma * x[:, 1], np.zeros((len(x), 2))]
    i = np.argmin(np.linalg.norm(x - x.mean(0), axis=1))
    gw = kernel.grad_w_np(x[i] - x, h, 2)
    g = np.einsum("ja,jb->ab", (u - u[i]) * DX**2, gw)
    cd2 = les.smagorinsky_cs_delta2(DX)
    nu, _ = run_les(g[None], 1000.0, cd2)
    assert nu[0] == pytest.approx(cd2 * gamma, rel=5e-3)  # lattice sum: div r = 1.995 instead of 2


# --- shifting and free surface, eqs. 3.18-3.19 ---------------------------------------------------------------------

def test_shift_helpers_hand_values():
    assert free_surface.free_surface_threshold(2) == 1.5 and free_surface.free_surface_threshold(3) == 2.4
    g = np.array([[3.0, 4.0, 0.0], [0.0, 0.0, 0.0], [1e-4, 0.0, 0.0], [0.0, -2.0, 0.0], [1.0, 2.0, 2.0]])
    nrm = np.array([[0.0, 1.0, 0.0]] * 5)
    near = np.array([0.0, 1.0, 1.0, 1.0, 1.0])
    surf = np.array([0.0, 0.0, 0.0, 0.0, 1.0])
    outs = [wp.zeros(5, dtype=wp.vec3, device=DEV) for _ in range(3)]
    wp.launch(_k_vec, 5, inputs=[arr(g, wp.vec3), arr(nrm, wp.vec3), arr(near), arr(surf), 0.5, 1.0], outputs=outs,
              device=DEV)
    n_out, dr, capped = (o.numpy().astype(np.float64) for o in outs)
    assert np.allclose(n_out[0], [-0.6, -0.8, 0.0], rtol=1e-6) and np.all(n_out[1] == 0.0)  # no NaN at grad C = 0
    assert np.allclose(n_out, free_surface.surface_normal_np(g), rtol=1e-6, atol=1e-7)
    assert np.allclose(dr, shifting.shift_vector_np(g, nrm, near, surf, 0.5), rtol=1e-6, atol=1e-12)
    assert np.allclose(dr[0], [-1.5, -2.0, 0.0]) and np.allclose(dr[3], 0.0)  # normal part removed in the band
    assert np.all(dr[4] == 0.0) and not np.allclose(dr[2], 0.0)  # free-surface row: none; band: tangential
    assert np.allclose(capped[0], [0.6, 0.8, 0.0], rtol=1e-6) and np.allclose(capped[2], g[2])  # cap 1.0
    assert np.allclose(capped, shifting.cap_shift_np(g, 1.0), rtol=1e-6)
    assert shifting.shift_coef_np(2.0, 0.015, np.array([3.0, 4.0, 0.0]), 1e-4) == pytest.approx(1.5e-5)


@pytest.mark.parametrize("dim", [2, 3])
def test_uniform_lattice_has_no_shift(dim):
    shape = (22, 22) if dim == 2 else (12, 12, 12)  # > 4h = 6 dx on each side
    h = 1.5 * DX
    x = lattice(shape)
    vol = np.full(len(x), DX**dim)
    u = np.tile([1.0, 0.5, 0.2 * (dim == 3)], (len(x), 1))
    gc, dv, _, _, _, dr = run_shift(x, vol, u, h, dim, shifting.SHIFT_A, 0.1 * h)
    core = inside(x, shape, 2 * h)
    assert core.sum() >= (64 if dim == 3 else 256)
    assert np.abs(shifting.grad_c_np(x, vol, h, dim)[core]).max() < 1e-9 / DX
    assert np.abs(gc[core]).max() < 1e-5 / DX
    assert np.linalg.norm(dr[core], axis=1).max() < 1e-6 * DX
    assert np.allclose(dv[core], free_surface.div_r_np(x, vol, h, dim)[core], rtol=1e-5)
    assert np.all(np.abs(dv[core] - dim) < 0.01)


def test_perturbed_lattice_is_evened_out_by_one_shift():
    shape, h, dim = (40, 40), 1.5 * DX, 2
    x = lattice(shape, jitter=0.1, seed=1)
    vol = np.full(len(x), DX**2)
    u = np.tile([1.0, 0.0, 0.0], (len(x), 1))
    dt = 0.1 * h  # D' = A h |u| dt = 0.2 h^2 with A = 2
    gc, _, _, _, _, dr = run_shift(x, vol, u, h, dim, shifting.SHIFT_A, dt, max_len=shifting.MAX_SHIFT_FRAC * DX)
    ref = shifting.grad_c_np(x, vol, h, dim)
    assert np.allclose(gc, ref, rtol=1e-4, atol=1e-4 * np.abs(ref).max())
    full = inside(x, shape, 2 * h + 0.1 * DX)  # full kernel support: shifted; the rest stays
    core = inside(x, shape, 4 * h + 0.1 * DX)  # all neighbours were shifted: measured
    x1 = x.copy()
    x1[full] += dr[full]
    assert np.all(np.sum(dr[full] * gc[full], axis=1) < 0)  # from high to low concentration
    assert np.linalg.norm(dr[full], axis=1).max() < shifting.MAX_SHIFT_FRAC * DX

    def kernel_sum(p):
        d = np.linalg.norm(p[core][:, None] - p[None], axis=2)
        return np.sum(vol * kernel.w_np(d, h, dim), axis=1)

    def nearest(p):
        d = np.linalg.norm(p[core][:, None] - p[None], axis=2)
        d[d == 0] = np.inf
        return d.min(axis=1)

    assert np.std(kernel_sum(x1)) < 0.7 * np.std(kernel_sum(x))
    assert np.std(nearest(x1)) < 0.9 * np.std(nearest(x))
    # the shift length scales with D' = A h |u| dt: a particle at rest is not shifted
    _, _, _, _, _, dr0 = run_shift(x, vol, np.zeros_like(u), h, dim, shifting.SHIFT_A, dt)
    assert np.all(dr0 == 0.0)


def test_shift_cap_limits_large_coefficients():
    shape, h, dim = (20, 20), 1.5 * DX, 2
    x = lattice(shape, jitter=0.2, seed=2)
    vol = np.full(len(x), DX**2)
    u = np.tile([50.0, 0.0, 0.0], (len(x), 1))
    cap = shifting.MAX_SHIFT_FRAC * DX
    gc, _, fs, near, nrm, dr = run_shift(x, vol, u, h, dim, shifting.SHIFT_A, 0.1 * h, max_len=cap)
    length = np.linalg.norm(dr, axis=1)
    assert length.max() == pytest.approx(cap, rel=1e-5) and np.all(length <= cap * (1 + 1e-6))
    raw = shifting.shift_vector_np(gc, nrm, near, fs, shifting.shift_coef_np(2.0, h, u, 0.1 * h))
    ref = shifting.cap_shift_np(raw, cap)
    assert np.allclose(dr, ref, rtol=1e-4, atol=1e-5 * cap)
    hit = np.linalg.norm(raw, axis=1) > 1.01 * cap
    assert hit.sum() > 10  # the cap acts, keeping the direction
    cos = np.sum(dr[hit] * raw[hit], axis=1) / (length[hit] * np.linalg.norm(raw[hit], axis=1))
    assert np.all(cos > 1 - 1e-6)


@pytest.mark.parametrize("dim", [2, 3])
def test_flat_free_surface(dim):
    shape = (30, 14) if dim == 2 else (12, 12, 10)
    h = 1.5 * DX
    top = (shape[-1] - 1) * DX
    sides = [(True, True)] * (dim - 1) + [(True, False)]  # away from the side and bottom faces, any height
    for jitter in (0.0, 0.05):
        x = lattice(shape, jitter=jitter, seed=3)
        vol = np.full(len(x), DX**dim)
        u = np.tile([0.7, 0.2, 0.1 * (dim == 3)], (len(x), 1))
        gc, dv, fs, near, nrm, dr = run_shift(x, vol, u, h, dim, shifting.SHIFT_A, 0.1 * h)
        zone = inside(x, shape, 2 * h + 0.1 * DX, sides)  # full support sideways and below
        top_row = np.abs(x[:, dim - 1] - top) < 0.5 * DX
        assert np.array_equal(fs[zone] > 0.5, top_row[zone])  # div r flags the top row only
        assert np.array_equal(fs, free_surface.is_free_surface_np(free_surface.div_r_np(x, vol, h, dim),
                                                                  free_surface.free_surface_threshold(dim)))
        assert np.array_equal(near, free_surface.near_surface_np(x, fs, 2 * h))
        band = zone & (near > 0.5)
        depth = top - x[:, dim - 1]
        assert np.all(band[zone & (depth < 2 * h - 0.5 * DX)]) and not np.any(band[zone & (depth > 2 * h + 0.5 * DX)])
        assert np.all(nrm[zone & top_row][:, dim - 1] > 0.95)  # outward, upward
        d = shifting.shift_coef_np(2.0, h, u, 0.1 * h)
        raw = -d[:, None] * gc  # before the normal part is removed
        assert np.all(dr[top_row] == 0.0)  # the free-surface row itself is not shifted
        dn = np.abs(np.sum(dr[band] * nrm[band], axis=1))
        len_raw, len_dr = np.linalg.norm(raw[band], axis=1), np.linalg.norm(dr[band], axis=1)
        assert np.all(dn <= 1e-6 * len_dr) and np.all(dn <= 1e-6 * len_raw)
        free = zone & ~band
        assert np.allclose(dr[free], -d[free, None] * gc[free], rtol=1e-5, atol=1e-9 * DX)
        if jitter == 0.0:
            # without the correction the surface row would be pushed out of the fluid
            assert np.all(np.sum(raw[zone & top_row] * nrm[zone & top_row], axis=1) > 0.01 * DX)
        else:
            assert np.linalg.norm(dr[free], axis=1).min() > 0  # interior particles still shift freely
            tang = np.linalg.norm(dr[band & ~top_row], axis=1)
            assert np.median(tang) > 1e-4 * DX  # the band below the surface row keeps its tangential (s, b) shift

"""An independent float64 numpy implementation of the core SPH step (all pairs, no cells), for tests."""

from __future__ import annotations

import numpy as np

from scourhpc.effects import kernel


def rates(x, u, rho, phase, t, h, dim, delta, gravity, laminar=True, alpha=0.0, hydrostatic=True, mirror=None,
          p_back=0.0, gradient_correction=False, interface_viscosity=False):
    """(du/dt, drho/dt) for 3-component x, u (z = 0 in 2-D); t is a PhaseTable. p_back: the background pressure
    of the momentum equation only (effects/pressure.py)."""
    rho0, B, gam = t.rho0[phase], t.B[phase], t.gamma[phase]
    p = B * ((rho / rho0) ** gam - 1.0)
    m = t.mass[phase]
    xij = x[:, None, :] - x[None, :, :]
    r = np.linalg.norm(xij, axis=2)
    near = (r < 2 * h) & (r > 0)
    q = r / h
    F = np.where(near, -5.0 * kernel.alpha_d(dim, h) * (1 - q / 2) ** 3 / h**2, 0.0)
    gw = F[:, :, None] * xij  # grad_i W_ij
    V = m / rho
    uij = u[:, None, :] - u[None, :, :]
    drho = rho * np.einsum("j,ijk,ijk->i", V, uij, gw)
    if delta > 0:
        same = phase[:, None] == phase[None, :]
        coef = delta * h * t.c0[phase] * t.delta[phase]
        r2 = r**2
        drho_h = 0.0
        if hydrostatic:
            gx = np.einsum("k,ijk->ij", np.asarray(gravity), xij)
            # local hydrostatic slope: rho_h = rho0 (rho_i / rho0)^(2 - gamma)  (effects/delta_sph.py)
            rho_h = t.rho0[phase] * (rho / t.rho0[phase]) ** (2.0 - t.gamma[phase])
            drho_h = -rho_h[:, None] * gx / t.c0[phase][:, None] ** 2
        psi_dot = 2 * (rho[None, :] - rho[:, None] - drho_h) * (-F * r2) / (r2 + 0.1 * h * h)
        drho += coef * np.sum(np.where(same & near, V[None, :] * psi_dot, 0.0), axis=1)
    pm = p + p_back
    acc = -np.einsum("j,ij,ijk->ik", m, (pm[:, None] + pm[None, :]) / (rho[:, None] * rho[None, :]), gw)
    if laminar:
        mob = t.mobile[phase]
        wall = mob < 0.5
        uv = wall_ghost(x, u, rho, phase, t, h, dim, mirror)
        uvij = uv[:, None, :] - uv[None, :, :]
        # pairs of two mobile phases: out of the gradient and the stress form, a harmonic-mean Morris term instead
        cross = (phase[:, None] != phase[None, :]) & ~wall[:, None] & ~wall[None, :] if interface_viscosity else \
            np.zeros((len(x), len(x)), bool)
        keep = np.where(cross, 0.0, 1.0)
        G = np.einsum("j,ij,ija,ijb->iab", V, keep, -uvij, gw)
        if gradient_correction:  # G L^-1, L = sum_j V_j (x_j - x_i) (x) grad_i W (2-D: z entry 1)
            L = np.einsum("j,ij,ija,ijb->iab", V, keep, -xij, gw)
            if dim == 2:
                L[:, 2, 2] = 1.0
            ok = (np.linalg.det(L) >= 0.25)[:, None, None]
            G = np.where(ok, G @ np.linalg.inv(np.where(ok, L, np.eye(3))), G)
        e = 0.5 * (G + np.swapaxes(G, 1, 2)) - np.trace(G, axis1=1, axis2=2)[:, None, None] / 3 * np.eye(3)
        mu = t.mu[phase]
        tau = 2 * mu[:, None, None] * e
        ts = tau[:, None, :, :] + tau[None, :, :, :]
        fluid_pair = (~wall[None, :] | (mob[:, None] < 0.5)) & ~cross  # stress form unless j is a wall and i moves
        ts = np.where(fluid_pair[:, :, None, None], ts, 0.0)
        acc += np.einsum("j,ij,ijab,ijb->ia", m, 1.0 / (rho[:, None] * rho[None, :]), ts, gw)
        # fluid-wall pairs: Morris term against the ghost velocity
        xg = np.einsum("ijk,ijk->ij", xij, gw) / (r**2 + 0.01 * h * h)
        if interface_viscosity:  # mu_ij = 2 mu_i mu_j / (mu_i + mu_j) (effects/interface_viscosity.py)
            mi, mj = (mu * mob)[:, None], (mu * mob)[None, :]
            mu_ij = np.where(mi + mj > 0, 2 * mi * mj / np.where(mi + mj > 0, mi + mj, 1.0), 0.0)
            cr = np.where(cross, m[None, :] * 2 * mu_ij / (rho[:, None] * rho[None, :]) * xg, 0.0)
            acc += np.einsum("ij,ijk->ik", cr, uij)
        mor = (m[None, :] * 2 * (mu * mob)[:, None] / (rho[:, None] * rho[None, :]) * xg)
        mor = np.where(wall[None, :] & (mob[:, None] > 0.5), mor, 0.0)
        acc += np.einsum("ij,ijk->ik", mor, u[:, None, :] - uv[None, :, :])
    if alpha > 0:
        ux = np.sum(uij * xij, axis=2)
        mu = h * ux / (r**2 + 0.01 * h * h)
        c = t.c0[phase]
        pi = np.where(near & (ux < 0), -alpha * 0.5 * (c[:, None] + c[None, :]) * mu
                      / (0.5 * (rho[:, None] + rho[None, :])), 0.0)
        acc += -np.einsum("j,ij,ijk->ik", m, pi, gw)
    acc += np.asarray(gravity)
    return acc, drho


def wall_ghost(x, u, rho, phase, t, h, dim, mirror=None):
    """Velocity the viscous terms see: u for fluid; for walls the mirror ghost 2 u_w - u~(x + mirror), u~ the value
    at the mirror point of the weighted (V_j W_j) least-squares linear fit of the fluid velocities, with a ridge
    1e-4 h^2 sum(w) on the slopes, clamped into the range of the fitted velocities."""
    mob = t.mobile[phase]
    wall = mob < 0.5
    V = t.mass[phase] / rho
    xm = x + (mirror if mirror is not None else 0.0)
    dm = np.linalg.norm(xm[:, None, :] - x[None, :, :], axis=2)
    Wm = np.where(dm < 2 * h, kernel.w_np(dm, h, dim), 0.0) * (mob * V)[None, :]
    ut = np.zeros_like(u)
    for i in np.nonzero(wall & (Wm.sum(axis=1) > 0))[0]:
        js = np.nonzero(Wm[i] > 0)[0]
        w = Wm[i, js]
        basis = np.c_[np.ones(len(js)), (x[js] - xm[i]) / h]
        nd = basis.shape[1] - 1
        ridge = np.c_[np.zeros((nd, 1)), np.sqrt(1e-4 * w.sum()) * np.eye(nd)]
        a = np.r_[np.sqrt(w)[:, None] * basis, ridge]
        rhs = np.r_[np.sqrt(w)[:, None] * u[js], np.zeros((nd, u.shape[1]))]
        coef = np.linalg.lstsq(a, rhs, rcond=None)[0]
        ut[i] = np.clip(coef[0], u[js].min(axis=0), u[js].max(axis=0))
    return np.where(wall[:, None], 2 * u - ut, u)


def step(x, u, rho, phase, t, h, dim, delta, gravity, dt, **kw):
    """One predictor-corrector step (section 3.2.3) with DBC walls (mobile = 0, rho >= rho_min)."""
    mob = t.mobile[phase][:, None]
    rmin = t.rho_min[phase]
    a, d = rates(x, u, rho, phase, t, h, dim, delta, gravity, **kw)
    xh = x + 0.5 * dt * u * mob
    uh = u + 0.5 * dt * a * mob
    rh = np.maximum(rho + 0.5 * dt * d, rmin)
    a, d = rates(xh, uh, rh, phase, t, h, dim, delta, gravity, **kw)
    u1 = u + dt * a * mob
    r1 = np.maximum(rho + dt * d, rmin)
    x1 = x + dt * (u + 0.5 * dt * a) * mob
    return x1, u1, r1

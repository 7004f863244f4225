"""Newton directions of the interior point method: barrier weights, residuals, steps."""

from __future__ import annotations

from numba import njit

from battery_adv_env.control.qp.riccati import riccati_solve
from battery_adv_env.control.qp.status import KIND_U, KIND_X
from battery_adv_env.control.qp.views import c_copy, c_fill, c_flat

__all__ = [
    "barrier_weights",
    "energy_direction",
    "energy_lhs",
    "gather",
    "newton_direction",
    "residuals",
    "slack_directions",
    "step_length",
]


@njit(cache=True, error_model="numpy")
def gather(kind, idx, sgn, j, uf, xf, tauf):
    """Return ``G_j v`` for the flat row ``j``."""
    k = kind[j]
    if k == KIND_U:
        return sgn[j] * uf[idx[j]]
    if k == KIND_X:
        return sgn[j] * xf[idx[j]]
    return sgn[j] * uf[idx[j]] - tauf[idx[j]]


@njit(cache=True, error_model="numpy")
def newton_direction(
    A, B, R2, fixed, ufix, P, Huu, Lc, Kg, Acl, pv, kv,
    kind, idx, sgn, s, z, rp, rc, sE, zE, wE, rpE, rcE, has_E, esg, epi, a, b, wu,
    ru, rtau, rx, rdyn, xstart, du1, sig_den,
    qx, qu, qtau, du, dx, dlam, dtau, dx1, dlam1, n, m,
):  # fmt: skip
    """Solve one Newton system; returns ``sigma = a_E' dv`` (the energy-row step)."""
    T = du.shape[0]
    qxf = c_flat(qx)
    quf = c_flat(qu)
    qtf = c_flat(qtau)
    c_copy(qx, rx)
    c_copy(qu, ru)
    c_copy(qtau, rtau)
    for j in range(kind.shape[0]):
        beta = (z[j] * rp[j] - rc[j]) / s[j]
        k = kind[j]
        if k == KIND_U:
            quf[idx[j]] += sgn[j] * beta
        elif k == KIND_X:
            qxf[idx[j]] += sgn[j] * beta
        else:
            quf[idx[j]] += sgn[j] * beta
            qtf[idx[j]] -= beta
    if has_E:
        betaE = (zE * rpE - rcE) / sE
        for t in range(T):
            for i in range(m):
                if epi[t, i]:
                    qtau[t, i] += betaE
                else:
                    qu[t, i] += esg[t, i] * betaE
    for t in range(T):
        for i in range(m):
            if epi[t, i]:
                qu[t, i] -= b[t, i] / a[t, i] * qtau[t, i]
    riccati_solve(B, R2, wu, fixed, ufix, P, Huu, Lc, Kg, Acl, qx, qu, rdyn, xstart, pv, kv, dx,
                  du, dlam, n, m)  # fmt: skip
    sigma = 0.0
    if has_E:
        num = 0.0
        for t in range(T):
            for i in range(m):
                if epi[t, i]:
                    num += (-qtau[t, i] - b[t, i] * du[t, i]) / a[t, i]
                else:
                    num += esg[t, i] * du[t, i]
        sigma = num / sig_den
        for t in range(T):
            for i in range(m):
                du[t, i] += sigma * du1[t, i]
        for t in range(T + 1):
            for i in range(n):
                dx[t, i] += sigma * dx1[t, i]
                dlam[t, i] += sigma * dlam1[t, i]
        for t in range(T):
            for i in range(m):
                if epi[t, i]:
                    dtau[t, i] = (-qtau[t, i] - b[t, i] * du[t, i] - wE * sigma) / a[t, i]
                else:
                    dtau[t, i] = 0.0
    return sigma


@njit(cache=True, error_model="numpy")
def step_length(s, z, ds, dz, sE, zE, dsE, dzE, has_E):
    """The largest step in ``(0, 1]`` keeping every slack and multiplier nonnegative."""
    alpha = 1.0
    for j in range(s.shape[0]):
        if ds[j] < 0.0:
            alpha = min(alpha, -s[j] / ds[j])
        if dz[j] < 0.0:
            alpha = min(alpha, -z[j] / dz[j])
    if has_E:
        if dsE < 0.0:
            alpha = min(alpha, -sE / dsE)
        if dzE < 0.0:
            alpha = min(alpha, -zE / dzE)
    return alpha


@njit(cache=True, error_model="numpy")
def slack_directions(kind, idx, sgn, s, z, rp, rc, duf, dxf, dtauf, ds, dz):
    """Recover the slack and multiplier steps ``ds``, ``dz`` from the primal step."""
    for j in range(kind.shape[0]):
        ds[j] = -rp[j] - gather(kind, idx, sgn, j, duf, dxf, dtauf)
        dz[j] = (-rc[j] - z[j] * ds[j]) / s[j]


@njit(cache=True, error_model="numpy")
def barrier_weights(kind, idx, sgn, s, z, wx, wu, a, b, epi, T, m, unit):
    """Fill the diagonal Hessian terms ``sum_j w_j G_j' G_j`` (tau eliminated)."""
    for arr in (wx, wu, a, b):
        c_fill(arr, 0.0)
    wxf = c_flat(wx)
    wuf = c_flat(wu)
    af = c_flat(a)
    bf = c_flat(b)
    for j in range(kind.shape[0]):
        w = 1.0 if unit else z[j] / s[j]
        k = kind[j]
        if k == KIND_U:
            wuf[idx[j]] += w
        elif k == KIND_X:
            wxf[idx[j]] += w
        else:
            af[idx[j]] += w
            bf[idx[j]] -= sgn[j] * w
    for t in range(T):
        for i in range(m):
            if epi[t, i]:
                wu[t, i] += a[t, i] - b[t, i] * b[t, i] / a[t, i]
            else:
                a[t, i] = 1.0


@njit(cache=True, error_model="numpy")
def energy_direction(A, B, R2, fixed, P, Huu, Lc, Kg, Acl, pv, kv, esg, epi, a, b, wu, wE,
                      zero_qx, zero_nT, zero_n, zero_u, qu, du1, dx1, dlam1, n, m):  # fmt: skip
    """Response to the energy row's rank-one term; returns the Sherman-Morrison denominator."""
    T = qu.shape[0]
    for t in range(T):
        for i in range(m):
            if epi[t, i]:
                qu[t, i] = -b[t, i] / a[t, i] * wE
            else:
                qu[t, i] = esg[t, i] * wE
    riccati_solve(B, R2, wu, fixed, zero_u, P, Huu, Lc, Kg, Acl, zero_qx, qu, zero_nT,
                  zero_n, pv, kv, dx1, du1, dlam1, n, m)  # fmt: skip
    den = 1.0
    for t in range(T):
        for i in range(m):
            if epi[t, i]:
                den += (b[t, i] * du1[t, i] + wE) / a[t, i]
            else:
                den -= esg[t, i] * du1[t, i]
    return den


@njit(cache=True, error_model="numpy")
def energy_lhs(u, tau, esg, epi, n, m):
    """The energy row's left-hand side: ``sum |u|`` with ``tau`` for the entries of open sign."""
    T = u.shape[0]
    acc = 0.0
    for t in range(T):
        for i in range(m):
            acc += tau[t, i] if epi[t, i] else esg[t, i] * u[t, i]
    return acc


@njit(cache=True, error_model="numpy")
def residuals(A, B, Q2, R2, c, kind, idx, sgn, h, esg, epi, has_E,
               u, x, tau, lam, s, z, sE, zE, ru, rtau, rx, rdyn, rp, n, m):  # fmt: skip
    """Fill the dual, dynamics and primal residuals; return the mean complementarity."""
    T = u.shape[0]
    for t in range(T):
        for i in range(m):
            acc = 0.0
            for j in range(m):
                acc += R2[i, j] * u[t, j]
            for j in range(n):
                acc += B[j, i] * lam[t + 1, j]
            if has_E:
                if epi[t, i]:
                    rtau[t, i] = zE
                else:
                    acc += esg[t, i] * zE
                    rtau[t, i] = 0.0
            ru[t, i] = acc
        for i in range(n):
            acc = c[t, i] - x[t + 1, i]
            for j in range(n):
                acc += A[i, j] * x[t, j]
            for j in range(m):
                acc += B[i, j] * u[t, j]
            rdyn[t, i] = acc
    for t in range(1, T + 1):
        for i in range(n):
            acc = -lam[t, i]
            for j in range(n):
                acc += Q2[i, j] * x[t, j]
                if t < T:
                    acc += A[j, i] * lam[t + 1, j]
            rx[t, i] = acc
    ruf = c_flat(ru)
    rtf = c_flat(rtau)
    rxf = c_flat(rx)
    uf = c_flat(u)
    xf = c_flat(x)
    tf = c_flat(tau)
    mu = 0.0
    for j in range(kind.shape[0]):
        k = kind[j]
        if k == KIND_U:
            ruf[idx[j]] += sgn[j] * z[j]
        elif k == KIND_X:
            rxf[idx[j]] += sgn[j] * z[j]
        else:
            ruf[idx[j]] += sgn[j] * z[j]
            rtf[idx[j]] -= z[j]
        rp[j] = gather(kind, idx, sgn, j, uf, xf, tf) - h[j] + s[j]
        mu += s[j] * z[j]
    cnt = kind.shape[0]
    if has_E:
        mu += sE * zE
        cnt += 1
    return mu / cnt

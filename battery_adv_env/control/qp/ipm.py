"""The interior point method of the MPC solver: Mehrotra predictor-corrector on Riccati.

See `battery_adv_env.control.qp` for the problem and the method. `solve_mpc` is
the entry point; the iterate lives in a few tuples of arrays allocated once per
solve (`_workspace`), so the kernel is re-entrant.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from battery_adv_env.control.qp.active_set import polish_from_iterate
from battery_adv_env.control.qp.kkt import objective_violation
from battery_adv_env.control.qp.newton import (
    barrier_weights,
    energy_direction,
    energy_lhs,
    gather,
    newton_direction,
    residuals,
    slack_directions,
    step_length,
)
from battery_adv_env.control.qp.result import (
    epigraph_entries,
    failed_result,
    finish,
    fixed_multipliers,
    forcing_term,
    iterate_multipliers,
)
from battery_adv_env.control.qp.riccati import riccati_factor, riccati_solve
from battery_adv_env.control.qp.status import (
    CODE_BAD_INPUT,
    CODE_FAILED,
    CODE_INACCURATE,
    CODE_OPTIMAL,
)
from battery_adv_env.control.qp.views import c_fill, c_flat

__all__ = ["solve_mpc"]


@njit(cache=True, error_model="numpy")
def _axpy(y, a, x):
    """``y += a x`` in place (1-D)."""
    for i in range(y.shape[0]):
        y[i] += a * x[i]


@njit(cache=True, error_model="numpy")
def _workspace(T, n, m, nc):
    """Allocate the solve's arrays once: factor, iterate, residuals, directions, constants."""
    fac = (
        np.empty((T + 1, n, n)),
        np.empty((T, m, m)),
        np.empty((T, m, m)),
        np.empty((T, m, n)),
        np.empty((T, n, n)),
        np.empty((T + 1, n)),
        np.empty((T, m)),
    )
    it = (
        np.empty((T, m)),
        np.empty((T + 1, n)),
        np.zeros((T, m)),
        np.zeros((T + 1, n)),
        np.ones(nc),
        np.ones(nc),
    )  # u, x, tau, lam, s, z
    res = (
        np.zeros((T, m)),
        np.zeros((T, m)),
        np.zeros((T + 1, n)),
        np.zeros((T, n)),
        np.empty(nc),
        np.zeros(nc),
    )  # ru, rtau, rx, rdyn, rp, rc
    dirs = (
        np.empty((T, m)),
        np.empty((T + 1, n)),
        np.zeros((T + 1, n)),
        np.zeros((T, m)),
        np.zeros((T, m)),
        np.zeros((T + 1, n)),
        np.zeros((T + 1, n)),
    )  # du dx dlam dtau; du1 dx1 dlam1
    lin = (
        np.zeros((T + 1, n)),
        np.zeros((T, m)),
        np.zeros((T, m)),
        np.zeros((T + 1, n)),
        np.zeros((T, m)),
        np.ones((T, m)),
        np.zeros((T, m)),
    )  # qx qu qtau wx wu a b
    sl = (np.empty(nc), np.empty(nc), np.empty(nc), np.empty(nc))  # ds dz ds_a dz_a
    zero = (np.zeros((T, n)), np.zeros((T + 1, n)), np.zeros((T, m)), np.zeros(n))
    return fac, it, res, dirs, lin, sl, zero


@njit(cache=True, error_model="numpy")
def _unconstrained(
    A, B, Q2, R2, c, x0, ulo, uhi, xlo, xhi, E, fixed, ufixv, fac, it, lin, zero, n, m
):
    """No inequality at all: one Riccati solve is the exact answer."""
    P, Huu, Lc, Kg, Acl, pv, kv = fac
    u, x, _tau, lam, _s, _z = it
    _qx, _qu, _qtau, wx, wu, _a, _b = lin
    _zT, zero_qx, zero_u, _zn = zero
    T = u.shape[0]
    if not riccati_factor(A, B, Q2, R2, wx, wu, fixed, P, Huu, Lc, Kg, Acl, n, m):
        return failed_result(T, n, m, x0)
    riccati_solve(B, R2, wu, fixed, ufixv, P, Huu, Lc, Kg, Acl, zero_qx, zero_u, c, x0, pv, kv,
                  x, u, lam, n, m)  # fmt: skip
    zul = np.zeros((T, m))
    zuu = np.zeros((T, m))
    zx = np.zeros((T + 1, n))
    g = np.zeros((T, m))
    fixed_multipliers(B, R2, fixed, u, lam, 0.0, g, zul, zuu, n, m)
    return finish(A, B, Q2, R2, c, x0, ulo, uhi, xlo, xhi, E, u, lam, zul, zuu, zx, zx, 0.0, g, 0,
                  True, 0.0, n, m)  # fmt: skip


@njit(cache=True, error_model="numpy")
def _start(A, B, Q2, R2, c, x0, E, has_E, kind, idx, sgn, h, esg, epi, fixed, ufixv, opts,
           fac, it, res, dirs, lin, zero, ev, n, m):  # fmt: skip
    """The LQ with unit weights on every row (CVXOPT style), then a perfectly centred start.

    ``s_j = max(slack_j, theta)``, ``z_j = mu0 / s_j``. Returns False if the
    factorisation fails. ``ev`` holds ``[sE, zE, wE, sigma_den]``.
    """
    P, Huu, Lc, Kg, Acl, pv, kv = fac
    u, x, tau, lam, s, z = it
    ru, rtau, rx, _rdyn, rp, rc = res
    _du, _dx, _dlam, _dtau, du1, dx1, dlam1 = dirs
    qx, qu, qtau, wx, wu, a, b = lin
    zero_nT, zero_qx, zero_u, zero_n = zero
    T = u.shape[0]
    nc = kind.shape[0]
    barrier_weights(kind, idx, sgn, s, z, wx, wu, a, b, epi, T, m, True)
    if not riccati_factor(A, B, Q2, R2, wx, wu, fixed, P, Huu, Lc, Kg, Acl, n, m):
        return False
    if has_E:
        ev[3] = energy_direction(A, B, R2, fixed, P, Huu, Lc, Kg, Acl, pv, kv, esg, epi, a, b, wu,
                                 ev[2], zero_qx, zero_nT, zero_n, zero_u, qu, du1, dx1,
                                 dlam1, n, m)  # fmt: skip
    for j in range(nc):
        rp[j] = -h[j]
    rpE = -E if has_E else 0.0
    newton_direction(
        A, B, R2, fixed, ufixv, P, Huu, Lc, Kg, Acl, pv, kv,
        kind, idx, sgn, s, z, rp, rc, ev[0], ev[1], ev[2], rpE, 0.0, has_E, esg, epi, a, b, wu,
        ru, rtau, rx, c, x0, du1, ev[3],
        qx, qu, qtau, u, x, lam, tau, dx1, dlam1, n, m,
    )  # fmt: skip
    xs0 = 1.0
    for j in range(nc):
        xs0 = max(xs0, abs(h[j]))
    gs0 = 1.0
    for t in range(T):
        for i in range(m):
            xs0 = max(xs0, abs(u[t, i]))
            acc = 0.0
            for j in range(m):
                acc += R2[i, j] * u[t, j]
            gs0 = max(gs0, abs(acc))
    for t in range(1, T + 1):
        for i in range(n):
            xs0 = max(xs0, abs(x[t, i]))
            acc = 0.0
            for j in range(n):
                acc += Q2[i, j] * x[t, j]
            gs0 = max(gs0, abs(acc))
    theta = opts[1] * xs0
    mu0 = opts[0] * gs0 * xs0
    uf, xf, tf = c_flat(u), c_flat(x), c_flat(tau)
    for j in range(nc):
        s[j] = max(h[j] - gather(kind, idx, sgn, j, uf, xf, tf), theta)
        z[j] = mu0 / s[j]
    if has_E:
        ev[0] = max(E - energy_lhs(u, tau, esg, epi, n, m), theta)
        ev[1] = mu0 / ev[0]
    c_fill(lam, 0.0)
    return True


@njit(cache=True, error_model="numpy")
def _measure(A, B, Q2, R2, c, xlo, xhi, E, has_E, kind, idx, sgn, h, esg, epi, fixed, xs_data,
             it, res, ev, n, m):  # fmt: skip
    """Residuals of the iterate: ``(mu, pres, dres, gap, xs, gs, rpE)`` (relative to the scales)."""
    u, x, tau, lam, s, z = it
    ru, rtau, rx, rdyn, rp, _rc = res
    T = u.shape[0]
    nc = kind.shape[0]
    mu = residuals(A, B, Q2, R2, c, kind, idx, sgn, h, esg, epi, has_E,
                   u, x, tau, lam, s, z, ev[0], ev[1], ru, rtau, rx, rdyn, rp, n, m)  # fmt: skip
    rpE = energy_lhs(u, tau, esg, epi, n, m) - E + ev[0] if has_E else 0.0
    gs = max(1.0, ev[1]) if has_E else 1.0
    xs = xs_data
    pres = abs(rpE)
    dres = 0.0
    for t in range(T):
        for i in range(m):
            xs = max(xs, abs(u[t, i]))
            dres = max(dres, abs(rtau[t, i]))
            if not fixed[t, i]:  # a fixed entry's residual is its box multiplier
                dres = max(dres, abs(ru[t, i]))
        for i in range(n):
            pres = max(pres, abs(rdyn[t, i]))
    for t in range(1, T + 1):
        for i in range(n):
            xs = max(xs, abs(x[t, i]))
            gs = max(gs, abs(lam[t, i]))
            dres = max(dres, abs(rx[t, i]))
    for j in range(nc):
        gs = max(gs, z[j])
        pres = max(pres, abs(rp[j]))
    Jv, _v = objective_violation(Q2, R2, xlo, xhi, E, u, x, n, m)
    ncT = nc + (1 if has_E else 0)
    gap = mu * ncT / max(1.0, abs(Jv))
    return mu, pres / xs, dres / gs, gap, xs, gs, rpE


@njit(cache=True, error_model="numpy")
def _direction(A, B, R2, fixed, kind, idx, sgn, esg, epi, has_E, fac, it, res, dirs, lin, zero,
               ev, rpE, rcE, ds, dz, n, m):  # fmt: skip
    """One Newton direction for the complementarity target in ``rc`` / ``rcE``: ``(dsE, dzE)``."""
    P, Huu, Lc, Kg, Acl, pv, kv = fac
    _u, _x, _tau, _lam, s, z = it
    ru, rtau, rx, rdyn, rp, rc = res
    du, dx, dlam, dtau, du1, dx1, dlam1 = dirs
    qx, qu, qtau, _wx, wu, a, b = lin
    _zT, _zqx, zero_u, zero_n = zero
    sigma = newton_direction(
        A, B, R2, fixed, zero_u, P, Huu, Lc, Kg, Acl, pv, kv,
        kind, idx, sgn, s, z, rp, rc, ev[0], ev[1], ev[2], rpE, rcE, has_E, esg, epi, a, b, wu,
        ru, rtau, rx, rdyn, zero_n, du1, ev[3],
        qx, qu, qtau, du, dx, dlam, dtau, dx1, dlam1, n, m,
    )  # fmt: skip
    slack_directions(kind, idx, sgn, s, z, rp, rc, c_flat(du), c_flat(dx),
                     c_flat(dtau), ds, dz)  # fmt: skip
    dsE = -rpE - sigma
    return dsE, (-rcE - ev[1] * dsE) / ev[0]


@njit(cache=True, error_model="numpy")
def _newton_step(A, B, Q2, R2, kind, idx, sgn, esg, epi, fixed, has_E, opts, mu, rpE,
                 fac, it, res, dirs, lin, zero, sl, ev, trace, k, n, m):  # fmt: skip
    """Factor the Newton matrix, take a predictor-corrector step; False if the factor fails."""
    P, Huu, Lc, Kg, Acl, pv, kv = fac
    u, x, tau, lam, s, z = it
    rc = res[5]
    du, dx, dlam, dtau, du1, dx1, dlam1 = dirs
    _qx, qu, _qtau, wx, wu, a, b = lin
    zero_nT, zero_qx, zero_u, zero_n = zero
    ds, dz, ds_a, dz_a = sl
    T = u.shape[0]
    nc = kind.shape[0]
    barrier_weights(kind, idx, sgn, s, z, wx, wu, a, b, epi, T, m, False)
    if has_E:
        ev[2] = ev[1] / ev[0]
    if not riccati_factor(A, B, Q2, R2, wx, wu, fixed, P, Huu, Lc, Kg, Acl, n, m):
        if k < trace.shape[0]:
            trace[k, 3] = s.min()
            trace[k, 4] = z.min()
            trace[k, 5] = -7.0
        return False
    if has_E:
        ev[3] = energy_direction(A, B, R2, fixed, P, Huu, Lc, Kg, Acl, pv, kv, esg, epi, a, b, wu,
                                 ev[2], zero_qx, zero_nT, zero_n, zero_u, qu, du1, dx1,
                                 dlam1, n, m)  # fmt: skip
    sE, zE = ev[0], ev[1]
    for j in range(nc):  # predictor
        rc[j] = s[j] * z[j]
    dsE_a, dzE_a = _direction(A, B, R2, fixed, kind, idx, sgn, esg, epi, has_E, fac, it, res, dirs,
                              lin, zero, ev, rpE, sE * zE, ds_a, dz_a, n, m)  # fmt: skip
    alpha = step_length(s, z, ds_a, dz_a, sE, zE, dsE_a, dzE_a, has_E)
    mu_aff = 0.0
    for j in range(nc):
        mu_aff += (s[j] + alpha * ds_a[j]) * (z[j] + alpha * dz_a[j])
    if has_E:
        mu_aff += (sE + alpha * dsE_a) * (zE + alpha * dzE_a)
    mu_aff /= nc + (1 if has_E else 0)
    cent = min(1.0, (mu_aff / mu) ** 3 if mu > 0.0 else 0.0)
    for j in range(nc):  # corrector
        rc[j] = s[j] * z[j] + ds_a[j] * dz_a[j] - cent * mu
    rcE = sE * zE + dsE_a * dzE_a - cent * mu
    dsE, dzE = _direction(A, B, R2, fixed, kind, idx, sgn, esg, epi, has_E, fac, it, res, dirs,
                          lin, zero, ev, rpE, rcE, ds, dz, n, m)  # fmt: skip
    alpha = min(1.0, opts[2] * step_length(s, z, ds, dz, sE, zE, dsE, dzE, has_E))
    if k < trace.shape[0]:
        trace[k, 3] = alpha
        trace[k, 4] = cent
    for y, d in ((u, du), (tau, dtau)):
        _axpy(c_flat(y), alpha, c_flat(d))
    for y, d in ((x, dx), (lam, dlam)):
        _axpy(c_flat(y), alpha, c_flat(d))
    _axpy(s, alpha, ds)
    _axpy(z, alpha, dz)
    if has_E:
        ev[0] += alpha * dsE
        ev[1] += alpha * dzE
    return True


@njit(cache=True, error_model="numpy")
def _stop_code(k, max_iter, tol, pres, dres, gap, phist):
    """The code ending the interior point method at iteration ``k``, or -1 to go on."""
    if pres < tol and dres < tol and gap < tol:
        return CODE_OPTIMAL
    if k == max_iter:
        return CODE_INACCURATE
    if k >= 10 and pres > 1e-6 and pres > 0.9 * phist[k - 5]:
        return CODE_FAILED  # the primal residual stalls: most likely infeasible
    return -1


@njit(cache=True, error_model="numpy")
def solve_mpc(
    A, B, C, Q2, R2, ulo, uhi, xlo, xhi, E, x0, S,
    kind, idx, sgn, h, esg, fixed, ufixv, tol, max_iter, polish, trace, opts, n, m,
):  # fmt: skip
    """Solve the MPC QP by the interior point method; see `battery_adv_env.control.qp`.

    Args (shapes): ``ulo``/``uhi``/``esg``/``fixed``/``ufixv`` ``(T, m)``;
    ``xlo``/``xhi`` ``(T+1, n)`` with row 0 unused; ``kind``/``idx``/``sgn``/``h`` the
    flat inequality rows; ``esg`` the known sign of an input entry in the energy row
    (0 where the entry needs an epigraph variable); ``E = inf`` for no budget.

    ``tol`` ends the interior point method (relative residuals and gap), ``polish``
    enables the active-set polish, ``trace`` (shape ``(k, 6)``, may have 0 rows)
    records per iteration ``gap, pres, dres, step, centring, polish rounds`` (a
    negative round count is a failed polish) and ``opts`` is `default_options`.

    Returns ``(code, iterations, u, x, lam, zul, zuu, zxl, zxu, nuE, g, kkt, polished,
    mu, J, violation)``; ``x``, ``lam``, ``zxl``, ``zxu`` have shape ``(T+1, n)``
    (row 0: ``x0`` / unused). ``code`` is `CODE_OPTIMAL`, `CODE_INACCURATE`,
    `CODE_FAILED` or `CODE_BAD_INPUT` (a NaN or inf in ``x0`` or ``S``).
    """
    T = ulo.shape[0]
    c = forcing_term(C, x0, S, n, m)
    if c.shape[0] != T:
        return failed_result(T, n, m, x0, CODE_BAD_INPUT)
    nc = kind.shape[0]
    has_E = math.isfinite(E)
    epi = epigraph_entries(esg, fixed, has_E, n, m)
    xs_data = max(1.0, E) if has_E else 1.0
    for j in range(nc):
        xs_data = max(xs_data, abs(h[j]))
    fac, it, res, dirs, lin, sl, zero = _workspace(T, n, m, nc)
    if nc == 0 and not has_E:
        return _unconstrained(A, B, Q2, R2, c, x0, ulo, uhi, xlo, xhi, E, fixed, ufixv, fac, it,
                              lin, zero, n, m)  # fmt: skip
    ev = np.array([1.0, 1.0, 1.0, 1.0])  # sE, zE, wE, sigma_den
    if not _start(A, B, Q2, R2, c, x0, E, has_E, kind, idx, sgn, h, esg, epi, fixed, ufixv, opts,
                  fac, it, res, dirs, lin, zero, ev, n, m):  # fmt: skip
        return failed_result(T, n, m, x0)
    u, _x, _tau, lam, s, z = it
    phist = np.zeros(max_iter + 1)
    code, iters, mu = CODE_INACCURATE, 0, 0.0
    for k in range(max_iter + 1):
        mu, pres, dres, gap, xs, gs, rpE = _measure(A, B, Q2, R2, c, xlo, xhi, E, has_E, kind, idx,
                                                    sgn, h, esg, epi, fixed, xs_data, it, res,
                                                    ev, n, m)  # fmt: skip
        phist[k] = pres
        if not (math.isfinite(pres) and math.isfinite(dres) and math.isfinite(gap)):
            code = CODE_FAILED
            break
        iters = k
        if k < trace.shape[0]:
            trace[k, 0], trace[k, 1], trace[k, 2] = gap, pres, dres
        if polish and gap < opts[3] and pres < opts[3] and dres < opts[3]:
            pol = polish_from_iterate(A, B, Q2, R2, c, x0, ulo, uhi, E, has_E, kind, idx, sgn, h,
                                      esg, epi, fixed, u, s, z, ev[0], ev[1], gs, xs,
                                      4, n, m)  # fmt: skip
            if k < trace.shape[0]:
                trace[k, 5] = pol[10] if pol[0] else -pol[10]
            if pol[0]:
                return finish(A, B, Q2, R2, c, x0, ulo, uhi, xlo, xhi, E, pol[1], pol[3], pol[4],
                              pol[5], pol[6], pol[7], pol[8], pol[9], k, True, mu,
                              n, m)  # fmt: skip
        stop = _stop_code(k, max_iter, tol, pres, dres, gap, phist)
        if stop >= 0:
            code = stop
            break
        if not _newton_step(A, B, Q2, R2, kind, idx, sgn, esg, epi, fixed, has_E, opts, mu, rpE,
                            fac, it, res, dirs, lin, zero, sl, ev, trace, k, n, m):  # fmt: skip
            code = CODE_FAILED
            break
    if code == CODE_FAILED:
        return failed_result(T, n, m, x0)
    zul, zuu, zxl, zxu, nuE, g = iterate_multipliers(B, R2, kind, idx, sgn, esg, epi, fixed,
                                                      has_E, u, lam, z, ev[1], n, m)  # fmt: skip
    return finish(A, B, Q2, R2, c, x0, ulo, uhi, xlo, xhi, E, u, lam, zul, zuu, zxl, zxu, nuE, g,
                  iters, False, mu, n, m)  # fmt: skip

"""Structured MPC QP solver (numba): Riccati interior point method plus an active-set polish.

The problem (sparse, stage-wise form; ``J`` as in Eq. 2, so the Hessians are ``2Q`` and ``2R``)::

    min  sum_{t=0..T} x_t' Q x_t + sum_{t<T} u_t' R u_t
    s.t. x_{t+1} = A x_t + B u_t + c_t,   x_0 given,   c_t = C S_t
         u_lo <= u_t <= u_hi,   x_lo <= x_t <= x_hi (t = 1..T),   sum_t ||u_t||_1 <= E

Method. A Mehrotra predictor-corrector primal-dual interior point method. All
inequalities are kept in one flat list of "simple" rows ``g_j = sgn_j v_j - h_j <= 0``
on one input or state entry (plus, for the energy budget, the epigraph rows
``+-u - tau <= 0`` of input entries whose sign the box leaves open). The energy row
couples all stages; it enters each Newton system as a rank-one term and is handled
by a Sherman-Morrison step (one extra back-substitution per iteration). The
epigraph variables ``tau`` are eliminated entry by entry. What is left is an LQ
problem solved by a Riccati recursion in ``O(T (n + m)^3)``, written with hand-made
small Cholesky loops and Joseph-form updates (which stay accurate when barrier
weights reach 1e12). Input entries whose box is degenerate (``u_lo == u_hi``) are
fixed exactly.

Start: the LQ with unit weights on every row (as CVXOPT does) gives a point from
which slacks ``s_j = max(slack_j, theta)`` and ``z_j = mu0 / s_j`` make a perfectly
centred start (`default_options`). The primal residual stalling for five
iterations (infeasible problems) ends the run with `CODE_FAILED`; the caller then
lets the reference solver decide.

Once the relative duality gap is below ``polish_gap``, the active set is read off
(``z_j / s_j`` large against the problem's scales) and the equality-constrained QP
on it is solved exactly ("polish"): inputs at a bound or at zero are fixed,
active state rows and the energy row are coupling equalities handled through a
Schur complement of Riccati solves. A few primal-dual active-set rounds correct a
wrong guess (fix what leaves the box, free what has a wrong-signed multiplier).
The polished point is kept only if it is primal and dual feasible, which makes it
a certified KKT point; otherwise the interior point method goes on.

For ``n = m = 1`` a fused kernel (`_solve_scalar`) runs the same algorithm with a
handful of passes over the horizon per iteration (about 12 us per iteration at
``T = 120``). Every solve allocates its own workspaces once (no allocation per
stage or iteration), so the kernels are re-entrant.

The result's status is decided by `kkt_measure` (<= `KKT_OPTIMAL`). Multiplier
conventions are those of `battery_adv_env.control.reference`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = [
    "CODE_BAD_INPUT",
    "CODE_FAILED",
    "CODE_INACCURATE",
    "CODE_OPTIMAL",
    "KKT_OPTIMAL",
    "default_options",
    "kkt_measure",
    "objective_violation",
    "polish_solve",
    "riccati_factor",
    "riccati_solve",
    "solve_mpc",
]

KIND_U, KIND_X, KIND_EPI = 0, 1, 2
#: KKT residual (`kkt_measure`) at or below which a solution is reported optimal.
KKT_OPTIMAL = 1e-8


def default_options() -> np.ndarray:
    """Return the solver's tuning vector.

    Entries: ``[mu0, theta, step, polish_gap, scalar]`` - the centred start's
    complementarity ``mu0 * |grad| * |entry|`` and slack floor ``theta * |entry|``,
    the fraction of the step to the boundary, the relative duality gap below which
    polishing is tried, and whether ``n = m = 1`` uses the fused scalar kernel.
    Tuned on PJM-like and random instances (iterations and time).
    """
    return np.array([1.0, 0.03, 0.99, 0.03, 1.0])


CODE_OPTIMAL, CODE_INACCURATE, CODE_FAILED, CODE_BAD_INPUT = 0, 1, 2, 3


# ----------------------------------------------------------------------------------
# small dense kernels
# ----------------------------------------------------------------------------------
@njit(cache=True, error_model="numpy")
def _chol(L, m):
    """In-place lower Cholesky of the leading ``m x m`` block; False if not positive definite."""
    for j in range(m):
        d = L[j, j]
        for k in range(j):
            d -= L[j, k] * L[j, k]
        if not d > 0.0:
            return False
        d = math.sqrt(d)
        L[j, j] = d
        for i in range(j + 1, m):
            acc = L[i, j]
            for k in range(j):
                acc -= L[i, k] * L[j, k]
            L[i, j] = acc / d
    return True


@njit(cache=True, error_model="numpy")
def _chol_solve(L, b, m):
    """Solve ``L L' y = b`` in place (``L`` from `_chol`)."""
    for i in range(m):
        acc = b[i]
        for k in range(i):
            acc -= L[i, k] * b[k]
        b[i] = acc / L[i, i]
    for i in range(m - 1, -1, -1):
        acc = b[i]
        for k in range(i + 1, m):
            acc -= L[k, i] * b[k]
        b[i] = acc / L[i, i]


# ----------------------------------------------------------------------------------
# Riccati recursion for the LQ problem
#   min sum_t 1/2 u'(R2 + diag wu_t) u + qu_t'u + sum_{t>=1} 1/2 x'(Q2 + diag wx_t) x + qx_t'x
#   s.t. x_{t+1} = A x_t + B u_t + e_t, x_0 = xstart, u_t[i] = ufix_t[i] where fixed_t[i]
# ----------------------------------------------------------------------------------
@njit(cache=True, error_model="numpy")
def riccati_factor(A, B, Q2, R2, wx, wu, fixed, P, Huu, Lc, Kg, Acl):
    """Backward Riccati factorisation (matrices only); returns False on a non-PD pivot.

    Shapes: wx ``(T+1, n)`` (row 0 unused), wu/fixed ``(T, m)``, P ``(T+1, n, n)``,
    Huu/Lc ``(T, m, m)``, Kg ``(T, m, n)``, Acl ``(T, n, n)``.
    """
    T = wu.shape[0]
    n = A.shape[0]
    m = B.shape[1]
    if n == 1 and m == 1:
        return _factor_1(A[0, 0], B[0, 0], Q2[0, 0], R2[0, 0], wx, wu, fixed, P, Huu, Lc, Kg, Acl)
    PB = np.empty((n, m))
    G = np.empty((m, n))
    PAc = np.empty((n, n))
    HK = np.empty((m, n))
    col = np.empty(m)
    for i in range(n):
        for j in range(n):
            P[T, i, j] = Q2[i, j]
        P[T, i, i] += wx[T, i]
    for t in range(T - 1, -1, -1):
        Pn = P[t + 1]
        for i in range(n):
            for j in range(m):
                acc = 0.0
                for k in range(n):
                    acc += Pn[i, k] * B[k, j]
                PB[i, j] = acc
        H = Huu[t]
        for i in range(m):
            for j in range(m):
                acc = R2[i, j]
                for k in range(n):
                    acc += B[k, i] * PB[k, j]
                H[i, j] = acc
            H[i, i] += wu[t, i]
        for i in range(m):
            for j in range(n):
                acc = 0.0
                for k in range(n):
                    acc += PB[k, i] * A[k, j]
                G[i, j] = acc
        L = Lc[t]
        for i in range(m):
            for j in range(m):
                if fixed[t, i] or fixed[t, j]:
                    L[i, j] = 1.0 if i == j else 0.0
                else:
                    L[i, j] = H[i, j]
        if not _chol(L, m):
            return False
        K = Kg[t]
        for j in range(n):
            for i in range(m):
                col[i] = 0.0 if fixed[t, i] else -G[i, j]
            _chol_solve(L, col, m)
            for i in range(m):
                K[i, j] = col[i]
        Ac = Acl[t]
        for i in range(n):
            for j in range(n):
                acc = A[i, j]
                for k in range(m):
                    acc += B[i, k] * K[k, j]
                Ac[i, j] = acc
        if t >= 1:
            # Joseph form: P_t = Q_t + K' Hu K + Acl' P_{t+1} Acl
            for i in range(n):
                for j in range(n):
                    acc = 0.0
                    for k in range(n):
                        acc += Pn[i, k] * Ac[k, j]
                    PAc[i, j] = acc
            for i in range(m):
                for j in range(n):
                    acc = wu[t, i] * K[i, j]
                    for k in range(m):
                        acc += R2[i, k] * K[k, j]
                    HK[i, j] = acc
            Pt = P[t]
            for i in range(n):
                for j in range(i, n):
                    acc = Q2[i, j]
                    for k in range(m):
                        acc += K[k, i] * HK[k, j]
                    for k in range(n):
                        acc += Ac[k, i] * PAc[k, j]
                    if i == j:
                        Pt[i, i] = acc + wx[t, i]
                    else:
                        Pt[i, j] = acc
            for i in range(n):
                for j in range(i):
                    Pt[i, j] = Pt[j, i]
    return True


@njit(cache=True, error_model="numpy")
def _factor_1(a, b, q2, r2, wx, wu, fixed, P, Huu, Lc, Kg, Acl):
    """`riccati_factor` for ``n = m = 1`` (scalar recursion)."""
    T = wu.shape[0]
    p = q2 + wx[T, 0]
    P[T, 0, 0] = p
    for t in range(T - 1, -1, -1):
        hu = r2 + wu[t, 0]
        H = hu + b * b * p
        Huu[t, 0, 0] = H
        if fixed[t, 0]:
            Lc[t, 0, 0] = 1.0
            k = 0.0
        else:
            if not H > 0.0:
                return False
            Lc[t, 0, 0] = math.sqrt(H)
            k = -(b * p * a) / H
        Kg[t, 0, 0] = k
        ac = a + b * k
        Acl[t, 0, 0] = ac
        if t >= 1:
            p = q2 + wx[t, 0] + k * k * hu + ac * ac * p
            P[t, 0, 0] = p
    return True


@njit(cache=True, error_model="numpy")
def _solve_1(a, b, r2, wu, fixed, ufix, P, Huu, Kg, Acl, qx, qu, e, x0, pv, kv, x, u, lam):
    """`riccati_solve` for ``n = m = 1``."""
    T = wu.shape[0]
    p = qx[T, 0]
    pv[T, 0] = p
    for t in range(T - 1, -1, -1):
        Pn = P[t + 1, 0, 0]
        et = e[t, 0]
        k = ufix[t, 0] if fixed[t, 0] else -(qu[t, 0] + b * (Pn * et + p)) / Huu[t, 0, 0]
        kv[t, 0] = k
        if t >= 1:
            y = Pn * (b * k + et) + p
            p = qx[t, 0] + Kg[t, 0, 0] * (qu[t, 0] + (r2 + wu[t, 0]) * k) + Acl[t, 0, 0] * y
            pv[t, 0] = p
    xt = x0
    x[0, 0] = xt
    for t in range(T):
        ut = Kg[t, 0, 0] * xt + kv[t, 0]
        u[t, 0] = ut
        xt = a * xt + b * ut + e[t, 0]
        x[t + 1, 0] = xt
        lam[t + 1, 0] = P[t + 1, 0, 0] * xt + pv[t + 1, 0]


@njit(cache=True, error_model="numpy")
def riccati_solve(
    A, B, R2, wu, fixed, ufix, P, Huu, Lc, Kg, Acl, qx, qu, e, xstart, pv, kv, x, u, lam
):
    """Back-substitution and forward pass for one right-hand side (after `riccati_factor`).

    Fills ``x`` ``(T+1, n)``, ``u`` ``(T, m)`` and the costates ``lam`` ``(T+1, n)``
    (``lam[t]`` is the multiplier of ``x_t = A x_{t-1} + ...``, row 0 unused).
    """
    T = wu.shape[0]
    n = A.shape[0]
    m = B.shape[1]
    if n == 1 and m == 1:
        _solve_1(A[0, 0], B[0, 0], R2[0, 0], wu, fixed, ufix, P, Huu, Kg, Acl, qx, qu, e, xstart[0],
                 pv, kv, x, u, lam)  # fmt: skip
        return
    v1 = np.empty(n)
    v2 = np.empty(n)
    v3 = np.empty(m)
    for i in range(n):
        pv[T, i] = qx[T, i]
    for t in range(T - 1, -1, -1):
        Pn = P[t + 1]
        for i in range(n):
            acc = pv[t + 1, i]
            for k in range(n):
                acc += Pn[i, k] * e[t, k]
            v1[i] = acc
        k_t = kv[t]
        for i in range(m):
            if fixed[t, i]:
                k_t[i] = ufix[t, i]
            else:
                acc = -qu[t, i]
                for k in range(n):
                    acc -= B[k, i] * v1[k]
                for j in range(m):
                    if fixed[t, j]:
                        acc -= Huu[t, i, j] * ufix[t, j]
                k_t[i] = acc
        _chol_solve(Lc[t], k_t, m)
        if t >= 1:
            for i in range(n):
                acc = e[t, i]
                for k in range(m):
                    acc += B[i, k] * k_t[k]
                v2[i] = acc
            for i in range(n):
                acc = pv[t + 1, i]
                for k in range(n):
                    acc += Pn[i, k] * v2[k]
                v1[i] = acc
            for i in range(m):
                acc = qu[t, i] + wu[t, i] * k_t[i]
                for k in range(m):
                    acc += R2[i, k] * k_t[k]
                v3[i] = acc
            for j in range(n):
                acc = qx[t, j]
                for k in range(m):
                    acc += Kg[t, k, j] * v3[k]
                for k in range(n):
                    acc += Acl[t, k, j] * v1[k]
                pv[t, j] = acc
    for i in range(n):
        x[0, i] = xstart[i]
    for t in range(T):
        for i in range(m):
            acc = kv[t, i]
            for j in range(n):
                acc += Kg[t, i, j] * x[t, j]
            u[t, i] = acc
        for i in range(n):
            acc = e[t, i]
            for j in range(n):
                acc += A[i, j] * x[t, j]
            for j in range(m):
                acc += B[i, j] * u[t, j]
            x[t + 1, i] = acc
        for i in range(n):
            acc = pv[t + 1, i]
            for j in range(n):
                acc += P[t + 1, i, j] * x[t + 1, j]
            lam[t + 1, i] = acc


# ----------------------------------------------------------------------------------
# KKT measure (shared by every solver path)
# ----------------------------------------------------------------------------------
@njit(cache=True, error_model="numpy")
def kkt_measure(A, B, Q2, R2, c, x0, ulo, uhi, xlo, xhi, E, u, lam, zul, zuu, zxl, zxu, nuE, g, x):
    """Roll ``u`` out into ``x`` and return the scale-aware KKT residual of the plan.

    ``xlo``/``xhi``/``zxl``/``zxu``/``lam`` have shape ``(T+1, n)`` (row 0 unused).
    The residual is the max of: stationarity / gs, primal violation / xs,
    complementarity / (gs xs), negative multipliers / gs, where ``gs`` is
    ``max(1, largest term of the stationarity equations)`` and ``xs`` is
    ``max(1, largest |u|, |x| or finite bound)``.
    """
    T = u.shape[0]
    n = A.shape[0]
    m = B.shape[1]
    for i in range(n):
        x[0, i] = x0[i]
    for t in range(T):
        for i in range(n):
            acc = c[t, i]
            for j in range(n):
                acc += A[i, j] * x[t, j]
            for j in range(m):
                acc += B[i, j] * u[t, j]
            x[t + 1, i] = acc
    gs = 1.0
    xs = 1.0
    stat = 0.0
    for t in range(T):
        for i in range(m):
            r = 0.0
            for j in range(m):
                v = R2[i, j] * u[t, j]
                r += v
                gs = max(gs, abs(v))
            for j in range(n):
                v = B[j, i] * lam[t + 1, j]
                r += v
                gs = max(gs, abs(v))
            r += -zul[t, i] + zuu[t, i] + nuE * g[t, i]
            gs = max(gs, abs(zul[t, i]), abs(zuu[t, i]), abs(nuE * g[t, i]))
            stat = max(stat, abs(r))
            xs = max(xs, abs(u[t, i]))
            if math.isfinite(ulo[t, i]):
                xs = max(xs, abs(ulo[t, i]))
            if math.isfinite(uhi[t, i]):
                xs = max(xs, abs(uhi[t, i]))
    for t in range(1, T + 1):
        for i in range(n):
            r = -lam[t, i] - zxl[t, i] + zxu[t, i]
            gs = max(gs, abs(lam[t, i]), abs(zxl[t, i]), abs(zxu[t, i]))
            for j in range(n):
                v = Q2[i, j] * x[t, j]
                r += v
                gs = max(gs, abs(v))
                if t < T:
                    v = A[j, i] * lam[t + 1, j]
                    r += v
                    gs = max(gs, abs(v))
            stat = max(stat, abs(r))
            xs = max(xs, abs(x[t, i]))
            if math.isfinite(xlo[t, i]):
                xs = max(xs, abs(xlo[t, i]))
            if math.isfinite(xhi[t, i]):
                xs = max(xs, abs(xhi[t, i]))
    prim = 0.0
    comp = 0.0
    dual = 0.0
    l1 = 0.0
    sub = 0.0
    for t in range(T):
        for i in range(m):
            ui = u[t, i]
            l1 += abs(ui)
            if math.isfinite(ulo[t, i]):
                prim = max(prim, ulo[t, i] - ui)
                comp = max(comp, abs(zul[t, i] * (ui - ulo[t, i])))
            else:
                dual = max(dual, abs(zul[t, i]))
            if math.isfinite(uhi[t, i]):
                prim = max(prim, ui - uhi[t, i])
                comp = max(comp, abs(zuu[t, i] * (uhi[t, i] - ui)))
            else:
                dual = max(dual, abs(zuu[t, i]))
            dual = max(dual, -zul[t, i], -zuu[t, i])
            if nuE != 0.0:
                sub = max(sub, abs(g[t, i]) - 1.0)
                comp = max(comp, abs(nuE * (abs(ui) - g[t, i] * ui)))
    for t in range(1, T + 1):
        for i in range(n):
            xi = x[t, i]
            if math.isfinite(xlo[t, i]):
                prim = max(prim, xlo[t, i] - xi)
                comp = max(comp, abs(zxl[t, i] * (xi - xlo[t, i])))
            else:
                dual = max(dual, abs(zxl[t, i]))
            if math.isfinite(xhi[t, i]):
                prim = max(prim, xi - xhi[t, i])
                comp = max(comp, abs(zxu[t, i] * (xhi[t, i] - xi)))
            else:
                dual = max(dual, abs(zxu[t, i]))
            dual = max(dual, -zxl[t, i], -zxu[t, i])
    if math.isfinite(E):
        xs = max(xs, E)
        prim = max(prim, l1 - E)
        comp = max(comp, abs(nuE * (E - l1)))
        dual = max(dual, -nuE)
    else:
        dual = max(dual, abs(nuE))
    return max(stat / gs, prim / xs, comp / (gs * xs), dual / gs, sub)


# ----------------------------------------------------------------------------------
# interior point helpers
# ----------------------------------------------------------------------------------
@njit(cache=True, error_model="numpy")
def _gather(kind, idx, sgn, j, uf, xf, tauf):
    """Return ``G_j v`` for the flat row ``j``."""
    k = kind[j]
    if k == KIND_U:
        return sgn[j] * uf[idx[j]]
    if k == KIND_X:
        return sgn[j] * xf[idx[j]]
    return sgn[j] * uf[idx[j]] - tauf[idx[j]]


@njit(cache=True, error_model="numpy")
def _direction(
    A, B, R2, fixed, ufix, P, Huu, Lc, Kg, Acl, pv, kv,
    kind, idx, sgn, s, z, rp, rc, sE, zE, wE, rpE, rcE, has_E, esg, epi, a, b, wu,
    ru, rtau, rx, rdyn, xstart, du1, sig_den,
    qx, qu, qtau, du, dx, dlam, dtau, dx1, dlam1,
):  # fmt: skip
    """Solve one Newton system; returns ``sigma = a_E' dv`` (the energy-row step)."""
    T, m = du.shape
    n = dx.shape[1]
    qxf = qx.reshape(-1)
    quf = qu.reshape(-1)
    qtf = qtau.reshape(-1)
    qxf[:] = rx.reshape(-1)
    quf[:] = ru.reshape(-1)
    qtf[:] = rtau.reshape(-1)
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
    riccati_solve(
        A, B, R2, wu, fixed, ufix, P, Huu, Lc, Kg, Acl, qx, qu, rdyn, xstart, pv, kv, dx, du, dlam
    )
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
def _step_len(s, z, ds, dz, sE, zE, dsE, dzE, has_E):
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
def _slack_dirs(kind, idx, sgn, s, z, rp, rc, duf, dxf, dtauf, ds, dz):
    for j in range(kind.shape[0]):
        ds[j] = -rp[j] - _gather(kind, idx, sgn, j, duf, dxf, dtauf)
        dz[j] = (-rc[j] - z[j] * ds[j]) / s[j]


# ----------------------------------------------------------------------------------
# active-set polish: equality-constrained QP solved exactly
# ----------------------------------------------------------------------------------
@njit(cache=True, error_model="numpy")
def polish_solve(
    A, B, Q2, R2, c, x0, ulo, uhi, E, ucode, gsign, energy_row, row_idx, row_sgn, row_h
):
    """Solve the QP with inputs fixed by ``ucode`` and the given coupling equalities.

    ``ucode`` ``(T, m)``: 0 free, 1 at ``ulo``, 2 at ``uhi``, 3 fixed at zero,
    4 fixed (``ulo == uhi``). ``gsign`` ``(T, m)``: sign of each free entry in the
    energy row (used if ``energy_row``). State rows: ``x.flat[row_idx] == row_h``
    (flat index into the ``(T+1, n)`` states); ``row_sgn`` tells a lower (-1) from an
    upper (+1) bound.

    Returns ``(ok, u, x, lam, zul, zuu, zxl, zxu, nuE, g)``; ``ok`` is False if a
    factorisation failed (degenerate active set).
    """
    T = ulo.shape[0]
    n = A.shape[0]
    m = B.shape[1]
    fixed = ucode != 0
    ufix = np.zeros((T, m))
    for t in range(T):
        for i in range(m):
            cd = ucode[t, i]
            if cd == 1 or cd == 4:
                ufix[t, i] = ulo[t, i]
            elif cd == 2:
                ufix[t, i] = uhi[t, i]
    P = np.empty((T + 1, n, n))
    Huu = np.empty((T, m, m))
    Lc = np.empty((T, m, m))
    Kg = np.empty((T, m, n))
    Acl = np.empty((T, n, n))
    pv = np.empty((T + 1, n))
    kv = np.empty((T, m))
    wx = np.zeros((T + 1, n))
    wu = np.zeros((T, m))
    u = np.empty((T, m))
    x = np.empty((T + 1, n))
    lam = np.zeros((T + 1, n))
    zul = np.zeros((T, m))
    zuu = np.zeros((T, m))
    zxl = np.zeros((T + 1, n))
    zxu = np.zeros((T + 1, n))
    g = np.zeros((T, m))
    nuE = 0.0
    bad = (False, u, x, lam, zul, zuu, zxl, zxu, nuE, g)
    if not riccati_factor(A, B, Q2, R2, wx, wu, fixed, P, Huu, Lc, Kg, Acl):
        return bad
    qx0 = np.zeros((T + 1, n))
    qu0 = np.zeros((T, m))
    riccati_solve(
        A, B, R2, wu, fixed, ufix, P, Huu, Lc, Kg, Acl, qx0, qu0, c, x0, pv, kv, x, u, lam
    )
    has_row_E = False
    dE = 0.0
    if energy_row:
        dE = E
        for t in range(T):
            for i in range(m):
                if fixed[t, i]:
                    dE -= abs(ufix[t, i])
                else:
                    has_row_E = True
    nrow = row_idx.shape[0] + (1 if has_row_E else 0)
    if nrow > 0:
        off = 1 if has_row_E else 0
        Uj = np.empty((nrow, T, m))
        Xj = np.empty((nrow, T + 1, n))
        Lj = np.zeros((nrow, T + 1, n))
        zero_e = np.zeros((T, n))
        zero_x = np.zeros(n)
        qx = np.zeros((T + 1, n))
        qu = np.zeros((T, m))
        qxf = qx.reshape(-1)
        for r in range(nrow):
            if has_row_E and r == 0:
                for t in range(T):
                    for i in range(m):
                        qu[t, i] = 0.0 if fixed[t, i] else gsign[t, i]
            else:
                qu[:, :] = 0.0
                qxf[row_idx[r - off]] = 1.0
            riccati_solve(
                A, B, R2, wu, fixed, qu0, P, Huu, Lc, Kg, Acl, qx, qu, zero_e, zero_x, pv, kv,
                Xj[r], Uj[r], Lj[r],
            )  # fmt: skip
            if not (has_row_E and r == 0):
                qxf[row_idx[r - off]] = 0.0
        # Schur complement  Sc[i, j] = D_i v_j  (negative definite), rhs = d - D v0
        Sc = np.empty((nrow, nrow))
        rhs = np.empty(nrow)
        xf = x.reshape(-1)
        for r in range(nrow):
            if has_row_E and r == 0:
                acc = 0.0
                for t in range(T):
                    for i in range(m):
                        if not fixed[t, i]:
                            acc += gsign[t, i] * u[t, i]
                rhs[r] = dE - acc
                for q in range(nrow):
                    acc = 0.0
                    for t in range(T):
                        for i in range(m):
                            if not fixed[t, i]:
                                acc += gsign[t, i] * Uj[q, t, i]
                    Sc[r, q] = -acc
            else:
                ri = row_idx[r - off]
                rhs[r] = row_h[r - off] - xf[ri]
                for q in range(nrow):
                    Sc[r, q] = -Xj[q].reshape(-1)[ri]
        for r in range(nrow):
            rhs[r] = -rhs[r]
        # symmetrise (exact symmetry holds in exact arithmetic)
        for r in range(nrow):
            for q in range(r):
                avg = 0.5 * (Sc[r, q] + Sc[q, r])
                Sc[r, q] = avg
                Sc[q, r] = avg
        if not _chol(Sc, nrow):
            return bad
        _chol_solve(Sc, rhs, nrow)
        for r in range(nrow):
            nu = rhs[r]
            u += nu * Uj[r]
            x += nu * Xj[r]
            lam += nu * Lj[r]
            if has_row_E and r == 0:
                nuE = nu
            else:
                ri = row_idx[r - off]
                if row_sgn[r - off] > 0:
                    zxu.reshape(-1)[ri] = nu
                else:
                    zxl.reshape(-1)[ri] = -nu
    # box multipliers and the energy subgradient from input stationarity
    for t in range(T):
        for i in range(m):
            rho = 0.0
            for j in range(m):
                rho += R2[i, j] * u[t, j]
            for j in range(n):
                rho += B[j, i] * lam[t + 1, j]
            cd = ucode[t, i]
            if cd == 0:
                g[t, i] = gsign[t, i] if has_row_E else (1.0 if u[t, i] >= 0.0 else -1.0)
                continue
            v = ufix[t, i]
            if v != 0.0:
                gi = 1.0 if v > 0.0 else -1.0
                rem = rho + nuE * gi
            else:
                gi = 0.0
                if nuE > 0.0:
                    gi = min(1.0, max(-1.0, -rho / nuE))
                rem = rho + nuE * gi
            g[t, i] = gi
            if cd == 1:
                zul[t, i] = rem
            elif cd == 2:
                zuu[t, i] = -rem
            elif cd == 4:
                if rem >= 0.0:
                    zul[t, i] = rem
                else:
                    zuu[t, i] = -rem
            elif cd == 3 and rem != 0.0:
                # a zero entry strictly inside the box carries no box multiplier; the
                # remainder (nonzero only for a wrong active set) is left to the KKT check
                if rem > 0.0 and ulo[t, i] == 0.0:
                    zul[t, i] = rem
                elif rem < 0.0 and uhi[t, i] == 0.0:
                    zuu[t, i] = -rem
                else:
                    g[t, i] = gi  # keep; stationarity residual will show |rem|
    return (True, u, x, lam, zul, zuu, zxl, zxu, nuE, g)


@njit(cache=True, error_model="numpy")
def _stat_u_residual(B, R2, u, lam, zul, zuu, nuE, g):
    """Largest |input stationarity residual| (used to verify a polished point)."""
    T, m = u.shape
    n = B.shape[0]
    worst = 0.0
    for t in range(T):
        for i in range(m):
            r = -zul[t, i] + zuu[t, i] + nuE * g[t, i]
            for j in range(m):
                r += R2[i, j] * u[t, j]
            for j in range(n):
                r += B[j, i] * lam[t + 1, j]
            worst = max(worst, abs(r))
    return worst


# ----------------------------------------------------------------------------------
# the interior point method
# ----------------------------------------------------------------------------------
@njit(cache=True, error_model="numpy")
def solve_mpc(
    A, B, C, Q2, R2, ulo, uhi, xlo, xhi, E, x0, S,
    kind, idx, sgn, h, esg, fixed, ufixv, tol, max_iter, polish, trace, opts,
):  # fmt: skip
    """Solve the MPC QP; see the module docstring.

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
    n = A.shape[0]
    m = B.shape[1]
    for i in range(x0.shape[0]):
        if not math.isfinite(x0[i]):
            return _pack_fail(T, n, m, x0, CODE_BAD_INPUT)
    for t in range(S.shape[0]):
        for j in range(S.shape[1]):
            if not math.isfinite(S[t, j]):
                return _pack_fail(T, n, m, x0, CODE_BAD_INPUT)
    if n == 1 and m == 1 and opts[4] != 0.0 and (kind.shape[0] > 0 or math.isfinite(E)):
        return _solve_scalar(A, B, C, Q2, R2, ulo, uhi, xlo, xhi, E, x0, S, kind, idx, sgn, h, esg,
                             fixed, ufixv, tol, max_iter, polish, trace, opts)  # fmt: skip
    nc = kind.shape[0]
    has_E = math.isfinite(E)
    c = np.empty((T, n))
    for t in range(T):
        for i in range(n):
            acc = 0.0
            for j in range(C.shape[1]):
                acc += C[i, j] * S[t, j]
            c[t, i] = acc
    epi = np.zeros((T, m), dtype=np.bool_)
    n_epi = 0
    if has_E:
        for t in range(T):
            for i in range(m):
                if esg[t, i] == 0.0 and not fixed[t, i]:
                    epi[t, i] = True
                    n_epi += 1
    # ---- workspaces (allocated once per solve) ----
    P = np.empty((T + 1, n, n))
    Huu = np.empty((T, m, m))
    Lc = np.empty((T, m, m))
    Kg = np.empty((T, m, n))
    Acl = np.empty((T, n, n))
    pv = np.empty((T + 1, n))
    kv = np.empty((T, m))
    u = np.empty((T, m))
    x = np.empty((T + 1, n))
    tau = np.zeros((T, m))
    lam = np.zeros((T + 1, n))
    du = np.empty((T, m))
    dx = np.empty((T + 1, n))
    dlam = np.zeros((T + 1, n))
    dtau = np.zeros((T, m))
    du1 = np.zeros((T, m))
    dx1 = np.zeros((T + 1, n))
    dlam1 = np.zeros((T + 1, n))
    ru = np.zeros((T, m))
    rtau = np.zeros((T, m))
    rx = np.zeros((T + 1, n))
    rdyn = np.zeros((T, n))
    qx = np.zeros((T + 1, n))
    qu = np.zeros((T, m))
    qtau = np.zeros((T, m))
    wx = np.zeros((T + 1, n))
    wu = np.zeros((T, m))
    a = np.ones((T, m))
    b = np.zeros((T, m))
    s = np.ones(nc)
    z = np.ones(nc)
    rp = np.empty(nc)
    rc = np.zeros(nc)
    ds = np.empty(nc)
    dz = np.empty(nc)
    ds_a = np.empty(nc)
    dz_a = np.empty(nc)
    zero_nT = np.zeros((T, n))
    zero_qx = np.zeros((T + 1, n))
    zero_u = np.zeros((T, m))
    zero_n = np.zeros(n)
    uf = u.reshape(-1)
    xf = x.reshape(-1)
    tf = tau.reshape(-1)
    duf = du.reshape(-1)
    dxf = dx.reshape(-1)
    dtf = dtau.reshape(-1)
    sE = 1.0
    zE = 1.0
    wE = 1.0
    xs_data = 1.0
    for j in range(nc):
        xs_data = max(xs_data, abs(h[j]))
    if has_E:
        xs_data = max(xs_data, E)
    ncT = nc + (1 if has_E else 0)

    # ---- no inequality at all: one Riccati solve is the exact answer ----
    if ncT == 0:
        if not riccati_factor(A, B, Q2, R2, wx, wu, fixed, P, Huu, Lc, Kg, Acl):
            return _pack_fail(T, n, m, x0)
        riccati_solve(
            A,
            B,
            R2,
            wu,
            fixed,
            ufixv,
            P,
            Huu,
            Lc,
            Kg,
            Acl,
            zero_qx,
            zero_u,
            c,
            x0,
            pv,
            kv,
            x,
            u,
            lam,
        )
        zul = np.zeros((T, m))
        zuu = np.zeros((T, m))
        zx = np.zeros((T + 1, n))
        for t in range(T):
            for i in range(m):
                if fixed[t, i]:
                    rho = 0.0
                    for j in range(m):
                        rho += R2[i, j] * u[t, j]
                    for j in range(n):
                        rho += B[j, i] * lam[t + 1, j]
                    if rho >= 0.0:
                        zul[t, i] = rho
                    else:
                        zuu[t, i] = -rho
        return _finish(A, B, Q2, R2, c, x0, ulo, uhi, xlo, xhi, E, u, lam, zul, zuu, zx, zx, 0.0,
                       np.zeros((T, m)), 0, True, 0.0, tol)  # fmt: skip

    # ---- initial point: the LQ with unit weights on every row (CVXOPT style) ----
    _weights(kind, idx, sgn, s, z, wx, wu, a, b, epi, T, m, True)
    if not riccati_factor(A, B, Q2, R2, wx, wu, fixed, P, Huu, Lc, Kg, Acl):
        return _pack_fail(T, n, m, x0)
    sig_den = 1.0
    if has_E:
        sig_den = _energy_direction(A, B, R2, fixed, P, Huu, Lc, Kg, Acl, pv, kv, esg, epi, a, b,
                                    wu, wE, zero_qx, zero_nT, zero_n, zero_u, qu, du1, dx1,
                                    dlam1)  # fmt: skip
    for j in range(nc):
        rp[j] = -h[j]
    rpE = -E if has_E else 0.0
    _direction(
        A, B, R2, fixed, ufixv, P, Huu, Lc, Kg, Acl, pv, kv,
        kind, idx, sgn, s, z, rp, rc, sE, zE, wE, rpE, 0.0, has_E, esg, epi, a, b, wu,
        ru, rtau, rx, c, x0, du1, sig_den,
        qx, qu, qtau, u, x, lam, tau, dx1, dlam1,
    )  # fmt: skip
    # a perfectly centred start: s_j = max(slack_j, theta), z_j = mu0 / s_j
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
    for j in range(nc):
        gj = _gather(kind, idx, sgn, j, uf, xf, tf) - h[j]
        s[j] = max(-gj, theta)
        z[j] = mu0 / s[j]
    if has_E:
        gE = _energy_lhs(u, tau, esg, epi) - E
        sE = max(-gE, theta)
        zE = mu0 / sE
    lam[:, :] = 0.0

    iters = 0
    phist = np.zeros(max_iter + 1)
    code = CODE_INACCURATE
    mu = 0.0
    for it in range(max_iter + 1):
        # ---- residuals ----
        mu = _residuals(A, B, Q2, R2, c, kind, idx, sgn, h, esg, epi, E, has_E,
                        u, x, tau, lam, s, z, sE, zE, ru, rtau, rx, rdyn, rp)  # fmt: skip
        rpE = 0.0
        if has_E:
            rpE = _energy_lhs(u, tau, esg, epi) - E + sE
        # scales
        gs = 1.0
        xs = xs_data
        for t in range(T):
            for i in range(m):
                xs = max(xs, abs(u[t, i]))
        for t in range(1, T + 1):
            for i in range(n):
                xs = max(xs, abs(x[t, i]))
                gs = max(gs, abs(lam[t, i]))
        for j in range(nc):
            gs = max(gs, z[j])
        if has_E:
            gs = max(gs, zE)
        pres = 0.0
        for j in range(nc):
            pres = max(pres, abs(rp[j]))
        pres = max(pres, abs(rpE))
        for t in range(T):
            for i in range(n):
                pres = max(pres, abs(rdyn[t, i]))
        dres = 0.0
        for t in range(T):
            for i in range(m):
                dres = max(dres, abs(rtau[t, i]))
                if not fixed[t, i]:  # a fixed entry's residual is its box multiplier
                    dres = max(dres, abs(ru[t, i]))
        for t in range(1, T + 1):
            for i in range(n):
                dres = max(dres, abs(rx[t, i]))
        pres /= xs
        dres /= gs
        Jv, _v = objective_violation(Q2, R2, xlo, xhi, E, u, x)
        gap = mu * ncT / max(1.0, abs(Jv))
        phist[it] = pres
        if not (math.isfinite(pres) and math.isfinite(dres) and math.isfinite(gap)):
            code = CODE_FAILED
            break
        iters = it
        if it < trace.shape[0]:
            trace[it, 0] = gap
            trace[it, 1] = pres
            trace[it, 2] = dres
        # ---- polish attempt once the active set is likely identified ----
        if polish and gap < opts[3] and pres < opts[3] and dres < opts[3]:
            res = _try_polish(A, B, Q2, R2, c, x0, ulo, uhi, xlo, xhi, E, has_E, kind, idx, sgn, h,
                              esg, epi, fixed, u, tau, s, z, sE, zE, gs, xs, 4)  # fmt: skip
            if it < trace.shape[0]:
                trace[it, 5] = res[10] if res[0] else -res[10]
            if res[0]:
                return _finish(A, B, Q2, R2, c, x0, ulo, uhi, xlo, xhi, E, res[1], res[3], res[4],
                               res[5], res[6], res[7], res[8], res[9], it, True, mu,
                               tol)  # fmt: skip
        if pres < tol and dres < tol and gap < tol:
            code = CODE_OPTIMAL
            break
        if it == max_iter:
            break
        if it >= 10 and pres > 1e-6 and pres > 0.9 * phist[it - 5]:
            # the primal residual stalls: most likely infeasible; let the caller decide
            code = CODE_FAILED
            break
        # ---- Newton matrix ----
        _weights(kind, idx, sgn, s, z, wx, wu, a, b, epi, T, m, False)
        if has_E:
            wE = zE / sE
        if not riccati_factor(A, B, Q2, R2, wx, wu, fixed, P, Huu, Lc, Kg, Acl):
            code = CODE_FAILED
            if it < trace.shape[0]:
                trace[it, 5] = -7.0
                trace[it, 3] = s.min()
                trace[it, 4] = z.min()
            break
        if has_E:
            sig_den = _energy_direction(A, B, R2, fixed, P, Huu, Lc, Kg, Acl, pv, kv, esg, epi, a,
                                        b, wu, wE, zero_qx, zero_nT, zero_n, zero_u, qu, du1, dx1,
                                        dlam1)  # fmt: skip
        # ---- predictor ----
        for j in range(nc):
            rc[j] = s[j] * z[j]
        rcE = sE * zE
        sigma = _direction(
            A, B, R2, fixed, zero_u, P, Huu, Lc, Kg, Acl, pv, kv,
            kind, idx, sgn, s, z, rp, rc, sE, zE, wE, rpE, rcE, has_E, esg, epi, a, b, wu,
            ru, rtau, rx, rdyn, zero_n, du1, sig_den,
            qx, qu, qtau, du, dx, dlam, dtau, dx1, dlam1,
        )  # fmt: skip
        _slack_dirs(kind, idx, sgn, s, z, rp, rc, duf, dxf, dtf, ds_a, dz_a)
        dsE_a = -rpE - sigma
        dzE_a = (-rcE - zE * dsE_a) / sE
        alpha = _step_len(s, z, ds_a, dz_a, sE, zE, dsE_a, dzE_a, has_E)
        mu_aff = 0.0
        for j in range(nc):
            mu_aff += (s[j] + alpha * ds_a[j]) * (z[j] + alpha * dz_a[j])
        if has_E:
            mu_aff += (sE + alpha * dsE_a) * (zE + alpha * dzE_a)
        mu_aff /= ncT
        cent = (mu_aff / mu) ** 3 if mu > 0.0 else 0.0
        cent = min(1.0, cent)
        # ---- corrector ----
        for j in range(nc):
            rc[j] = s[j] * z[j] + ds_a[j] * dz_a[j] - cent * mu
        rcE = sE * zE + dsE_a * dzE_a - cent * mu
        sigma = _direction(
            A, B, R2, fixed, zero_u, P, Huu, Lc, Kg, Acl, pv, kv,
            kind, idx, sgn, s, z, rp, rc, sE, zE, wE, rpE, rcE, has_E, esg, epi, a, b, wu,
            ru, rtau, rx, rdyn, zero_n, du1, sig_den,
            qx, qu, qtau, du, dx, dlam, dtau, dx1, dlam1,
        )  # fmt: skip
        _slack_dirs(kind, idx, sgn, s, z, rp, rc, duf, dxf, dtf, ds, dz)
        dsE = -rpE - sigma
        dzE = (-rcE - zE * dsE) / sE
        alpha = _step_len(s, z, ds, dz, sE, zE, dsE, dzE, has_E)
        alpha = min(1.0, opts[2] * alpha)
        if it < trace.shape[0]:
            trace[it, 3] = alpha
            trace[it, 4] = cent
        for t in range(T):
            for i in range(m):
                u[t, i] += alpha * du[t, i]
                tau[t, i] += alpha * dtau[t, i]
        for t in range(T + 1):
            for i in range(n):
                x[t, i] += alpha * dx[t, i]
                lam[t, i] += alpha * dlam[t, i]
        for j in range(nc):
            s[j] += alpha * ds[j]
            z[j] += alpha * dz[j]
        if has_E:
            sE += alpha * dsE
            zE += alpha * dzE
    # ---- no polish (or it failed): report the interior point iterate ----
    zul = np.zeros((T, m))
    zuu = np.zeros((T, m))
    zxl = np.zeros((T + 1, n))
    zxu = np.zeros((T + 1, n))
    g = np.zeros((T, m))
    for j in range(nc):
        k = kind[j]
        if k == KIND_U:
            if sgn[j] > 0:
                zuu.reshape(-1)[idx[j]] = z[j]
            else:
                zul.reshape(-1)[idx[j]] = z[j]
        elif k == KIND_X:
            if sgn[j] > 0:
                zxu.reshape(-1)[idx[j]] = z[j]
            else:
                zxl.reshape(-1)[idx[j]] = z[j]
        else:
            g.reshape(-1)[idx[j]] += sgn[j] * z[j]
    nuE = zE if has_E else 0.0
    if has_E and nuE > 0.0:
        for t in range(T):
            for i in range(m):
                if epi[t, i]:
                    g[t, i] /= nuE
                else:
                    g[t, i] = esg[t, i]
    # fixed entries: their multiplier is whatever balances input stationarity
    for t in range(T):
        for i in range(m):
            if fixed[t, i]:
                rho = nuE * g[t, i]
                for j in range(m):
                    rho += R2[i, j] * u[t, j]
                for j in range(B.shape[0]):
                    rho += B[j, i] * lam[t + 1, j]
                if rho >= 0.0:
                    zul[t, i] = rho
                else:
                    zuu[t, i] = -rho
    if code == CODE_FAILED:
        return _pack_fail(T, n, m, x0)
    return _finish(A, B, Q2, R2, c, x0, ulo, uhi, xlo, xhi, E, u, lam, zul, zuu, zxl, zxu,
                   nuE, g, iters, False, mu, tol)  # fmt: skip


@njit(cache=True, error_model="numpy")
def _pack_fail(T, n, m, x0, code=CODE_FAILED):
    x = np.zeros((T + 1, n))
    for i in range(n):
        x[0, i] = x0[i]
    return (
        code, 0, np.zeros((T, m)), x, np.zeros((T + 1, n)), np.zeros((T, m)),
        np.zeros((T, m)), np.zeros((T + 1, n)), np.zeros((T + 1, n)), 0.0, np.zeros((T, m)),
        np.inf, False, np.inf, np.inf, np.inf,
    )  # fmt: skip


@njit(cache=True, error_model="numpy")
def _finish(A, B, Q2, R2, c, x0, ulo, uhi, xlo, xhi, E, u, lam, zul, zuu, zxl, zxu, nuE, g,
            iters, polished, mu, tol):  # fmt: skip
    T, _m = u.shape
    n = A.shape[0]
    x = np.empty((T + 1, n))
    kkt = kkt_measure(
        A, B, Q2, R2, c, x0, ulo, uhi, xlo, xhi, E, u, lam, zul, zuu, zxl, zxu, nuE, g, x
    )
    code = CODE_OPTIMAL if kkt <= KKT_OPTIMAL else CODE_INACCURATE
    if not math.isfinite(kkt):
        code = CODE_FAILED
    obj, viol = objective_violation(Q2, R2, xlo, xhi, E, u, x)
    return (code, iters, u, x, lam, zul, zuu, zxl, zxu, nuE, g, kkt, polished, mu, obj, viol)


@njit(cache=True, error_model="numpy")
def objective_violation(Q2, R2, xlo, xhi, E, u, x):
    """Return ``(J, violation)``: the cost of Eq. (2) and the total violation.

    The violation sums the excess over the state bounds (``xlo``/``xhi`` of shape
    ``(T+1, n)``) and over the energy budget.
    """
    T, m = u.shape
    n = x.shape[1]
    J = 0.0
    viol = 0.0
    l1 = 0.0
    for t in range(T + 1):
        for i in range(n):
            acc = 0.0
            for j in range(n):
                acc += Q2[i, j] * x[t, j]
            J += 0.5 * x[t, i] * acc
            if t >= 1:
                viol += max(0.0, x[t, i] - xhi[t, i]) + max(0.0, xlo[t, i] - x[t, i])
    for t in range(T):
        for i in range(m):
            acc = 0.0
            for j in range(m):
                acc += R2[i, j] * u[t, j]
            J += 0.5 * u[t, i] * acc
            l1 += abs(u[t, i])
    if math.isfinite(E):
        viol += max(0.0, l1 - E)
    return J, viol


@njit(cache=True, error_model="numpy")
def _weights(kind, idx, sgn, s, z, wx, wu, a, b, epi, T, m, unit):
    """Fill the diagonal Hessian terms ``sum_j w_j G_j' G_j`` (tau eliminated)."""
    wx[:, :] = 0.0
    wu[:, :] = 0.0
    a[:, :] = 0.0
    b[:, :] = 0.0
    wxf = wx.reshape(-1)
    wuf = wu.reshape(-1)
    af = a.reshape(-1)
    bf = b.reshape(-1)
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
def _energy_direction(A, B, R2, fixed, P, Huu, Lc, Kg, Acl, pv, kv, esg, epi, a, b, wu, wE,
                      zero_qx, zero_nT, zero_n, zero_u, qu, du1, dx1, dlam1):  # fmt: skip
    """Response to the energy row's rank-one term; returns the Sherman-Morrison denominator."""
    T, m = qu.shape
    for t in range(T):
        for i in range(m):
            if epi[t, i]:
                qu[t, i] = -b[t, i] / a[t, i] * wE
            else:
                qu[t, i] = esg[t, i] * wE
    riccati_solve(A, B, R2, wu, fixed, zero_u, P, Huu, Lc, Kg, Acl, zero_qx, qu, zero_nT,
                  zero_n, pv, kv, dx1, du1, dlam1)  # fmt: skip
    den = 1.0
    for t in range(T):
        for i in range(m):
            if epi[t, i]:
                den += (b[t, i] * du1[t, i] + wE) / a[t, i]
            else:
                den -= esg[t, i] * du1[t, i]
    return den


@njit(cache=True, error_model="numpy")
def _energy_lhs(u, tau, esg, epi):
    T, m = u.shape
    acc = 0.0
    for t in range(T):
        for i in range(m):
            acc += tau[t, i] if epi[t, i] else esg[t, i] * u[t, i]
    return acc


@njit(cache=True, error_model="numpy")
def _residuals(A, B, Q2, R2, c, kind, idx, sgn, h, esg, epi, E, has_E,
               u, x, tau, lam, s, z, sE, zE, ru, rtau, rx, rdyn, rp):  # fmt: skip
    """Fill the dual, dynamics and primal residuals; return the mean complementarity."""
    T, m = u.shape
    n = A.shape[0]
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
    ruf = ru.reshape(-1)
    rtf = rtau.reshape(-1)
    rxf = rx.reshape(-1)
    uf = u.reshape(-1)
    xf = x.reshape(-1)
    tf = tau.reshape(-1)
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
        rp[j] = _gather(kind, idx, sgn, j, uf, xf, tf) - h[j] + s[j]
        mu += s[j] * z[j]
    cnt = kind.shape[0]
    if has_E:
        mu += sE * zE
        cnt += 1
    return mu / cnt


@njit(cache=True, error_model="numpy")
def _try_polish(A, B, Q2, R2, c, x0, ulo, uhi, xlo, xhi, E, has_E, kind, idx, sgn, h,
                esg, epi, fixed, u, tau, s, z, sE, zE, gs, xs, max_rounds):  # fmt: skip
    """Guess the active set from the iterate, then polish with primal-dual active-set updates.

    Each round solves the equality-constrained QP on the current guess; entries that
    leave the box (or change sign in the energy row) get fixed, fixed entries with a
    wrong-signed multiplier get freed, and the same for state rows and the energy row.
    Element 0 of the result tells whether a primal-dual feasible point was reached.
    """
    T, m = u.shape
    n = A.shape[0]
    nc = kind.shape[0]
    ucode = np.zeros((T, m), dtype=np.int64)
    gsign = np.zeros((T, m))
    pos = np.zeros((T, m), dtype=np.bool_)
    neg = np.zeros((T, m), dtype=np.bool_)
    xact = np.zeros(nc, dtype=np.bool_)
    for j in range(nc):
        if not z[j] * xs > s[j] * gs:
            continue
        k = kind[j]
        t = idx[j] // m
        i = idx[j] % m
        if k == KIND_U:
            ucode[t, i] = 2 if sgn[j] > 0 else 1
        elif k == KIND_X:
            xact[j] = True
        elif sgn[j] > 0:
            pos[t, i] = True
        else:
            neg[t, i] = True
    e_act = has_E and zE * xs > sE * gs
    for t in range(T):
        for i in range(m):
            if fixed[t, i]:
                ucode[t, i] = 4
            elif epi[t, i]:
                if e_act and ucode[t, i] == 0 and pos[t, i] and neg[t, i]:
                    ucode[t, i] = 3
                elif pos[t, i] and not neg[t, i]:
                    gsign[t, i] = 1.0
                elif neg[t, i] and not pos[t, i]:
                    gsign[t, i] = -1.0
                else:
                    gsign[t, i] = 1.0 if u[t, i] >= 0.0 else -1.0
            else:
                gsign[t, i] = esg[t, i]
    tol_p = 1e-9 * xs
    tol_d = 1e-9 * gs
    for rnd in range(max_rounds):
        nrows = 0
        for j in range(nc):
            if xact[j]:
                nrows += 1
        row_idx = np.empty(nrows, dtype=np.int64)
        row_sgn = np.empty(nrows)
        row_h = np.empty(nrows)
        r = 0
        for j in range(nc):
            if xact[j]:
                row_idx[r] = idx[j]
                row_sgn[r] = sgn[j]
                row_h[r] = sgn[j] * h[j]
                r += 1
        res = polish_solve(
            A, B, Q2, R2, c, x0, ulo, uhi, E, ucode, gsign, e_act, row_idx, row_sgn, row_h
        )
        if not res[0]:
            return (False, res[1], res[2], res[3], res[4], res[5], res[6], res[7], res[8], res[9],
                    rnd + 1)  # fmt: skip
        pu, px, plam, zul, zuu, zxl, zxu, nuE, g = (
            res[1], res[2], res[3], res[4], res[5], res[6], res[7], res[8], res[9],
        )  # fmt: skip
        changed = False
        l1 = 0.0
        for t in range(T):
            for i in range(m):
                ui = pu[t, i]
                l1 += abs(ui)
                cd = ucode[t, i]
                if cd == 4:
                    continue
                if cd == 0:
                    if ui < ulo[t, i] - tol_p:
                        ucode[t, i] = 1
                        changed = True
                    elif ui > uhi[t, i] + tol_p:
                        ucode[t, i] = 2
                        changed = True
                    elif e_act and gsign[t, i] * ui < -tol_p:
                        ucode[t, i] = 3
                        changed = True
                elif cd == 1 and zul[t, i] < -tol_d:
                    ucode[t, i] = 0
                    gsign[t, i] = -1.0 if ulo[t, i] < 0.0 else 1.0
                    changed = True
                elif cd == 2 and zuu[t, i] < -tol_d:
                    ucode[t, i] = 0
                    gsign[t, i] = 1.0 if uhi[t, i] > 0.0 else -1.0
                    changed = True
                elif cd == 3:
                    rho = 0.0
                    for j in range(m):
                        rho += R2[i, j] * pu[t, j]
                    for j in range(n):
                        rho += B[j, i] * plam[t + 1, j]
                    # the zero entry wants to move where -rho points once |rho| > nu_E
                    if abs(rho) > nuE + tol_d:
                        ucode[t, i] = 0
                        gsign[t, i] = 1.0 if rho < 0.0 else -1.0
                        changed = True
        if has_E:
            if e_act and l1 > E + tol_p:
                # the energy row had no free entry left: the guess is wrong, let the IPM go on
                return (False, pu, px, plam, zul, zuu, zxl, zxu, nuE, g, rnd + 1)
            if not e_act and l1 > E + tol_p:
                e_act = True
                changed = True
                for t in range(T):
                    for i in range(m):
                        if ucode[t, i] == 0 and epi[t, i]:
                            gsign[t, i] = 1.0 if pu[t, i] >= 0.0 else -1.0
            elif e_act and nuE < -tol_d:
                e_act = False
                changed = True
                for t in range(T):
                    for i in range(m):
                        if ucode[t, i] == 3:
                            ucode[t, i] = 0
        pxf = px.reshape(-1)
        zxlf = zxl.reshape(-1)
        zxuf = zxu.reshape(-1)
        for j in range(nc):
            if kind[j] != KIND_X:
                continue
            if xact[j]:
                mult = zxuf[idx[j]] if sgn[j] > 0 else zxlf[idx[j]]
                if mult < -tol_d:
                    xact[j] = False
                    changed = True
            elif sgn[j] * pxf[idx[j]] - h[j] > tol_p:
                xact[j] = True
                changed = True
        if not changed:
            ok = _stat_u_residual(B, R2, pu, plam, zul, zuu, nuE, g) <= tol_d
            return (ok, pu, px, plam, zul, zuu, zxl, zxu, nuE, g, rnd + 1)
    return (
        False,
        res[1],
        res[2],
        res[3],
        res[4],
        res[5],
        res[6],
        res[7],
        res[8],
        res[9],
        max_rounds,
    )


# ----------------------------------------------------------------------------------
# the same interior point method, fused for scalar systems (n = m = 1)
# ----------------------------------------------------------------------------------
# Row types of the scalar kernel (one row of each type per stage at most):
# 0: u_lo - u <= 0, 1: u - u_hi <= 0, 2: x_lo - x <= 0, 3: x - x_hi <= 0,
# 4: u - tau <= 0, 5: -u - tau <= 0 (epigraph rows of the energy budget).
# The complementarity target is built on the fly: rc = s z + corr * ds_a dz_a - cm.


@njit(cache=True, error_model="numpy")
def _s_factor(a, b, Hu, Hx, fx, P, K, Ac, iH, has_E, epi, es, ea, eb, wE, p1, k1):
    """Scalar Riccati factorisation (Joseph form) and the energy row's back-substitution.

    The energy row's right-hand side is ``qu = wE * a_E`` on the eliminated system.
    """
    T = Hu.shape[0]
    p = Hx[T]
    P[T] = p
    q1 = 0.0
    p1[T] = 0.0
    for t in range(T - 1, -1, -1):
        hu = Hu[t]
        H = hu + b * b * p
        if fx[t]:
            k = 0.0
            ih = 0.0
        else:
            if not H > 0.0:
                return False
            ih = 1.0 / H
            k = -(b * p * a) * ih
        iH[t] = ih
        K[t] = k
        ac = a + b * k
        Ac[t] = ac
        if has_E:
            qu1 = -eb[t] / ea[t] * wE if epi[t] else es[t] * wE
            kk = -(qu1 + b * q1) * ih
            k1[t] = kk
            if t >= 1:
                q1 = k * (qu1 + hu * kk) + ac * (p * b * kk + q1)
                p1[t] = q1
        if t >= 1:
            p = Hx[t] + k * k * hu + ac * ac * p
            P[t] = p
    return True


@njit(cache=True, error_model="numpy")
def _s_beta(z, s, rp, dsa, dza, corr, cm, r, t):
    return (z[r, t] * rp[r, t] - (s[r, t] * z[r, t] + corr * dsa[r, t] * dza[r, t] - cm)) / s[r, t]


@njit(cache=True, error_model="numpy")
def _s_backward(a, b, Hu, fx, ufx, P, K, Ac, iH, e, M, s, z, rp, ru, rt, rx, epi, es, ea, eb,
                has_E, zE, sE, rpE, corr, dsa, dza, dsEa, dzEa, cm, qt, pv, kv):  # fmt: skip
    """Assemble the Newton right-hand side (tau eliminated) and back-substitute, stage by stage."""
    T = Hu.shape[0]
    betaE = 0.0
    if has_E:
        betaE = (zE * rpE - (sE * zE + corr * dsEa * dzEa - cm)) / sE
    qxt = rx[T]
    if M[2, T]:
        qxt -= _s_beta(z, s, rp, dsa, dza, corr, cm, 2, T)
    if M[3, T]:
        qxt += _s_beta(z, s, rp, dsa, dza, corr, cm, 3, T)
    p = qxt
    pv[T] = p
    for t in range(T - 1, -1, -1):
        qut = ru[t]
        if M[0, t]:
            qut -= _s_beta(z, s, rp, dsa, dza, corr, cm, 0, t)
        if M[1, t]:
            qut += _s_beta(z, s, rp, dsa, dza, corr, cm, 1, t)
        if epi[t]:
            b4 = _s_beta(z, s, rp, dsa, dza, corr, cm, 4, t)
            b5 = _s_beta(z, s, rp, dsa, dza, corr, cm, 5, t)
            qtt = rt[t] - b4 - b5 + betaE
            qt[t] = qtt
            qut += b4 - b5 - eb[t] / ea[t] * qtt
        elif has_E:
            qut += es[t] * betaE
        Pn = P[t + 1]
        et = e[t]
        k = ufx[t] if fx[t] else -(qut + b * (Pn * et + p)) * iH[t]
        kv[t] = k
        if t >= 1:
            qxt = rx[t]
            if M[2, t]:
                qxt -= _s_beta(z, s, rp, dsa, dza, corr, cm, 2, t)
            if M[3, t]:
                qxt += _s_beta(z, s, rp, dsa, dza, corr, cm, 3, t)
            p = qxt + K[t] * (qut + Hu[t] * k) + Ac[t] * (Pn * (b * k + et) + p)
            pv[t] = p


@njit(cache=True, error_model="numpy")
def _s_forward(a, b, P, K, pv, kv, e, x0, du, dx, dl, energy, p1, k1, du1, dx1, dl1,
               has_E, epi, es, ea, eb, qt, wE):  # fmt: skip
    """Roll out the direction (and, if ``energy``, the energy row's direction).

    Returns ``(num, den)`` of the Sherman-Morrison step.
    """
    T = du.shape[0]
    xt = x0
    x1 = 0.0
    dx[0] = xt
    dx1[0] = 0.0
    num = 0.0
    den = 1.0
    for t in range(T):
        Kt = K[t]
        ut = Kt * xt + kv[t]
        du[t] = ut
        xt = a * xt + b * ut + e[t]
        dx[t + 1] = xt
        dl[t + 1] = P[t + 1] * xt + pv[t + 1]
        if energy:
            v1 = Kt * x1 + k1[t]
            du1[t] = v1
            x1 = a * x1 + b * v1
            dx1[t + 1] = x1
            dl1[t + 1] = P[t + 1] * x1 + p1[t + 1]
        if has_E:
            if epi[t]:
                num += (-qt[t] - eb[t] * ut) / ea[t]
                den += (eb[t] * du1[t] + wE) / ea[t]
            else:
                num += es[t] * ut
                den -= es[t] * du1[t]
    return num, den


@njit(cache=True, error_model="numpy")
def _s_row_step(r, t, g, s, z, rp, dsa, dza, corr, cm, ds, dz):
    dsv = -rp[r, t] - g
    rcv = s[r, t] * z[r, t] + corr * dsa[r, t] * dza[r, t] - cm
    dzv = (-rcv - z[r, t] * dsv) / s[r, t]
    ds[r, t] = dsv
    dz[r, t] = dzv
    return dsv, dzv


@njit(cache=True, error_model="numpy")
def _s_finish(sigma, du, dx, dl, du1, dx1, dl1, qt, epi, ea, eb, wE, has_E, dtau, M, s, z, rp,
              dsa, dza, corr, cm, ds, dz, sE, zE, rpE, dsEa, dzEa):  # fmt: skip
    """Add the energy-row part, recover the tau, slack and multiplier steps.

    Returns ``(alpha_max, dsE, dzE, sum(s dz + z ds), sum(ds dz))``.
    """
    T = du.shape[0]
    alpha = 1.0
    lin = 0.0
    quad = 0.0
    for t in range(T + 1):
        if has_E:
            dxt = dx[t] + sigma * dx1[t]
            dx[t] = dxt
            dl[t] += sigma * dl1[t]
        else:
            dxt = dx[t]
        if M[2, t]:
            dsv, dzv = _s_row_step(2, t, -dxt, s, z, rp, dsa, dza, corr, cm, ds, dz)
            lin += s[2, t] * dzv + z[2, t] * dsv
            quad += dsv * dzv
            if dsv < 0.0:
                alpha = min(alpha, -s[2, t] / dsv)
            if dzv < 0.0:
                alpha = min(alpha, -z[2, t] / dzv)
        if M[3, t]:
            dsv, dzv = _s_row_step(3, t, dxt, s, z, rp, dsa, dza, corr, cm, ds, dz)
            lin += s[3, t] * dzv + z[3, t] * dsv
            quad += dsv * dzv
            if dsv < 0.0:
                alpha = min(alpha, -s[3, t] / dsv)
            if dzv < 0.0:
                alpha = min(alpha, -z[3, t] / dzv)
        if t == T:
            break
        if has_E:
            dut = du[t] + sigma * du1[t]
            du[t] = dut
            dtt = (-qt[t] - eb[t] * dut - wE * sigma) / ea[t] if epi[t] else 0.0
            dtau[t] = dtt
        else:
            dut = du[t]
            dtt = 0.0
        if M[0, t]:
            dsv, dzv = _s_row_step(0, t, -dut, s, z, rp, dsa, dza, corr, cm, ds, dz)
            lin += s[0, t] * dzv + z[0, t] * dsv
            quad += dsv * dzv
            if dsv < 0.0:
                alpha = min(alpha, -s[0, t] / dsv)
            if dzv < 0.0:
                alpha = min(alpha, -z[0, t] / dzv)
        if M[1, t]:
            dsv, dzv = _s_row_step(1, t, dut, s, z, rp, dsa, dza, corr, cm, ds, dz)
            lin += s[1, t] * dzv + z[1, t] * dsv
            quad += dsv * dzv
            if dsv < 0.0:
                alpha = min(alpha, -s[1, t] / dsv)
            if dzv < 0.0:
                alpha = min(alpha, -z[1, t] / dzv)
        if epi[t]:
            dsv, dzv = _s_row_step(4, t, dut - dtt, s, z, rp, dsa, dza, corr, cm, ds, dz)
            lin += s[4, t] * dzv + z[4, t] * dsv
            quad += dsv * dzv
            if dsv < 0.0:
                alpha = min(alpha, -s[4, t] / dsv)
            if dzv < 0.0:
                alpha = min(alpha, -z[4, t] / dzv)
            dsv, dzv = _s_row_step(5, t, -dut - dtt, s, z, rp, dsa, dza, corr, cm, ds, dz)
            lin += s[5, t] * dzv + z[5, t] * dsv
            quad += dsv * dzv
            if dsv < 0.0:
                alpha = min(alpha, -s[5, t] / dsv)
            if dzv < 0.0:
                alpha = min(alpha, -z[5, t] / dzv)
    dsE = 0.0
    dzE = 0.0
    if has_E:
        dsE = -rpE - sigma
        rcE = sE * zE + corr * dsEa * dzEa - cm
        dzE = (-rcE - zE * dsE) / sE
        lin += sE * dzE + zE * dsE
        quad += dsE * dzE
        if dsE < 0.0:
            alpha = min(alpha, -sE / dsE)
        if dzE < 0.0:
            alpha = min(alpha, -zE / dzE)
    return alpha, dsE, dzE, lin, quad


@njit(cache=True, error_model="numpy")
def _s_direction(a, b, Hu, fx, ufx, P, K, Ac, iH, e, x0, M, s, z, rp, ru, rt, rx, epi, es, ea, eb,
                 has_E, zE, sE, rpE, corr, dsa, dza, dsEa, dzEa, cm, wE, energy, p1, k1,
                 du1, dx1, dl1, qt, pv, kv, du, dx, dl, dtau, ds, dz):  # fmt: skip
    """One Newton direction; returns ``(alpha_max, dsE, dzE, lin, quad)`` of `_s_finish`."""
    _s_backward(a, b, Hu, fx, ufx, P, K, Ac, iH, e, M, s, z, rp, ru, rt, rx, epi, es, ea, eb,
                has_E, zE, sE, rpE, corr, dsa, dza, dsEa, dzEa, cm, qt, pv, kv)  # fmt: skip
    num, den = _s_forward(a, b, P, K, pv, kv, e, x0, du, dx, dl, energy, p1, k1, du1, dx1, dl1,
                          has_E, epi, es, ea, eb, qt, wE)  # fmt: skip
    sigma = num / den if has_E else 0.0
    return _s_finish(sigma, du, dx, dl, du1, dx1, dl1, qt, epi, ea, eb, wE, has_E, dtau, M, s, z,
                     rp, dsa, dza, corr, cm, ds, dz, sE, zE, rpE, dsEa, dzEa)  # fmt: skip


@njit(cache=True, error_model="numpy")
def _solve_scalar(
    A, B, C, Q2, R2, ulo, uhi, xlo, xhi, E, x0, S,
    kind, idx, sgn, h, esg, fixed, ufixv, tol, max_iter, polish, trace, opts,
):  # fmt: skip
    """`solve_mpc` for ``n = m = 1`` with fused per-stage loops (same algorithm and output)."""
    T = ulo.shape[0]
    nc = kind.shape[0]
    a = A[0, 0]
    b = B[0, 0]
    q2 = Q2[0, 0]
    r2 = R2[0, 0]
    has_E = math.isfinite(E)
    c = np.empty(T)
    for t in range(T):
        acc = 0.0
        for j in range(C.shape[1]):
            acc += C[0, j] * S[t, j]
        c[t] = acc
    lo = np.empty(T)
    hi = np.empty(T)
    es = np.empty(T)
    fx = np.empty(T, dtype=np.bool_)
    ufx = np.empty(T)
    for t in range(T):
        lo[t] = ulo[t, 0]
        hi[t] = uhi[t, 0]
        es[t] = esg[t, 0]
        fx[t] = fixed[t, 0]
        ufx[t] = ufixv[t, 0]
    xl = np.empty(T + 1)
    xh = np.empty(T + 1)
    for t in range(T + 1):
        xl[t] = xlo[t, 0]
        xh[t] = xhi[t, 0]
    M = np.zeros((6, T + 1), dtype=np.bool_)
    for j in range(nc):
        k = kind[j]
        t = idx[j]
        if k == KIND_U:
            M[0 if sgn[j] < 0 else 1, t] = True
        elif k == KIND_X:
            M[2 if sgn[j] < 0 else 3, t] = True
        else:
            M[4 if sgn[j] > 0 else 5, t] = True
    epi = np.zeros(T, dtype=np.bool_)
    for t in range(T):
        epi[t] = M[4, t]
    ncT = nc + (1 if has_E else 0)
    xs_data = 1.0
    for j in range(nc):
        xs_data = max(xs_data, abs(h[j]))
    if has_E:
        xs_data = max(xs_data, E)
    # ---- workspaces ----
    s = np.ones((6, T + 1))
    z = np.ones((6, T + 1))
    rp = np.zeros((6, T + 1))
    ds = np.zeros((6, T + 1))
    dz = np.zeros((6, T + 1))
    dsa = np.zeros((6, T + 1))
    dza = np.zeros((6, T + 1))
    u = np.empty(T)
    x = np.empty(T + 1)
    tau = np.zeros(T)
    lam = np.zeros(T + 2)
    du = np.empty(T)
    dx = np.empty(T + 1)
    dl = np.zeros(T + 2)
    dtau = np.zeros(T)
    du1 = np.zeros(T)
    dx1 = np.zeros(T + 1)
    dl1 = np.zeros(T + 2)
    p1 = np.zeros(T + 1)
    k1 = np.zeros(T)
    ru = np.zeros(T)
    rt = np.zeros(T)
    rx = np.zeros(T + 1)
    rd = np.zeros(T)
    Hu = np.empty(T)
    Hx = np.empty(T + 1)
    ea = np.ones(T)
    eb = np.zeros(T)
    P = np.empty(T + 1)
    K = np.empty(T)
    Ac = np.empty(T)
    iH = np.empty(T)
    pv = np.empty(T + 1)
    kv = np.empty(T)
    qt = np.zeros(T)
    zfix = np.zeros(T)

    # ---- the initial LQ: unit weights on every row (CVXOPT style) ----
    # with s = z = 1 and rp = 1 - h the predictor formula gives beta = -h
    wE = 1.0
    for t in range(T + 1):
        wxt = 0.0
        if M[2, t]:
            wxt += 1.0
            rp[2, t] = 1.0 + xl[t]
        if M[3, t]:
            wxt += 1.0
            rp[3, t] = 1.0 - xh[t]
        Hx[t] = q2 + wxt
        if t == T:
            break
        wut = 0.0
        if M[0, t]:
            wut += 1.0
            rp[0, t] = 1.0 + lo[t]
        if M[1, t]:
            wut += 1.0
            rp[1, t] = 1.0 - hi[t]
        if epi[t]:
            ea[t] = 2.0
            eb[t] = 0.0
            wut += 2.0
            rp[4, t] = 1.0
            rp[5, t] = 1.0
        Hu[t] = r2 + wut
    if not _s_factor(a, b, Hu, Hx, fx, P, K, Ac, iH, has_E, epi, es, ea, eb, wE, p1, k1):
        return _pack_fail(T, 1, 1, x0)
    rpE0 = 1.0 - E if has_E else 0.0
    _s_direction(a, b, Hu, fx, ufx, P, K, Ac, iH, c, x0[0], M, s, z, rp, ru, rt, rx, epi, es, ea,
                 eb, has_E, 1.0, 1.0, rpE0, 0.0, dsa, dza, 0.0, 0.0, 0.0, wE, True, p1, k1,
                 du1, dx1, dl1, qt, pv, kv, u, x, lam, tau, ds, dz)  # fmt: skip
    # ---- centred start (entry-wise scales: the energy budget is not an entry's scale) ----
    xs0 = 1.0
    for j in range(nc):
        xs0 = max(xs0, abs(h[j]))
    gs0 = 1.0
    for t in range(T):
        xs0 = max(xs0, abs(u[t]), abs(x[t + 1]))
        gs0 = max(gs0, abs(r2 * u[t]), abs(q2 * x[t + 1]))
    theta = opts[1] * xs0
    mu0 = opts[0] * gs0 * xs0
    for t in range(T + 1):
        for r in range(6):
            if not M[r, t]:
                continue
            if r == 0:
                g = lo[t] - u[t]
            elif r == 1:
                g = u[t] - hi[t]
            elif r == 2:
                g = xl[t] - x[t]
            elif r == 3:
                g = x[t] - xh[t]
            elif r == 4:
                g = u[t] - tau[t]
            else:
                g = -u[t] - tau[t]
            sv = max(-g, theta)
            s[r, t] = sv
            z[r, t] = mu0 / sv
    sE = 1.0
    zE = 0.0
    if has_E:
        lhs0 = 0.0
        for t in range(T):
            lhs0 += tau[t] if epi[t] else es[t] * u[t]
        sE = max(E - lhs0, theta)
        zE = mu0 / sE
    for t in range(T + 2):
        lam[t] = 0.0

    iters = 0
    code = CODE_INACCURATE
    mu = 0.0
    phist = np.zeros(max_iter + 1)
    rpE = 0.0
    for it in range(max_iter + 1):
        # ---- residuals, scales, weights (one pass) ----
        gs = 1.0
        xs = xs_data
        pres = 0.0
        dres = 0.0
        musum = 0.0
        Jv = 0.5 * q2 * x[0] * x[0]
        lhsE = 0.0
        for t in range(T + 1):
            if t >= 1:
                xt = x[t]
                Jv += 0.5 * q2 * xt * xt
                lt = lam[t]
                r = q2 * xt + a * lam[t + 1] - lt
                wxt = 0.0
                if M[2, t]:
                    zz = z[2, t]
                    r -= zz
                    v = xl[t] - xt + s[2, t]
                    rp[2, t] = v
                    pres = max(pres, abs(v))
                    musum += s[2, t] * zz
                    wxt += zz / s[2, t]
                    gs = max(gs, zz)
                if M[3, t]:
                    zz = z[3, t]
                    r += zz
                    v = xt - xh[t] + s[3, t]
                    rp[3, t] = v
                    pres = max(pres, abs(v))
                    musum += s[3, t] * zz
                    wxt += zz / s[3, t]
                    gs = max(gs, zz)
                rx[t] = r
                dres = max(dres, abs(r))
                Hx[t] = q2 + wxt
                xs = max(xs, abs(xt))
                gs = max(gs, abs(lt))
            if t == T:
                break
            ut = u[t]
            Jv += 0.5 * r2 * ut * ut
            xs = max(xs, abs(ut))
            r = r2 * ut + b * lam[t + 1]
            wut = 0.0
            if M[0, t]:
                zz = z[0, t]
                r -= zz
                v = lo[t] - ut + s[0, t]
                rp[0, t] = v
                pres = max(pres, abs(v))
                musum += s[0, t] * zz
                wut += zz / s[0, t]
                gs = max(gs, zz)
            if M[1, t]:
                zz = z[1, t]
                r += zz
                v = ut - hi[t] + s[1, t]
                rp[1, t] = v
                pres = max(pres, abs(v))
                musum += s[1, t] * zz
                wut += zz / s[1, t]
                gs = max(gs, zz)
            if epi[t]:
                z4 = z[4, t]
                z5 = z[5, t]
                r += z4 - z5
                rtt = zE - z4 - z5
                rt[t] = rtt
                dres = max(dres, abs(rtt))
                tt = tau[t]
                v = ut - tt + s[4, t]
                rp[4, t] = v
                pres = max(pres, abs(v))
                v = -ut - tt + s[5, t]
                rp[5, t] = v
                pres = max(pres, abs(v))
                musum += s[4, t] * z4 + s[5, t] * z5
                w4 = z4 / s[4, t]
                w5 = z5 / s[5, t]
                ea[t] = w4 + w5
                eb[t] = w5 - w4
                wut += 4.0 * w4 * w5 / (w4 + w5)
                gs = max(gs, z4, z5)
                lhsE += tt
            elif has_E:
                r += es[t] * zE
                lhsE += es[t] * ut
            ru[t] = r
            if not fx[t]:
                dres = max(dres, abs(r))
            Hu[t] = r2 + wut
            v = a * x[t] + b * ut + c[t] - x[t + 1]
            rd[t] = v
            pres = max(pres, abs(v))
        if has_E:
            rpE = lhsE - E + sE
            pres = max(pres, abs(rpE))
            musum += sE * zE
            gs = max(gs, zE)
            wE = zE / sE
        mu = musum / ncT
        pres /= xs
        dres /= gs
        gap = musum / max(1.0, abs(Jv))
        phist[it] = pres
        if not (math.isfinite(pres) and math.isfinite(dres) and math.isfinite(gap)):
            code = CODE_FAILED
            break
        iters = it
        if it < trace.shape[0]:
            trace[it, 0] = gap
            trace[it, 1] = pres
            trace[it, 2] = dres
        # ---- polish attempt ----
        if polish and gap < opts[3] and pres < opts[3] and dres < opts[3]:
            res = _s_polish(A, B, Q2, R2, c, x0, ulo, uhi, xlo, xhi, E, has_E, kind, idx, sgn, h,
                            esg, epi, fixed, u, tau, s, z, sE, zE, gs, xs)  # fmt: skip
            if it < trace.shape[0]:
                trace[it, 5] = res[10] if res[0] else -res[10]
            if res[0]:
                return _finish(A, B, Q2, R2, c.reshape(T, 1), x0, ulo, uhi, xlo, xhi, E, res[1],
                               res[3], res[4], res[5], res[6], res[7], res[8], res[9], it, True,
                               mu, tol)  # fmt: skip
        if pres < tol and dres < tol and gap < tol:
            code = CODE_OPTIMAL
            break
        if it == max_iter:
            break
        if it >= 10 and pres > 1e-6 and pres > 0.9 * phist[it - 5]:
            code = CODE_FAILED
            break
        # ---- factorisation (with the energy row's back-substitution) ----
        if not _s_factor(a, b, Hu, Hx, fx, P, K, Ac, iH, has_E, epi, es, ea, eb, wE, p1, k1):
            code = CODE_FAILED
            break
        # ---- predictor ----
        alpha, dsE_a, dzE_a, lin, quad = _s_direction(
            a, b, Hu, fx, zfix, P, K, Ac, iH, rd, 0.0, M, s, z, rp, ru, rt, rx, epi, es, ea, eb,
            has_E, zE, sE, rpE, 0.0, dsa, dza, 0.0, 0.0, 0.0, wE, True, p1, k1,
            du1, dx1, dl1, qt, pv, kv, du, dx, dl, dtau, dsa, dza,
        )  # fmt: skip
        mu_aff = (musum + alpha * lin + alpha * alpha * quad) / ncT
        cent = min(1.0, (mu_aff / mu) ** 3) if mu > 0.0 else 0.0
        # ---- corrector ----
        alpha, dsE, dzE, lin, quad = _s_direction(
            a, b, Hu, fx, zfix, P, K, Ac, iH, rd, 0.0, M, s, z, rp, ru, rt, rx, epi, es, ea, eb,
            has_E, zE, sE, rpE, 1.0, dsa, dza, dsE_a, dzE_a, cent * mu, wE, False, p1, k1,
            du1, dx1, dl1, qt, pv, kv, du, dx, dl, dtau, ds, dz,
        )  # fmt: skip
        alpha = min(1.0, opts[2] * alpha)
        if it < trace.shape[0]:
            trace[it, 3] = alpha
            trace[it, 4] = cent
        for t in range(T + 1):
            x[t] += alpha * dx[t]
            lam[t] += alpha * dl[t]
            for r in range(6):
                if M[r, t]:
                    s[r, t] += alpha * ds[r, t]
                    z[r, t] += alpha * dz[r, t]
            if t < T:
                u[t] += alpha * du[t]
                tau[t] += alpha * dtau[t]
        if has_E:
            sE += alpha * dsE
            zE += alpha * dzE
    if code == CODE_FAILED:
        return _pack_fail(T, 1, 1, x0)
    # ---- report the interior point iterate ----
    zul = np.zeros((T, 1))
    zuu = np.zeros((T, 1))
    zxl = np.zeros((T + 1, 1))
    zxu = np.zeros((T + 1, 1))
    g = np.zeros((T, 1))
    nuE = zE if has_E else 0.0
    for t in range(T + 1):
        if M[2, t]:
            zxl[t, 0] = z[2, t]
        if M[3, t]:
            zxu[t, 0] = z[3, t]
        if t == T:
            break
        if M[0, t]:
            zul[t, 0] = z[0, t]
        if M[1, t]:
            zuu[t, 0] = z[1, t]
        if epi[t]:
            g[t, 0] = (z[4, t] - z[5, t]) / nuE if nuE > 0.0 else 0.0
        elif has_E:
            g[t, 0] = es[t]
        if fx[t]:
            rho = nuE * g[t, 0] + r2 * u[t] + b * lam[t + 1]
            if rho >= 0.0:
                zul[t, 0] = rho
            else:
                zuu[t, 0] = -rho
    lam2 = np.zeros((T + 1, 1))
    for t in range(1, T + 1):
        lam2[t, 0] = lam[t]
    return _finish(A, B, Q2, R2, c.reshape(T, 1), x0, ulo, uhi, xlo, xhi, E, u.reshape(T, 1).copy(),
                   lam2, zul, zuu, zxl, zxu, nuE, g, iters, False, mu, tol)  # fmt: skip


@njit(cache=True, error_model="numpy")
def _s_polish(A, B, Q2, R2, c, x0, ulo, uhi, xlo, xhi, E, has_E, kind, idx, sgn, h,
              esg, epi, fixed, u, tau, s6, z6, sE, zE, gs, xs):  # fmt: skip
    """Map the scalar kernel's per-stage rows onto the flat list and call `_try_polish`."""
    T = u.shape[0]
    nc = kind.shape[0]
    s = np.empty(nc)
    z = np.empty(nc)
    for j in range(nc):
        k = kind[j]
        t = idx[j]
        if k == KIND_U:
            r = 0 if sgn[j] < 0 else 1
        elif k == KIND_X:
            r = 2 if sgn[j] < 0 else 3
        else:
            r = 4 if sgn[j] > 0 else 5
        s[j] = s6[r, t]
        z[j] = z6[r, t]
    epi2 = epi.reshape(T, 1)
    return _try_polish(A, B, Q2, R2, c.reshape(T, 1), x0, ulo, uhi, xlo, xhi, E, has_E, kind, idx,
                       sgn, h, esg, epi2, fixed, u.reshape(T, 1), tau.reshape(T, 1), s, z, sE, zE,
                       gs, xs, 4)  # fmt: skip

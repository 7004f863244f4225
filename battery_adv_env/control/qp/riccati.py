"""Riccati recursion of the MPC solver: factorisation and one right-hand side.

The LQ problem::

    min sum_t 1/2 u'(R2 + diag wu_t) u + qu_t'u + sum_{t>=1} 1/2 x'(Q2 + diag wx_t) x + qx_t'x
    s.t. x_{t+1} = A x_t + B u_t + e_t, x_0 = xstart, u_t[i] = ufix_t[i] where fixed_t[i]

in ``O(T (n + m)^3)`` with hand-made small Cholesky loops and Joseph-form
updates (accurate when barrier weights reach 1e12); ``n = m = 1`` runs a scalar
recursion.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from battery_adv_env.control.qp.dense import chol, chol_solve

__all__ = ["riccati_factor", "riccati_solve"]


@njit(cache=True, error_model="numpy")
def _joseph(Q2, R2, wx, wu, t, Pn, K, Ac, PAc, HK, Pt):
    """Joseph form ``P_t = Q_t + K' Hu K + Acl' P_{t+1} Acl`` (symmetric by construction)."""
    n = Pt.shape[0]
    m = K.shape[0]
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
    for i in range(n):
        for j in range(i, n):
            acc = Q2[i, j]
            for k in range(m):
                acc += K[k, i] * HK[k, j]
            for k in range(n):
                acc += Ac[k, i] * PAc[k, j]
            Pt[i, j] = acc + wx[t, i] if i == j else acc
    for i in range(n):
        for j in range(i):
            Pt[i, j] = Pt[j, i]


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
        if not chol(L, m):
            return False
        K = Kg[t]
        for j in range(n):
            for i in range(m):
                col[i] = 0.0 if fixed[t, i] else -G[i, j]
            chol_solve(L, col, m)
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
            _joseph(Q2, R2, wx, wu, t, Pn, K, Ac, PAc, HK, P[t])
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
def _solve_1(b, r2, wu, fixed, ufix, P, Huu, Kg, Acl, qx, qu, e, x0, pv, kv, x, u, lam):
    """`riccati_solve` for ``n = m = 1``.

    Both passes are written so that the stage-to-stage dependency is two or three
    multiply-adds: the division by ``Huu`` acts on terms known before the
    previous stage's ``p`` (``k_t = alpha_t - beta_t p_{t+1}``), and the forward
    pass steps ``x`` with the closed-loop ``Acl`` (``u_t`` hangs off that chain).
    """
    T = wu.shape[0]
    p = qx[T, 0]
    pv[T, 0] = p
    for t in range(T - 1, -1, -1):
        Pn = P[t + 1, 0, 0]
        et = e[t, 0]
        if fixed[t, 0]:
            k = ufix[t, 0]
        else:
            hi = 1.0 / Huu[t, 0, 0]
            k = -(qu[t, 0] + b * Pn * et) * hi - (b * hi) * p
        kv[t, 0] = k
        if t >= 1:
            y = (Pn * b) * k + (Pn * et + p)
            p = (qx[t, 0] + Kg[t, 0, 0] * (qu[t, 0] + (r2 + wu[t, 0]) * k)) + Acl[t, 0, 0] * y
            pv[t, 0] = p
    xt = x0
    x[0, 0] = xt
    for t in range(T):
        kt = kv[t, 0]
        u[t, 0] = Kg[t, 0, 0] * xt + kt
        xt = Acl[t, 0, 0] * xt + (b * kt + e[t, 0])
        x[t + 1, 0] = xt
        lam[t + 1, 0] = P[t + 1, 0, 0] * xt + pv[t + 1, 0]


@njit(cache=True, error_model="numpy")
def _forward(A, B, P, Kg, kv, pv, e, xstart, x, u, lam):
    """Forward pass: ``u_t = K_t x_t + k_t``, the dynamics, ``lam_t = P_t x_t + p_t``."""
    T, m = kv.shape
    n = A.shape[0]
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
        _solve_1(B[0, 0], R2[0, 0], wu, fixed, ufix, P, Huu, Kg, Acl, qx, qu, e, xstart[0],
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
        chol_solve(Lc[t], k_t, m)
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
    _forward(A, B, P, Kg, kv, pv, e, xstart, x, u, lam)

"""Riccati recursion of the MPC solver: factorisation and one right-hand side.

The LQ problem::

    min sum_t 1/2 u'(R2 + diag wu_t) u + qu_t'u + sum_{t>=1} 1/2 x'(Q2 + diag wx_t) x + qx_t'x
    s.t. x_{t+1} = A x_t + B u_t + e_t, x_0 = xstart, u_t[i] = ufix_t[i] where fixed_t[i]

in ``O(T (n + m)^3)`` with hand-made small LDL' loops and Joseph-form
updates (accurate when barrier weights reach 1e12). One code path for every
``n, m``: the dimensions are arguments, compile-time constants in the entry
points of `battery_adv_env.control.qp.dims`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from battery_adv_env.control.qp.dense import ldl, ldl_solve

__all__ = ["riccati_factor", "riccati_solve"]


@njit(cache=True, error_model="numpy", inline="always")
def _joseph(Q2, R2, wx, wu, t, P, Kg, Acl, PAc, HK, n, m):
    """Joseph form ``P_t = Q_t + K' Hu K + Acl' P_{t+1} Acl`` (symmetric by construction)."""
    for i in range(n):
        for j in range(n):
            acc = 0.0
            for k in range(n):
                acc += P[t + 1, i, k] * Acl[t, k, j]
            PAc[i, j] = acc
    for i in range(m):
        for j in range(n):
            acc = wu[t, i] * Kg[t, i, j]
            for k in range(m):
                acc += R2[i, k] * Kg[t, k, j]
            HK[i, j] = acc
    for i in range(n):
        for j in range(i, n):
            acc = Q2[i, j]
            for k in range(m):
                acc += Kg[t, k, i] * HK[k, j]
            for k in range(n):
                acc += Acl[t, k, i] * PAc[k, j]
            P[t, i, j] = acc + wx[t, i] if i == j else acc
    for i in range(n):
        for j in range(i):
            P[t, i, j] = P[t, j, i]


@njit(cache=True, error_model="numpy")
def riccati_factor(A, B, Q2, R2, wx, wu, fixed, P, Huu, Lc, Kg, Acl, n, m):
    """Backward Riccati factorisation (matrices only); returns False on a non-PD pivot.

    Shapes: wx ``(T+1, n)`` (row 0 unused), wu/fixed ``(T, m)``, P ``(T+1, n, n)``,
    Huu/Lc ``(T, m, m)``, Kg ``(T, m, n)``, Acl ``(T, n, n)``. The stages index
    the arrays directly (no per-stage views, whose reference counting costs more
    than a small stage's arithmetic); ``L`` is factorised in a workspace.
    """
    T = wu.shape[0]
    PB = np.empty((n, m))
    G = np.empty((m, n))
    PAc = np.empty((n, n))
    HK = np.empty((m, n))
    L = np.empty((m, m))
    col = np.empty(m)
    for i in range(n):
        for j in range(n):
            P[T, i, j] = Q2[i, j]
        P[T, i, i] += wx[T, i]
    for t in range(T - 1, -1, -1):
        for i in range(n):
            for j in range(m):
                acc = 0.0
                for k in range(n):
                    acc += P[t + 1, i, k] * B[k, j]
                PB[i, j] = acc
        for i in range(m):
            for j in range(m):
                acc = R2[i, j] + (wu[t, i] if i == j else 0.0)
                for k in range(n):
                    acc += B[k, i] * PB[k, j]
                Huu[t, i, j] = acc
                if fixed[t, i] or fixed[t, j]:
                    L[i, j] = 1.0 if i == j else 0.0
                else:
                    L[i, j] = acc
        for i in range(m):
            for j in range(n):
                acc = 0.0
                for k in range(n):
                    acc += PB[k, i] * A[k, j]
                G[i, j] = acc
        if not ldl(L, m):
            return False
        for i in range(m):
            for j in range(m):
                Lc[t, i, j] = L[i, j]
        for j in range(n):
            for i in range(m):
                col[i] = 0.0 if fixed[t, i] else -G[i, j]
            ldl_solve(L, col, m)
            for i in range(m):
                Kg[t, i, j] = col[i]
        for i in range(n):
            for j in range(n):
                acc = A[i, j]
                for k in range(m):
                    acc += B[i, k] * Kg[t, k, j]
                Acl[t, i, j] = acc
        if t >= 1:
            _joseph(Q2, R2, wx, wu, t, P, Kg, Acl, PAc, HK, n, m)
    return True


@njit(cache=True, error_model="numpy", inline="always")
def _forward(B, P, Kg, Acl, kv, pv, e, xstart, x, u, lam, n, m):
    """Forward pass: ``u_t = K_t x_t + k_t``, ``lam_t = P_t x_t + p_t`` and the states.

    ``x_{t+1} = Acl_t x_t + (B k_t + e_t)``: one closed-loop product per stage.
    """
    T = kv.shape[0]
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
            for j in range(m):
                acc += B[i, j] * kv[t, j]
            for j in range(n):
                acc += Acl[t, i, j] * x[t, j]
            x[t + 1, i] = acc
        for i in range(n):
            acc = pv[t + 1, i]
            for j in range(n):
                acc += P[t + 1, i, j] * x[t + 1, j]
            lam[t + 1, i] = acc


@njit(cache=True, error_model="numpy", inline="always")
def _fixed_term(B, R2, wu, fixed, ufix, Pn, Kg, Acl, t, pb, cf, n, m):
    """``cf = sum_{i fixed} (K_t' Hu_t + Acl_t' P_{t+1} B)[:, i] ufix_t[i]``, ``Hu = R2 + diag wu``.

    The same matrix has zero columns for the free inputs (their stationarity, ``H K = -G``),
    so ``(K' Hu + Acl' P B) k_t`` is this term whatever the free part of ``k_t``.
    """
    for j in range(n):
        cf[j] = 0.0
    for i in range(m):
        if fixed[t, i]:
            f = ufix[t, i]
            for k in range(n):
                acc = 0.0
                for q in range(n):
                    acc += Pn[k, q] * B[q, i]
                pb[k] = acc
            for j in range(n):
                acc = 0.0
                for k in range(m):
                    acc += Kg[t, k, j] * (R2[k, i] + (wu[t, i] if k == i else 0.0))
                for k in range(n):
                    acc += Acl[t, k, j] * pb[k]
                cf[j] += acc * f


@njit(cache=True, error_model="numpy")
def riccati_solve(
    B, R2, wu, fixed, ufix, P, Huu, Lc, Kg, Acl, qx, qu, e, xstart, pv, kv, x, u, lam, n, m
):
    """Back-substitution and forward pass for one right-hand side (after `riccati_factor`).

    Fills ``x`` ``(T+1, n)``, ``u`` ``(T, m)`` and the costates ``lam`` ``(T+1, n)``
    (``lam[t]`` is the multiplier of ``x_t = A x_{t-1} + ...``, row 0 unused).

    The backward pass is ``p_t = qx_t + K_t' qu_t + Acl_t' (p_{t+1} + P_{t+1} e_t)``
    plus the fixed inputs' term (`_fixed_term`): with the stationarity of the free
    inputs folded in, ``p_{t+1}`` reaches ``p_t`` through ``Acl_t'`` alone, and the
    feedforward ``k_t`` hangs off that chain.
    """
    T = wu.shape[0]
    w = np.empty(n)
    pb = np.empty(n)
    cf = np.empty(n)
    for i in range(n):
        pv[T, i] = qx[T, i]
    for t in range(T - 1, -1, -1):
        Pn = P[t + 1]
        for i in range(n):
            acc = pv[t + 1, i]
            for k in range(n):
                acc += Pn[i, k] * e[t, k]
            w[i] = acc  # p_{t+1} + P_{t+1} e_t
        k_t = kv[t]
        for i in range(m):
            if fixed[t, i]:
                k_t[i] = ufix[t, i]
            else:
                acc = -qu[t, i]
                for k in range(n):
                    acc -= B[k, i] * w[k]
                for j in range(m):
                    if fixed[t, j]:
                        acc -= Huu[t, i, j] * ufix[t, j]
                k_t[i] = acc
        ldl_solve(Lc[t], k_t, m)
        if t >= 1:
            _fixed_term(B, R2, wu, fixed, ufix, Pn, Kg, Acl, t, pb, cf, n, m)
            for j in range(n):
                acc = qx[t, j] + cf[j]
                for k in range(m):
                    acc += Kg[t, k, j] * qu[t, k]
                for k in range(n):
                    acc += Acl[t, k, j] * w[k]
                pv[t, j] = acc
    _forward(B, P, Kg, Acl, kv, pv, e, xstart, x, u, lam, n, m)

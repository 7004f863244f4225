"""The first row of the MPC's sensitivity on an active set without coupling rows (numba).

On an active set that fixes some inputs and has no active state bound or
energy budget, the plan is the LQ solution with those inputs held: from the
Riccati factorisation (``P_t``, ``K_t``, ``Acl_t``, ``H_t``), the first action
is ``u_0 = K_0 x_0 + k_0`` with ``k_0 = -H_0^+ B' w_0``, ``w_t = p_{t+1} + P_{t+1} c_t``
and ``p_t = F_t w_t``, ``F_t = Acl_t' - (K_t' R2 + Acl_t' P_{t+1} B) H_t^+ B'``
(``H_t^+`` the inverse on the free entries, zero on the fixed ones; the
conventions of ``_sensitivity._batched``). Hence ``d u_0 / d x_0 = K_0`` and
``d u_0 / d c_s = G_s P_{s+1}`` with ``G_0 = -H_0^+ B'``, ``G_s = G_{s-1} F_s``:
``O(T (n + m)^3)`` instead of the ``O(T^2 p)`` of the whole jacobian.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from battery_adv_env.control.qp import riccati_factor

__all__ = ["first_action_rows"]


@njit(cache=True, error_model="numpy")
def _matmul(X, Y):
    out = np.zeros((X.shape[0], Y.shape[1]))
    for i in range(X.shape[0]):
        for k in range(X.shape[1]):
            a = X[i, k]
            if a != 0.0:
                for j in range(Y.shape[1]):
                    out[i, j] += a * Y[k, j]
    return out


@njit(cache=True, error_model="numpy")
def _masked_gain(H, B, fixed_t, n, m):
    """Return ``-H^+ B'`` (shape ``(m, n)``): the inverse on the free entries, zero elsewhere."""
    Hm = np.empty((m, m))
    for i in range(m):
        for j in range(m):
            if fixed_t[i] or fixed_t[j]:
                Hm[i, j] = 1.0 if i == j else 0.0
            else:
                Hm[i, j] = H[i, j]
    Hinv = np.linalg.inv(Hm)
    for i in range(m):
        for j in range(m):
            if fixed_t[i] or fixed_t[j]:
                Hinv[i, j] = 0.0
    return -_matmul(Hinv, np.ascontiguousarray(B.T))


@njit(cache=True, error_model="numpy")
def first_action_rows(A, B, C, Q2, R2, fixed, n, m):
    """Return ``(ok, d u_0 / d x_0 (m, n), d u_0 / d S (m, T p))`` with ``fixed`` inputs held.

    ``ok`` is False when the Riccati factorisation meets a non-positive pivot.
    """
    T = fixed.shape[0]
    p = C.shape[1]
    P = np.empty((T + 1, n, n))
    Huu = np.empty((T, m, m))
    Lc = np.empty((T, m, m))
    Kg = np.empty((T, m, n))
    Acl = np.empty((T, n, n))
    state = np.zeros((m, n))
    rows = np.zeros((m, T * p))
    if not riccati_factor(A, B, Q2, R2, np.zeros((T + 1, n)), np.zeros((T, m)), fixed, P, Huu,
                          Lc, Kg, Acl, n, m):  # fmt: skip
        return False, state, rows
    state[:, :] = Kg[0]
    G = _masked_gain(Huu[0], B, fixed[0], n, m)
    for s in range(T):
        if s > 0:
            AclT = np.ascontiguousarray(Acl[s].T)
            left = _matmul(np.ascontiguousarray(Kg[s].T), R2) + _matmul(_matmul(AclT, P[s + 1]), B)
            F = AclT + _matmul(left, _masked_gain(Huu[s], B, fixed[s], n, m))
            G = _matmul(G, F)
        block = _matmul(_matmul(G, P[s + 1]), C)
        for i in range(m):
            for j in range(p):
                rows[i, s * p + j] = block[i, j]
    return True, state, rows

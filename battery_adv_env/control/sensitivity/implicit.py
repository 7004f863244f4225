"""Exact sensitivity ``d u* / d S_hat`` of the MPC plan by implicit differentiation.

Near a plan whose active set is stable, the optimal plan is the solution of the
equality-constrained QP on that active set: inputs at a bound (or, in the energy
budget, at zero) are fixed, active state bounds ``x_t[i] = bound`` and the
active budget ``sum g_t' u_t = E`` (``g`` the sign pattern of the free entries)
are equalities. That solution is affine in the forecast, and its derivative is
found by differentiating the KKT system: one Riccati solve per forecast entry
(the forecast enters only through ``c_t = C S_t``), plus a Schur complement for
the coupling rows. Fixed entries have zero derivative.

Conventions for the active set (see
`battery_adv_env.control.sensitivity.plan_active_set.identify_active_set`): a bound is active
when its multiplier is strictly positive (above ``1e-7`` of the problem's
gradient scale); weakly active bounds (zero multiplier) count as inactive, so
the result is the one-sided derivative in which they stay slack. Where the
active constraints are linearly dependent (the Schur complement is singular)
a dense least-squares solve of the same KKT system on the lifted matrices is
used instead.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
from numba import njit

from battery_adv_env.control.qp import ldl, riccati_factor, riccati_solve
from battery_adv_env.control.qp.dense import ldl_solve
from battery_adv_env.control.sensitivity.plan_active_set import ActiveSet
from battery_adv_env.system import InputDrivenSystem

__all__ = ["active_set_jacobian", "active_set_jacobian_1", "dense_jacobian"]


@njit(cache=True, error_model="numpy")
def active_set_jacobian(A, B, C, Q2, R2, ucode, gsign, energy_row, row_idx):
    """Return ``(ok, J)``: ``J = d u / d S`` (shape ``(T m, T p)``) on the given active set.

    ``ok`` is False when a factorisation fails (linearly dependent active rows).
    """
    return _jacobian(A, B, C, Q2, R2, ucode, gsign, energy_row, row_idx, A.shape[0], B.shape[1])


@njit(cache=True, error_model="numpy")
def active_set_jacobian_1(A, B, C, Q2, R2, ucode, gsign, energy_row, row_idx):
    """`active_set_jacobian` compiled for ``n = m = 1`` (see `battery_adv_env.control.qp.dims`)."""
    return _jacobian(A, B, C, Q2, R2, ucode, gsign, energy_row, row_idx, 1, 1)


@njit(cache=True, error_model="numpy")
def _jacobian(A, B, C, Q2, R2, ucode, gsign, energy_row, row_idx, n, m):
    T = ucode.shape[0]
    p = C.shape[1]
    J = np.zeros((T * m, T * p))
    fixed = ucode != 0
    P = np.empty((T + 1, n, n))
    Huu = np.empty((T, m, m))
    Lc = np.empty((T, m, m))
    Kg = np.empty((T, m, n))
    Acl = np.empty((T, n, n))
    wx = np.zeros((T + 1, n))
    wu = np.zeros((T, m))
    if not riccati_factor(A, B, Q2, R2, wx, wu, fixed, P, Huu, Lc, Kg, Acl, n, m):
        return False, J
    has_E = False
    if energy_row:
        for t in range(T):
            for i in range(m):
                if not fixed[t, i]:
                    has_E = True
    Uj, Xj = _row_responses(A, B, R2, wu, fixed, gsign, has_E, row_idx, P, Huu, Lc, Kg, Acl, n, m)
    Sc = _coupling_matrix(has_E, row_idx, fixed, gsign, Uj, Xj, n, m)
    nrow = Sc.shape[0]
    if nrow > 0 and not ldl(Sc, nrow):
        return False, J
    Jx = np.zeros(((T + 1) * n, T * p)) if row_idx.shape[0] > 0 else np.zeros((0, T * p))
    _batched(A, B, C, R2, fixed, P, Lc, Kg, Acl, J, Jx, n, m)
    if nrow > 0:
        _add_row_corrections(J, Jx, Sc, Uj, has_E, row_idx, fixed, gsign, n, m)
    return True, J


@njit(cache=True, error_model="numpy")
def _row_responses(A, B, R2, wu, fixed, gsign, has_E, row_idx, P, Huu, Lc, Kg, Acl, n, m):
    """``(Uj, Xj)``: the responses of the LQ problem to each coupling row's multiplier.

    Row 0 is the energy row when ``has_E`` (its input gradient is ``gsign`` on the
    free entries); the others put a unit on the stacked state ``row_idx[r]``.
    Shapes ``(nrow, T, m)`` and ``(nrow, T + 1, n)``.
    """
    T = fixed.shape[0]
    off = 1 if has_E else 0
    nrow = row_idx.shape[0] + off
    zu = np.zeros((T, m))
    ze = np.zeros((T, n))
    z0 = np.zeros(n)
    pv = np.empty((T + 1, n))
    kv = np.empty((T, m))
    Uj = np.zeros((nrow, T, m))
    Xj = np.zeros((nrow, T + 1, n))
    Lj = np.zeros((nrow, T + 1, n))
    qx = np.zeros((T + 1, n))
    qu = np.zeros((T, m))
    qxf = qx.reshape(-1)
    for r in range(nrow):
        if has_E and r == 0:
            for t in range(T):
                for i in range(m):
                    qu[t, i] = 0.0 if fixed[t, i] else gsign[t, i]
        else:
            qu[:, :] = 0.0
            qxf[row_idx[r - off]] = 1.0
        riccati_solve(B, R2, wu, fixed, zu, P, Huu, Lc, Kg, Acl, qx, qu, ze, z0, pv, kv,
                      Xj[r], Uj[r], Lj[r], n, m)  # fmt: skip
        if not (has_E and r == 0):
            qxf[row_idx[r - off]] = 0.0
    return Uj, Xj


@njit(cache=True, error_model="numpy")
def _coupling_matrix(has_E, row_idx, fixed, gsign, Uj, Xj, n, m):
    """The (symmetrised) Schur complement of the coupling rows, ``-D`` applied to the responses."""
    off = 1 if has_E else 0
    nrow = Uj.shape[0]
    Sc = np.empty((nrow, nrow))
    for r in range(nrow):
        for q in range(nrow):
            Sc[r, q] = -_row_dot(r, has_E, row_idx, off, fixed, gsign, Uj[q], Xj[q], n, m)
    for r in range(nrow):
        for q in range(r):
            avg = 0.5 * (Sc[r, q] + Sc[q, r])
            Sc[r, q] = avg
            Sc[q, r] = avg
    return Sc


@njit(cache=True, error_model="numpy")
def _add_row_corrections(J, Jx, Sc, Uj, has_E, row_idx, fixed, gsign, n, m):
    """``J += U dnu`` with ``Sc dnu = D J``, all columns at once (``Sc`` factorised by `ldl`)."""
    T = fixed.shape[0]
    off = 1 if has_E else 0
    nrow = Sc.shape[0]
    Tp = J.shape[1]
    DJ = np.zeros((nrow, Tp))
    for r in range(nrow):
        if has_E and r == 0:
            for t in range(T):
                for i in range(m):
                    if not fixed[t, i]:
                        _axpy(DJ, 0, gsign[t, i], J, t * m + i, 0, Tp)
        else:
            ri = row_idx[r - off]
            for cc in range(Tp):
                DJ[r, cc] = Jx[ri, cc]
    vec = np.empty(nrow)
    for cc in range(Tp):
        for r in range(nrow):
            vec[r] = DJ[r, cc]
        ldl_solve(Sc, vec, nrow)
        for r in range(nrow):
            DJ[r, cc] = vec[r]
    for t in range(T):
        for i in range(m):
            for r in range(nrow):
                _axpy(J, t * m + i, Uj[r, t, i], DJ, r, 0, Tp)


@njit(cache=True, error_model="numpy")
def _axpy(Y, iy, a, X, ix, c0, c1):
    """``Y[iy, c0:c1] += a * X[ix, c0:c1]`` (the innermost, vectorisable loop)."""
    for cc in range(c0, c1):
        Y[iy, cc] += a * X[ix, cc]


@njit(cache=True, error_model="numpy")
def _batched(A, B, C, R2, fixed, P, Lc, Kg, Acl, J, Jx, n, m):
    """Fill ``J`` with ``d u / d S`` of the LQ problem with inputs ``fixed`` held at zero.

    ``Jx``, if it has rows, gets ``d x / d S`` for the ``(T+1) n`` stacked states.

    All ``T p`` right-hand sides (a unit forecast entry enters the dynamics as
    ``C[:, j]`` at one stage) are propagated together: backward through the
    Riccati back-substitution (only columns at or after the stage are nonzero),
    then forward through the closed loop.
    """
    kmat = _batched_backward(B, C, R2, fixed, P, Lc, Kg, Acl, n, m)
    _batched_forward(A, B, C, Kg, kmat, J, Jx, n, m)


@njit(cache=True, error_model="numpy")
def _batched_backward(B, C, R2, fixed, P, Lc, Kg, Acl, n, m):
    """The feedforward terms ``k_t`` of every right-hand side, shape ``(T m, T p)``."""
    T = fixed.shape[0]
    p = C.shape[1]
    Tp = T * p
    pn = np.zeros((n, Tp))
    W = np.zeros((n, Tp))
    Y = np.zeros((n, Tp))
    Z = np.zeros((m, Tp))
    kmat = np.zeros((T * m, Tp))
    col = np.empty(m)
    Hinv = np.empty((m, m))
    HB = np.empty((m, n))
    PC = np.empty((n, p))
    for t in range(T - 1, -1, -1):
        c0 = t * p
        # W = p_{t+1} + P_{t+1} E_t  (E_t = C in the columns of stage t)
        for i in range(n):
            for j in range(p):
                acc = 0.0
                for k in range(n):
                    acc += P[t + 1, i, k] * C[k, j]
                PC[i, j] = acc
        for i in range(n):
            for cc in range(c0, Tp):
                W[i, cc] = pn[i, cc]
            for j in range(p):
                W[i, c0 + j] += PC[i, j]
        # k_t = -Huu^{-1} B' W on the free entries (Hinv: masked inverse of this stage)
        for j in range(m):
            for i in range(m):
                col[i] = 1.0 if i == j else 0.0
            ldl_solve(Lc[t], col, m)
            for i in range(m):
                Hinv[i, j] = 0.0 if (fixed[t, i] or fixed[t, j]) else col[i]
        for i in range(m):
            for k in range(n):
                acc = 0.0
                for j in range(m):
                    acc -= Hinv[i, j] * B[k, j]
                HB[i, k] = acc
        for i in range(m):
            r = t * m + i
            for cc in range(c0, Tp):
                kmat[r, cc] = 0.0
            for k in range(n):
                _axpy(kmat, r, HB[i, k], W, k, c0, Tp)
        if t == 0:
            break
        # p_t = K' Hu k + Acl' (P (B k + E_t) + p_{t+1})   (Joseph form, zero costs)
        for i in range(n):
            for cc in range(c0, Tp):
                W[i, cc] = 0.0
            for k in range(m):
                _axpy(W, i, B[i, k], kmat, t * m + k, c0, Tp)
            for j in range(p):
                W[i, c0 + j] += C[i, j]
        for i in range(n):
            for cc in range(c0, Tp):
                Y[i, cc] = pn[i, cc]
            for k in range(n):
                _axpy(Y, i, P[t + 1, i, k], W, k, c0, Tp)
        for i in range(m):
            for cc in range(c0, Tp):
                Z[i, cc] = 0.0
            for k in range(m):
                _axpy(Z, i, R2[i, k], kmat, t * m + k, c0, Tp)
        for i in range(n):
            for cc in range(c0, Tp):
                pn[i, cc] = 0.0
            for k in range(m):
                _axpy(pn, i, Kg[t, k, i], Z, k, c0, Tp)
            for k in range(n):
                _axpy(pn, i, Acl[t, k, i], Y, k, c0, Tp)
    return kmat


@njit(cache=True, error_model="numpy")
def _batched_forward(A, B, C, Kg, kmat, J, Jx, n, m):
    """The forward pass (``x_0 = 0``, ``u_t = K_t x_t + k_t``, the dynamics) into ``J``, ``Jx``."""
    T = Kg.shape[0]
    p = C.shape[1]
    Tp = T * p
    X = np.zeros((n, Tp))
    Xn = np.zeros((n, Tp))
    for t in range(T):
        for i in range(m):
            r = t * m + i
            for cc in range(Tp):
                J[r, cc] = kmat[r, cc]
            for k in range(n):
                _axpy(J, r, Kg[t, i, k], X, k, 0, Tp)
        for i in range(n):
            for cc in range(Tp):
                Xn[i, cc] = 0.0
            for k in range(n):
                _axpy(Xn, i, A[i, k], X, k, 0, Tp)
            for k in range(m):
                _axpy(Xn, i, B[i, k], J, t * m + k, 0, Tp)
            for j in range(p):
                Xn[i, t * p + j] += C[i, j]
        for i in range(n):
            for cc in range(Tp):
                X[i, cc] = Xn[i, cc]
            if Jx.shape[0] > 0:
                r = (t + 1) * n + i
                for cc in range(Tp):
                    Jx[r, cc] = Xn[i, cc]


@njit(cache=True, error_model="numpy")
def _row_dot(r, has_E, row_idx, off, fixed, gsign, u, x, n, m):
    """``D_r v`` for coupling row ``r`` (the energy row first, then state rows)."""
    if has_E and r == 0:
        acc = 0.0
        T = u.shape[0]
        for t in range(T):
            for i in range(m):
                if not fixed[t, i]:
                    acc += gsign[t, i] * u[t, i]
        return acc
    return x.reshape(-1)[row_idx[r - off]]


def dense_jacobian(system: InputDrivenSystem, horizon: int, active: ActiveSet) -> np.ndarray:
    """The same jacobian from the condensed matrices by least squares.

    Used when the active rows are linearly dependent; ``O((T m)^3)``. The condensed
    matrices are built here (no Cholesky of ``K``, which fails for long open-loop
    unstable horizons) and the KKT system is solved by SVD-based least squares.
    """
    T, n, m, p = horizon, system.n, system.m, system.p
    A, B, C = system.A, system.B, system.C
    M = np.zeros((T * n, T * m))
    N = np.zeros((T * n, T * p))
    AB, AC = B.copy(), C.copy()
    for lag in range(T):
        for t in range(lag, T):
            j = t - lag
            M[t * n : (t + 1) * n, j * m : (j + 1) * m] = AB
            N[t * n : (t + 1) * n, j * p : (j + 1) * p] = AC
        AB, AC = A @ AB, A @ AC
    Qbar = np.kron(np.eye(T), system.Q)
    K = np.kron(np.eye(T), system.R) + M.T @ Qbar @ M
    L = M.T @ Qbar @ N
    free = (active.ucode.reshape(-1) == 0).nonzero()[0]
    J = np.zeros((T * m, T * p))
    if free.size == 0:
        return J
    rows_u, rows_s = [], []
    if active.energy_row:
        rows_u.append(active.gsign.reshape(-1)[free])
        rows_s.append(np.zeros(T * p))
    for flat in active.row_idx:
        k = int(flat) - n  # index into x_1 .. x_T stacked
        rows_u.append(M[k, free])
        rows_s.append(N[k])
    K_ff = 2.0 * K[np.ix_(free, free)]
    L_f = 2.0 * L[free]
    if rows_u:
        D = np.vstack(rows_u)
        Ds = np.vstack(rows_s)
        kkt = np.block([[K_ff, D.T], [D, np.zeros((D.shape[0], D.shape[0]))]])
        rhs = np.vstack([-L_f, -Ds])
    else:
        kkt, rhs = K_ff, -L_f
    J[free] = scipy.linalg.lstsq(kkt, rhs)[0][: free.size]
    return J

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
used instead (`dense_jacobian`).

`first_action_rows` gives only the first action's rows, in ``O(T)``, when the
active set has no coupling row. Both kernels run in the compiled extension
`battery_adv_env.control.kernels` (``csrc/sensitivity.hpp``).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from battery_adv_env.control import kernels
from battery_adv_env.control.sensitivity.plan_active_set import ActiveSet
from battery_adv_env.system import InputDrivenSystem

__all__ = ["active_set_jacobian", "dense_jacobian", "first_action_rows"]


def _f64(a) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64)


def active_set_jacobian(A, B, C, Q2, R2, ucode, gsign, energy_row, row_idx):
    """Return ``d u / d S`` of the plan on an active set, by Riccati solves and a Schur complement.

    Every forecast entry is one right-hand side of the LQ problem with the
    fixed inputs held (all ``T p`` propagated together); the coupling rows
    (the energy row, then the state rows) are added through their Schur
    complement.

    Args:
        A: the dynamics, shape ``(n, n)``.
        B: the input matrix, shape ``(n, m)``.
        C: the forecast's drive, shape ``(n, p)``.
        Q2: ``2 Q``, shape ``(n, n)``.
        R2: ``2 R``, shape ``(m, m)``.
        ucode: shape ``(T, m)``, nonzero on the fixed inputs (`ActiveSet.ucode`).
        gsign: shape ``(T, m)``, the signs of the energy row.
        energy_row: whether the energy budget is an active equality.
        row_idx: flat indices into the ``(T + 1, n)`` states of the active state bounds.

    Returns:
        ``(ok, J)``: ``J`` of shape ``(T m, T p)`` (stacked time-major); ``ok`` is
        False (and ``J`` zero) when a factorisation fails, i.e. the active rows
        are linearly dependent (`dense_jacobian` then gives the least-squares answer).
    """
    ucode = np.ascontiguousarray(ucode, dtype=np.int64)
    T, m = ucode.shape
    C = _f64(C)
    J = np.empty((T * m, T * C.shape[1]))
    ok = kernels.active_set_jacobian(
        _f64(A), _f64(B), C, _f64(Q2), _f64(R2), ucode, _f64(gsign), bool(energy_row),
        np.ascontiguousarray(row_idx, dtype=np.int64), J,
    )  # fmt: skip
    return ok, J


def first_action_rows(A, B, C, Q2, R2, fixed):
    """Return the first action's rows of the jacobian on an active set without coupling rows.

    With the ``fixed`` inputs held and no active state bound or energy budget,
    the plan is the LQ solution: ``d u_0 / d x_0 = K_0`` and
    ``d u_0 / d c_s = G_s P_{s+1}`` with ``G_0 = -H_0^+ B'``, ``G_s = G_{s-1} F_s``,
    ``F_s = Acl_s' - (K_s' R2 + Acl_s' P_{s+1} B) H_s^+ B'`` (``H_s^+`` the inverse
    on the free entries, zero on the fixed ones): ``O(T (n + m)^3)`` instead of the
    ``O(T^2 p)`` of the whole jacobian.

    Args:
        A: the dynamics, shape ``(n, n)``.
        B: the input matrix, shape ``(n, m)``.
        C: the forecast's drive, shape ``(n, p)``.
        Q2: ``2 Q``, shape ``(n, n)``.
        R2: ``2 R``, shape ``(m, m)``.
        fixed: shape ``(T, m)``, the inputs held.

    Returns:
        ``(ok, state, rows)``: ``d u_0 / d x_0`` of shape ``(m, n)`` and
        ``d u_0 / d S`` of shape ``(m, T p)``; ``ok`` is False (both zero) when the
        Riccati factorisation meets a non-positive pivot.
    """
    fixed = np.ascontiguousarray(fixed, dtype=np.bool_)
    B, C = _f64(B), _f64(C)
    (n, m), T = B.shape, fixed.shape[0]
    state = np.empty((m, n))
    rows = np.empty((m, T * C.shape[1]))
    ok = kernels.first_action_rows(_f64(A), B, C, _f64(Q2), _f64(R2), fixed, state, rows)
    return ok, state, rows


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

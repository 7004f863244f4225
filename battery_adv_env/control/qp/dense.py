"""Small dense kernels of the MPC solver: in-place LDL' factorisation and solve."""

from __future__ import annotations

from numba import njit

__all__ = ["ldl", "ldl_solve"]


@njit(cache=True, error_model="numpy", inline="always")
def ldl(L, m):
    """In-place LDL' of the leading ``m x m`` block; False if not positive definite.

    Below the diagonal: the unit lower factor; on it: the reciprocal pivots ``1 / D``.
    """
    for j in range(m):
        d = L[j, j]
        for k in range(j):
            d -= L[j, k] * L[j, k] * L[k, k]
        if not d > 0.0:
            return False
        inv = 1.0 / d
        L[j, j] = inv
        for i in range(j + 1, m):
            acc = L[i, j]
            for k in range(j):
                acc -= L[i, k] * L[j, k] * L[k, k]
            L[i, j] = acc
    for j in range(m):
        for i in range(j + 1, m):
            L[i, j] *= L[j, j]
    return True


@njit(cache=True, error_model="numpy", inline="always")
def ldl_solve(L, b, m):
    """Solve ``L D L' y = b`` in place (``L`` from `ldl`)."""
    for i in range(m):
        acc = b[i]
        for k in range(i):
            acc -= L[i, k] * b[k]
        b[i] = acc
    for i in range(m):
        b[i] *= L[i, i]
    for i in range(m - 1, -1, -1):
        acc = b[i]
        for k in range(i + 1, m):
            acc -= L[k, i] * b[k]
        b[i] = acc

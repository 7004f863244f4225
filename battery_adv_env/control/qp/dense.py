"""Small dense kernels of the MPC solver: in-place Cholesky factorisation and solve."""

from __future__ import annotations

import math

from numba import njit

__all__ = ["chol", "chol_solve"]


@njit(cache=True, error_model="numpy")
def chol(L, m):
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
def chol_solve(L, b, m):
    """Solve ``L L' y = b`` in place (``L`` from `chol`)."""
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

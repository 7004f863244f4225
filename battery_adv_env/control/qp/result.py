"""What every MPC kernel returns: the forcing term it starts from and the result tuple it ends with.

A result is ``(code, iterations, u, x, lam, zul, zuu, zxl, zxu, nuE, g, kkt,
polished, mu, J, violation)`` (see `battery_adv_env.control.qp.ipm.solve_mpc`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from battery_adv_env.control.qp.kkt import certificate
from battery_adv_env.control.qp.status import (
    CODE_FAILED,
    CODE_INACCURATE,
    CODE_OPTIMAL,
    KIND_U,
    KIND_X,
    KKT_OPTIMAL,
)

__all__ = [
    "epigraph_entries",
    "failed_result",
    "finish",
    "fixed_multipliers",
    "forcing_term",
    "iterate_multipliers",
]


@njit(cache=True, error_model="numpy")
def forcing_term(C, x0, S, n, m):
    """Return ``c_t = C S_t`` ``(T, n)``, or an empty array if ``x0`` or ``S`` is not finite."""
    for i in range(x0.shape[0]):
        if not math.isfinite(x0[i]):
            return np.empty((0, n))
    T, p = S.shape
    c = np.empty((T, n))
    for t in range(T):
        for i in range(n):
            acc = 0.0
            for j in range(p):
                if not math.isfinite(S[t, j]):
                    return np.empty((0, n))
                acc += C[i, j] * S[t, j]
            c[t, i] = acc
    return c


@njit(cache=True, error_model="numpy")
def failed_result(T, n, m, x0, code=CODE_FAILED):
    """The result of a failed solve (zeros, infinite residual and objective)."""
    x = np.zeros((T + 1, n))
    for i in range(n):
        x[0, i] = x0[i]
    return (
        code, 0, np.zeros((T, m)), x, np.zeros((T + 1, n)), np.zeros((T, m)),
        np.zeros((T, m)), np.zeros((T + 1, n)), np.zeros((T + 1, n)), 0.0, np.zeros((T, m)),
        np.inf, False, np.inf, np.inf, np.inf,
    )  # fmt: skip


@njit(cache=True, error_model="numpy")
def finish(A, B, Q2, R2, c, x0, ulo, uhi, xlo, xhi, E, u, lam, zul, zuu, zxl, zxu, nuE, g,
           iters, polished, mu, n, m):  # fmt: skip
    """Roll the plan out, measure its KKT residual and build the result (code by that residual)."""
    T, _m = u.shape
    x = np.empty((T + 1, n))
    kkt, obj, viol = certificate(
        A, B, Q2, R2, c, x0, ulo, uhi, xlo, xhi, E, u, lam, zul, zuu, zxl, zxu, nuE, g, x, n, m
    )
    code = CODE_OPTIMAL if kkt <= KKT_OPTIMAL else CODE_INACCURATE
    if not math.isfinite(kkt):
        code = CODE_FAILED
    return (code, iters, u, x, lam, zul, zuu, zxl, zxu, nuE, g, kkt, polished, mu, obj, viol)


@njit(cache=True, error_model="numpy")
def epigraph_entries(esg, fixed, has_E, n, m):
    """The input entries whose sign the box leaves open (an epigraph variable in the energy row)."""
    T = esg.shape[0]
    epi = np.zeros((T, m), dtype=np.bool_)
    if has_E:
        for t in range(T):
            for i in range(m):
                epi[t, i] = esg[t, i] == 0.0 and not fixed[t, i]
    return epi


@njit(cache=True, error_model="numpy")
def fixed_multipliers(B, R2, fixed, u, lam, nuE, g, zul, zuu, n, m):
    """A fixed entry's box multiplier is whatever balances its input stationarity."""
    T = u.shape[0]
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


@njit(cache=True, error_model="numpy")
def iterate_multipliers(B, R2, kind, idx, sgn, esg, epi, fixed, has_E, u, lam, z, zE, n, m):
    """The multipliers of an unpolished iterate: ``(zul, zuu, zxl, zxu, nuE, g)``."""
    T = u.shape[0]
    zul, zuu, g = np.zeros((T, m)), np.zeros((T, m)), np.zeros((T, m))
    zxl, zxu = np.zeros((T + 1, n)), np.zeros((T + 1, n))
    for j in range(kind.shape[0]):
        k = kind[j]
        if k == KIND_U:
            (zuu if sgn[j] > 0 else zul).reshape(-1)[idx[j]] = z[j]
        elif k == KIND_X:
            (zxu if sgn[j] > 0 else zxl).reshape(-1)[idx[j]] = z[j]
        else:
            g.reshape(-1)[idx[j]] += sgn[j] * z[j]
    nuE = zE if has_E else 0.0
    if has_E and nuE > 0.0:
        for t in range(T):
            for i in range(m):
                g[t, i] = g[t, i] / nuE if epi[t, i] else esg[t, i]
    fixed_multipliers(B, R2, fixed, u, lam, nuE, g, zul, zuu, n, m)
    return zul, zuu, zxl, zxu, nuE, g

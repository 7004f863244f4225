"""KKT measures of the MPC solver: the scale-aware residual, the objective, input stationarity."""

from __future__ import annotations

import math

from numba import njit

__all__ = ["input_stationarity", "kkt_measure", "objective_violation"]


@njit(cache=True, error_model="numpy")
def _rollout(A, B, c, x0, u, x):
    """``x_{t+1} = A x_t + B u_t + c_t`` from ``x0`` into ``x``."""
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


@njit(cache=True, error_model="numpy")
def _stationarity(A, B, Q2, R2, ulo, uhi, xlo, xhi, E, u, lam, zul, zuu, zxl, zxu, nuE, g, x):
    """The largest stationarity residual and the scales: ``(stat, gs, xs)``."""
    T, m = u.shape
    n = A.shape[0]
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
    if math.isfinite(E):
        xs = max(xs, E)
    return stat, gs, xs


@njit(cache=True, error_model="numpy")
def _violations(ulo, uhi, xlo, xhi, E, u, zul, zuu, zxl, zxu, nuE, g, x):
    """Primal violation, complementarity, wrong-signed multipliers, subgradient excess."""
    T, m = u.shape
    n = x.shape[1]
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
        prim = max(prim, l1 - E)
        comp = max(comp, abs(nuE * (E - l1)))
        dual = max(dual, -nuE)
    else:
        dual = max(dual, abs(nuE))
    return prim, comp, dual, sub


@njit(cache=True, error_model="numpy")
def kkt_measure(A, B, Q2, R2, c, x0, ulo, uhi, xlo, xhi, E, u, lam, zul, zuu, zxl, zxu, nuE, g, x):
    """Roll ``u`` out into ``x`` and return the scale-aware KKT residual of the plan.

    ``xlo``/``xhi``/``zxl``/``zxu``/``lam`` have shape ``(T+1, n)`` (row 0 unused).
    The residual is the max of: stationarity / gs, primal violation / xs,
    complementarity / (gs xs), negative multipliers / gs, where ``gs`` is
    ``max(1, largest term of the stationarity equations)`` and ``xs`` is
    ``max(1, largest |u|, |x| or finite bound)``.
    """
    _rollout(A, B, c, x0, u, x)
    stat, gs, xs = _stationarity(A, B, Q2, R2, ulo, uhi, xlo, xhi, E, u, lam, zul, zuu, zxl, zxu,
                                 nuE, g, x)  # fmt: skip
    prim, comp, dual, sub = _violations(ulo, uhi, xlo, xhi, E, u, zul, zuu, zxl, zxu, nuE, g, x)
    return max(stat / gs, prim / xs, comp / (gs * xs), dual / gs, sub)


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
def input_stationarity(B, R2, u, lam, zul, zuu, nuE, g):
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

"""KKT measures of the MPC solver: the scale-aware residual, the objective, input stationarity."""

from __future__ import annotations

import math

from numba import njit

__all__ = ["certificate", "input_stationarity", "kkt_measure", "objective_violation"]


@njit(cache=True, error_model="numpy", inline="always")
def _bounds_at(v, lo, hi, zl, zu, xl, pr, cp, du):
    """One entry's bounds folded into the scale, primal, complementarity and dual maxima."""
    if math.isfinite(lo):
        xl = max(xl, abs(lo))
        pr = max(pr, lo - v)
        cp = max(cp, abs(zl * (v - lo)))
    else:
        du = max(du, abs(zl))
    if math.isfinite(hi):
        xl = max(xl, abs(hi))
        pr = max(pr, v - hi)
        cp = max(cp, abs(zu * (hi - v)))
    else:
        du = max(du, abs(zu))
    return xl, pr, cp, max(du, max(-zl, -zu))


@njit(cache=True, error_model="numpy", inline="always")
def _inputs_at(B, R2, ulo, uhi, t, u, lam, zul, zuu, nuE, g, n, m):
    """Stage ``t``'s input rows: ``(gs, xs, stat, prim, comp, dual, sub, u'R2 u, |u|_1)``."""
    gl, xl, st, pr, cp, du, sb, quad, l1 = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    for i in range(m):
        ui, zl, zu = u[t, i], zul[t, i], zuu[t, i]
        r = 0.0
        for j in range(m):
            v = R2[i, j] * u[t, j]
            r += v
            gl = max(gl, abs(v))
        quad += ui * r
        for j in range(n):
            v = B[j, i] * lam[t + 1, j]
            r += v
            gl = max(gl, abs(v))
        ng = nuE * g[t, i]
        r += -zl + zu + ng
        gl = max(gl, max(abs(zl), abs(zu)), abs(ng))
        st = max(st, abs(r))
        xl = max(xl, abs(ui))
        l1 += abs(ui)
        xl, pr, cp, du = _bounds_at(ui, ulo[t, i], uhi[t, i], zl, zu, xl, pr, cp, du)
        if nuE != 0.0:
            sb = max(sb, abs(g[t, i]) - 1.0)
            cp = max(cp, abs(nuE * (abs(ui) - g[t, i] * ui)))
    return gl, xl, st, pr, cp, du, sb, quad, l1


@njit(cache=True, error_model="numpy", inline="always")
def _states_at(A, Q2, xlo, xhi, t, lam, zxl, zxu, x, n, m):
    """State ``x_t``'s rows (``t >= 1``): ``(gs, xs, stat, prim, comp, dual, x'Q2 x, excess)``."""
    T = lam.shape[0] - 1
    gl, xl, st, pr, cp, du, quad, viol = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    for i in range(n):
        xi, zl, zu = x[t, i], zxl[t, i], zxu[t, i]
        r = -lam[t, i] - zl + zu
        gl = max(gl, max(abs(lam[t, i]), abs(zl)), abs(zu))
        qx = 0.0
        for j in range(n):
            v = Q2[i, j] * x[t, j]
            qx += v
            r += v
            gl = max(gl, abs(v))
            if t < T:
                v = A[j, i] * lam[t + 1, j]
                r += v
                gl = max(gl, abs(v))
        quad += xi * qx
        st = max(st, abs(r))
        xl = max(xl, abs(xi))
        lo, hi = xlo[t, i], xhi[t, i]
        viol += max(0.0, xi - hi) + max(0.0, lo - xi)
        xl, pr, cp, du = _bounds_at(xi, lo, hi, zl, zu, xl, pr, cp, du)
    return gl, xl, st, pr, cp, du, quad, viol


@njit(cache=True, error_model="numpy")
def certificate(
    A, B, Q2, R2, c, x0, ulo, uhi, xlo, xhi, E, u, lam, zul, zuu, zxl, zxu, nuE, g, x, n, m
):
    """`kkt_measure` and `objective_violation` of the plan in one pass: ``(kkt, J, violation)``.

    Rolls ``u`` out into ``x`` stage by stage and measures each stage's rows
    as soon as its state exists (the same residual, objective and violation as
    the two functions, up to the order of the sums).
    """
    T = u.shape[0]
    gs, xs, stat, prim, comp, dual, sub = 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0
    J = 0.0
    for i in range(n):
        x[0, i] = x0[i]
        for j in range(n):
            J += 0.5 * x0[i] * Q2[i, j] * x0[j]
    viol = 0.0
    l1 = 0.0
    for t in range(T):
        for i in range(n):
            s = c[t, i]
            for j in range(n):
                s += A[i, j] * x[t, j]
            for j in range(m):
                s += B[i, j] * u[t, j]
            x[t + 1, i] = s
        gu, xu, su, pu, cu, du, sb, qu, a1 = _inputs_at(B, R2, ulo, uhi, t, u, lam, zul, zuu, nuE,
                                                       g, n, m)  # fmt: skip
        gx, xx, sx, px, cx, dx, qx, vx = _states_at(A, Q2, xlo, xhi, t + 1, lam, zxl, zxu, x, n, m)
        gs, xs, stat = max(gs, max(gu, gx)), max(xs, max(xu, xx)), max(stat, max(su, sx))
        prim, comp, dual = max(prim, max(pu, px)), max(comp, max(cu, cx)), max(dual, max(du, dx))
        sub = max(sub, sb)
        J += 0.5 * (qu + qx)
        viol += vx
        l1 += a1
    if math.isfinite(E):
        xs = max(xs, E)
        prim = max(prim, l1 - E)
        comp = max(comp, abs(nuE * (E - l1)))
        dual = max(dual, -nuE)
        viol += max(0.0, l1 - E)
    else:
        dual = max(dual, abs(nuE))
    kkt = max(max(stat / gs, prim / xs), max(comp / (gs * xs), dual / gs), sub)
    return kkt, J, viol


@njit(cache=True, error_model="numpy")
def kkt_measure(
    A, B, Q2, R2, c, x0, ulo, uhi, xlo, xhi, E, u, lam, zul, zuu, zxl, zxu, nuE, g, x, n, m
):
    """Roll ``u`` out into ``x`` and return the scale-aware KKT residual of the plan.

    ``xlo``/``xhi``/``zxl``/``zxu``/``lam`` have shape ``(T+1, n)`` (row 0 unused).
    The residual is the max of: stationarity / gs, primal violation / xs,
    complementarity / (gs xs), negative multipliers / gs, where ``gs`` is
    ``max(1, largest term of the stationarity equations)`` and ``xs`` is
    ``max(1, largest |u|, |x| or finite bound)``.
    """
    return certificate(A, B, Q2, R2, c, x0, ulo, uhi, xlo, xhi, E, u, lam, zul, zuu, zxl, zxu,
                       nuE, g, x, n, m)[0]  # fmt: skip


@njit(cache=True, error_model="numpy")
def objective_violation(Q2, R2, xlo, xhi, E, u, x, n, m):
    """Return ``(J, violation)``: the cost of Eq. (2) and the total violation.

    The violation sums the excess over the state bounds (``xlo``/``xhi`` of shape
    ``(T+1, n)``) and over the energy budget.
    """
    T = u.shape[0]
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
def input_stationarity(B, R2, u, lam, zul, zuu, nuE, g, n, m):
    """Largest |input stationarity residual| (used to verify a polished point)."""
    T = u.shape[0]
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

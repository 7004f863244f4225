"""The warm-started MPC solve across calls, with its data packed into a few flat arrays.

A controller re-plans on nearby problems (the next window, another forecast of
the same window), whose active sets differ in a few entries at most. `warm_solve`
starts the primal-dual active-set rounds of
`battery_adv_env.control.qp.active_set.active_set_rounds` from the active set of
the previous plan (`record_active_set`) and accepts the result only if the
kernel's KKT test does (residual <= `KKT_OPTIMAL`): it is then the same unique
optimum as a cold solve.

At the paper's sizes a solve takes tens of microseconds, so what it costs to
call matters: the problem data travel as two flat arrays (`pack_problem`), the
active set as two more, the kept factorisations as one, and the result is
written into one flat buffer (`result_views` reads it): a call passes eight
arrays and boxes a few scalars.

Layouts (row-major, shapes as in `battery_adv_env.control.qp.ipm.solve_mpc`):
``idata = [T, n, m, p, nc, kind (nc), idx (nc), fixed (T m)]``, ``fdata = [E,
gain, limit, A, B, C, Q2, R2, ulo, uhi, xlo, xhi, sgn (nc), h (nc), esg]``;
state ``state_i = [ucode (T m), xact (nc)]``, ``state_f = [gsign (T m), energy
row binds, tol_p, tol_d]`` and the cache ``[the factorisations of the
last active sets without active state rows (`~battery_adv_env.control.qp.factor_cache`),
ufix, zx, zu (the scratch of `polish_workspace`)]`` (`new_state`); result
buffer ``[u, g, zul, zuu (T m each), x, lam, zxl, zxu ((T + 1) n each; row 0 of
the last three unused)]``, where the rounds write their point directly.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from battery_adv_env.control.qp.active_set import active_set_rounds_on
from battery_adv_env.control.qp.factor_cache import cache_size, cache_slots, slot_count
from battery_adv_env.control.qp.kkt import certificate
from battery_adv_env.control.qp.result import epigraph_entries, forcing_term
from battery_adv_env.control.qp.status import (
    CODE_BAD_INPUT,
    CODE_FAILED,
    CODE_INACCURATE,
    CODE_OPTIMAL,
    KIND_X,
    KKT_OPTIMAL,
)
from battery_adv_env.control.qp.views import c_copy, c_flat, c_view

__all__ = [
    "new_state",
    "pack_problem",
    "record_active_set",
    "result_size",
    "result_views",
    "warm_solve",
]


def pack_problem(
    A, B, C, Q2, R2, ulo, uhi, xlo, xhi, E, kind, idx, sgn, h, esg, fixed, screen
) -> tuple[np.ndarray, np.ndarray]:
    """Pack a controller's fixed kernel data into ``(fdata, idata)`` (see the layouts).

    ``screen`` is ``(gain, limit)`` of
    `battery_adv_env.system.InputDrivenSystem.safe_drive`: inputs with
    ``max|x0| + gain max|S| > limit`` are left to the caller's full checks.

    Example:
        >>> import numpy as np
        >>> one = np.ones((1, 1))
        >>> lo, hi = np.zeros((2, 1)), np.ones((2, 1))
        >>> fd, idata = pack_problem(one, one, one, one, one, lo, hi, np.zeros((3, 1)),
        ...     np.ones((3, 1)), np.inf, np.zeros(0, int), np.zeros(0, int), np.zeros(0),
        ...     np.zeros(0), hi, np.zeros((2, 1), bool), (2.0, 1e300))
        >>> idata[:5].tolist(), fd.size
        ([2, 1, 1, 1, 0], 20)
    """
    T, m = ulo.shape
    n, p = C.shape
    floats = [np.array([E, screen[0], screen[1]], dtype=float)]
    floats += [np.asarray(a, dtype=float).ravel() for a in (A, B, C, Q2, R2, ulo, uhi, xlo, xhi)]
    floats += [np.asarray(a, dtype=float).ravel() for a in (sgn, h, esg)]
    ints = [np.array([T, n, m, p, kind.size], dtype=np.int64), kind, idx, fixed.ravel()]
    return np.concatenate(floats), np.concatenate([np.asarray(a, np.int64).ravel() for a in ints])


def result_size(T: int, n: int, m: int) -> int:
    """Length of the result buffer of `warm_solve`."""
    return 4 * T * m + 4 * (T + 1) * n


def new_state(T: int, n: int, m: int, nc: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Empty state arrays ``(state_i, state_f, cache)`` for `record_active_set` / `warm_solve`."""
    slots = cache_size(T, n, m)
    cache = np.zeros(slots + 2 * T * m + (T + 1) * n)
    cache[0] = slot_count(T, n, m)
    return np.zeros(T * m + nc, dtype=np.int64), np.zeros(T * m + 3), cache


@njit(cache=True, error_model="numpy", inline="always")
def _cache_views(cache, T, n, m):
    """``(slots, (ufix, zx, zu))``: the kept factorisations, the scratch of `polish_workspace`."""
    slots = cache_slots(cache, T, n, m)
    o = cache.shape[0] - 2 * T * m - (T + 1) * n
    extra = (c_view(cache[o : o + T * m], (T, m)),
             c_view(cache[o + T * m : o + T * m + (T + 1) * n], (T + 1, n)),
             c_view(cache[o + T * m + (T + 1) * n :], (T, m)))  # fmt: skip
    return slots, extra


@njit(cache=True, error_model="numpy", inline="always")
def _buffer_views(buf, T, n, m):
    """``(u, g, zul, zuu)`` of shape ``(T, m)``, ``(x, lam, zxl, zxu)`` of ``(T + 1, n)``."""
    k, s = T * m, (T + 1) * n
    return (c_view(buf[:k], (T, m)), c_view(buf[k : 2 * k], (T, m)),
            c_view(buf[2 * k : 3 * k], (T, m)), c_view(buf[3 * k : 4 * k], (T, m)),
            c_view(buf[4 * k : 4 * k + s], (T + 1, n)),
            c_view(buf[4 * k + s : 4 * k + 2 * s], (T + 1, n)),
            c_view(buf[4 * k + 2 * s : 4 * k + 3 * s], (T + 1, n)),
            c_view(buf[4 * k + 3 * s : 4 * k + 4 * s], (T + 1, n)))  # fmt: skip


def result_views(buf: np.ndarray, T: int, n: int, m: int) -> tuple[np.ndarray, ...]:
    """Views ``(u, g, zul, zuu, x, lam, zxl, zxu)`` of a result buffer (no copies).

    ``x`` has shape ``(T + 1, n)``; ``lam``, ``zxl`` and ``zxu`` have shape ``(T, n)``
    (rows for ``x_1 .. x_T``).
    """
    k, s = 4 * T * m, (T + 1) * n
    u, g, zul, zuu = buf[:k].reshape(4, T, m)
    lam, zxl, zxu = buf[k + s :].reshape(3, T + 1, n)[:, 1:]
    return u, g, zul, zuu, buf[k : k + s].reshape(T + 1, n), lam, zxl, zxu


@njit(cache=True, error_model="numpy", inline="always")
def _problem(fdata, idata, n, m):
    """Views of the packed problem data (the inverse of `pack_problem`)."""
    T, p, nc = idata[0], idata[3], idata[4]  # n, m: the (compile-time) arguments
    kind = idata[5 : 5 + nc]
    idx = idata[5 + nc : 5 + 2 * nc]
    fixed = c_view(idata[5 + 2 * nc : 5 + 2 * nc + T * m], (T, m)) != 0
    o = 3
    sizes = (n * n, n * m, n * p, n * n, m * m, T * m, T * m, (T + 1) * n, (T + 1) * n)
    starts = np.empty(len(sizes) + 1, dtype=np.int64)
    starts[0] = o
    for i in range(len(sizes)):
        starts[i + 1] = starts[i] + sizes[i]
    A = c_view(fdata[starts[0] : starts[1]], (n, n))
    B = c_view(fdata[starts[1] : starts[2]], (n, m))
    C = c_view(fdata[starts[2] : starts[3]], (n, p))
    Q2 = c_view(fdata[starts[3] : starts[4]], (n, n))
    R2 = c_view(fdata[starts[4] : starts[5]], (m, m))
    ulo = c_view(fdata[starts[5] : starts[6]], (T, m))
    uhi = c_view(fdata[starts[6] : starts[7]], (T, m))
    xlo = c_view(fdata[starts[7] : starts[8]], (T + 1, n))
    xhi = c_view(fdata[starts[8] : starts[9]], (T + 1, n))
    o = starts[9]
    sgn = fdata[o : o + nc]
    h = fdata[o + nc : o + 2 * nc]
    esg = c_view(fdata[o + 2 * nc : o + 2 * nc + T * m], (T, m))
    return A, B, C, Q2, R2, ulo, uhi, xlo, xhi, kind, idx, sgn, h, esg, fixed


@njit(cache=True, error_model="numpy", inline="always")
def _screened(x0, S, gain, limit):
    """Whether ``max|x0| + gain max|S| <= limit`` with both below 1e100."""
    sx = 0.0
    for i in range(x0.shape[0]):
        sx = max(sx, abs(x0[i]))
    ss = 0.0
    for t in range(S.shape[0]):
        for j in range(S.shape[1]):
            ss = max(ss, abs(S[t, j]))
    return sx < 1e100 and ss < 1e100 and sx + gain * ss <= limit


@njit(cache=True, error_model="numpy")
def record_active_set(fdata, idata, u, x, lam, zul, zuu, zxl, zxu, nuE, state_i, state_f, n, m):
    """Write the active set of a solution into ``(state_i, state_f)``.

    Entries at a bound with a positive multiplier are at that bound, zero entries
    of a binding energy row (of open sign) are held at zero, state rows with a
    positive multiplier hold; the sign tolerances are ``1e-9`` times the
    solution's primal and dual scales.
    """
    _A, _B, _C, _Q2, _R2, ulo, uhi, _xl, _xh, kind, idx, sgn, _h, esg, fixed = _problem(
        fdata, idata, n, m
    )
    E = fdata[0]
    T = u.shape[0]
    xs = max(1.0, E) if math.isfinite(E) else 1.0
    gs = max(1.0, abs(nuE))
    for t in range(T):
        for i in range(m):
            xs = max(xs, abs(u[t, i]))
            gs = max(gs, abs(zul[t, i]), abs(zuu[t, i]))
    for t in range(1, x.shape[0]):
        for i in range(x.shape[1]):
            xs = max(xs, abs(x[t, i]))
            gs = max(gs, abs(lam[t, i]), abs(zxl[t, i]), abs(zxu[t, i]))
    e_act = math.isfinite(E) and nuE > 0.0
    tol = 1e-9 * xs
    for t in range(T):
        for i in range(m):
            ui, k, cd = u[t, i], t * m + i, 0
            if fixed[t, i]:
                cd = 4
            elif zul[t, i] > 0.0 and abs(ui - ulo[t, i]) <= tol:
                cd = 1
            elif zuu[t, i] > 0.0 and abs(ui - uhi[t, i]) <= tol:
                cd = 2
            elif e_act and esg[t, i] == 0.0 and abs(ui) <= tol:
                cd = 3
            state_i[k] = cd
            gsign = esg[t, i] if esg[t, i] != 0.0 else (1.0 if ui >= 0.0 else -1.0)
            state_f[k] = gsign if cd == 0 else 0.0
    zxlf, zxuf = c_flat(zxl), c_flat(zxu)
    for j in range(kind.shape[0]):
        act = kind[j] == KIND_X and (zxuf[idx[j]] if sgn[j] > 0 else zxlf[idx[j]]) > 0.0
        state_i[T * m + j] = 1 if act else 0
    state_f[T * m] = 1.0 if e_act else 0.0
    state_f[T * m + 1] = tol
    state_f[T * m + 2] = 1e-9 * gs


@njit(cache=True, error_model="numpy")
def warm_solve(fdata, idata, x0, S, state_i, state_f, cache, max_rounds, buf, n, m):
    """Solve from the stored active set (updated in place); fill ``buf`` (see the layouts).

    Returns ``(code, rounds, nuE, kkt, J, violation)``. ``code`` is
    `CODE_OPTIMAL` only if the KKT test accepts the point; `CODE_BAD_INPUT` if
    ``x0`` or ``S`` is not finite or fails the overflow screen of `pack_problem`.
    """
    A, B, C, Q2, R2, ulo, uhi, xlo, xhi, kind, idx, sgn, h, esg, fixed = _problem(
        fdata, idata, n, m
    )
    E, T, nc = fdata[0], idata[0], idata[4]
    c = forcing_term(C, x0, S, n, m)
    if c.shape[0] == 0 or not _screened(x0, S, fdata[1], fdata[2]):
        return CODE_BAD_INPUT, 0, 0.0, np.inf, np.inf, np.inf
    has_E = math.isfinite(E)
    epi = epigraph_entries(esg, fixed, has_E, n, m)
    ucode = c_view(state_i[: T * m], (T, m))
    gsign = c_view(state_f[: T * m], (T, m))
    xact = state_i[T * m : T * m + nc] != 0
    slots, (ufix, zx, zu) = _cache_views(cache, T, n, m)
    bu, bg, bzul, bzuu, bx, blam, bzxl, bzxu = _buffer_views(buf, T, n, m)
    work = (bu, bx, blam, bzul, bzuu, bzxl, bzxu, bg, ufix, zx, zu, np.empty((T, m), np.bool_))
    # stationarity tolerance inf: the full KKT test below decides acceptance
    res = active_set_rounds_on(A, B, Q2, R2, c, x0, ulo, uhi, E, has_E, kind, idx, sgn, h, epi,
                               ucode, gsign, xact, state_f[T * m] != 0.0, state_f[T * m + 1],
                               state_f[T * m + 2], max_rounds, np.inf, slots, work,
                               True, n, m)  # fmt: skip
    ok, u, _x, lam, zul, zuu, zxl, zxu, nuE, g, rounds, e_act = res
    state_f[T * m] = 1.0 if e_act else 0.0
    rows = 0
    for j in range(nc):
        state_i[T * m + j] = 1 if xact[j] else 0
        rows += 1 if xact[j] else 0
    if not ok:
        return CODE_FAILED, rounds, nuE, np.inf, np.inf, np.inf
    if rows > 0:  # the last round ran on new arrays (`polish_solve`): copy its point
        for dst, src in ((bu, u), (bg, g), (bzul, zul), (bzuu, zuu)):
            c_copy(dst, src)
        for dst, src in ((blam, lam), (bzxl, zxl), (bzxu, zxu)):
            c_copy(dst, src)
    kkt, obj, viol = certificate(A, B, Q2, R2, c, x0, ulo, uhi, xlo, xhi, E, bu, blam, bzul, bzuu,
                                 bzxl, bzxu, nuE, bg, bx, n, m)  # fmt: skip
    code = CODE_OPTIMAL if kkt <= KKT_OPTIMAL else CODE_INACCURATE
    return code, rounds, nuE, kkt, obj, viol

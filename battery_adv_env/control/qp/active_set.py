"""Primal-dual active-set rounds of the MPC solver, and the warm start they give.

An active set is four things: ``ucode`` ``(T, m)`` (0 free, 1 at ``u_lo``, 2 at
``u_hi``, 3 held at zero by a binding energy budget, 4 fixed because
``u_lo == u_hi``), ``gsign`` ``(T, m)`` (the sign of each free entry in the
energy row), ``xact`` (which flat state rows hold with equality) and whether the
energy row binds. `active_set_rounds` solves the equality-constrained QP on it
exactly (`battery_adv_env.control.qp.polish.polish_solve`) and corrects it: a
free entry that leaves the box (or changes sign in a binding energy row) gets
fixed, a fixed entry with a wrong-signed multiplier is freed, and the same for
state rows and the energy row, until nothing changes.

The interior point method reads its first guess off the iterate
(`polish_from_iterate`). `battery_adv_env.control.qp.warm` starts instead from
the active set of a previous solution: the controller re-plans
on nearby problems, whose active set rarely differs in more than a few entries.
Either way a point is returned only if the kernel's KKT test accepts it, so a
warm plan is the same unique optimum as a cold one.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from battery_adv_env.control.qp.factor_cache import (
    claim_slot,
    empty_slots,
    find_slot,
    slot_views,
    store_key,
)
from battery_adv_env.control.qp.kkt import input_stationarity
from battery_adv_env.control.qp.polish import polish_on, polish_solve, polish_workspace
from battery_adv_env.control.qp.status import KIND_U, KIND_X
from battery_adv_env.control.qp.views import c_flat

__all__ = ["active_set_rounds", "active_set_rounds_on", "polish_from_iterate"]


@njit(cache=True, error_model="numpy", inline="always")
def _state_rows(kind, idx, sgn, h, xact):
    """The state rows that hold with equality: flat indices, signs and right-hand sides."""
    nrows = 0
    for j in range(kind.shape[0]):
        if xact[j]:
            nrows += 1
    row_idx = np.empty(nrows, dtype=np.int64)
    row_sgn = np.empty(nrows)
    row_h = np.empty(nrows)
    r = 0
    for j in range(kind.shape[0]):
        if xact[j]:
            row_idx[r] = idx[j]
            row_sgn[r] = sgn[j]
            row_h[r] = sgn[j] * h[j]
            r += 1
    return row_idx, row_sgn, row_h


@njit(cache=True, error_model="numpy", inline="always")
def _update_inputs(
    B, R2, ulo, uhi, ucode, gsign, e_act, pu, plam, zul, zuu, nuE, tol_p, tol_d, n, m
):
    """Correct the input codes; return ``(changed, ||u||_1)``."""
    T = pu.shape[0]
    changed = False
    l1 = 0.0
    for t in range(T):
        for i in range(m):
            ui = pu[t, i]
            l1 += abs(ui)
            cd = ucode[t, i]
            if cd == 0:
                if ui < ulo[t, i] - tol_p:
                    ucode[t, i] = 1
                    changed = True
                elif ui > uhi[t, i] + tol_p:
                    ucode[t, i] = 2
                    changed = True
                elif e_act and gsign[t, i] * ui < -tol_p:
                    ucode[t, i] = 3
                    changed = True
            elif cd == 1 and zul[t, i] < -tol_d:
                ucode[t, i] = 0
                gsign[t, i] = -1.0 if ulo[t, i] < 0.0 else 1.0
                changed = True
            elif cd == 2 and zuu[t, i] < -tol_d:
                ucode[t, i] = 0
                gsign[t, i] = 1.0 if uhi[t, i] > 0.0 else -1.0
                changed = True
            elif cd == 3:
                rho = 0.0
                for j in range(m):
                    rho += R2[i, j] * pu[t, j]
                for j in range(n):
                    rho += B[j, i] * plam[t + 1, j]
                # the zero entry wants to move where -rho points once |rho| > nu_E
                if abs(rho) > nuE + tol_d:
                    ucode[t, i] = 0
                    gsign[t, i] = 1.0 if rho < 0.0 else -1.0
                    changed = True
    return changed, l1


@njit(cache=True, error_model="numpy", inline="always")
def _update_energy(E, epi, ucode, gsign, e_act, pu, l1, nuE, tol_p, tol_d, inputs_changed, n, m):
    """Switch the energy row on or off; return ``(e_act, changed, hopeless)``.

    A binding row exceeded in ``||u||_1`` means free entries crossed zero; if the
    input codes changed (such entries are fixed now) the next round decides,
    else the guess is wrong.
    """
    T = pu.shape[0]
    if e_act and l1 > E + tol_p:
        return e_act, False, not inputs_changed
    if not e_act and l1 > E + tol_p:
        for t in range(T):
            for i in range(m):
                if ucode[t, i] == 0 and epi[t, i]:
                    gsign[t, i] = 1.0 if pu[t, i] >= 0.0 else -1.0
        return True, True, False
    if e_act and nuE < -tol_d:
        for t in range(T):
            for i in range(m):
                if ucode[t, i] == 3:
                    ucode[t, i] = 0
        return False, True, False
    return e_act, False, False


@njit(cache=True, error_model="numpy", inline="always")
def _update_states(kind, idx, sgn, h, xact, px, zxl, zxu, tol_p, tol_d):
    """Correct the state rows; return whether one changed."""
    pxf = c_flat(px)
    zxlf = c_flat(zxl)
    zxuf = c_flat(zxu)
    changed = False
    for j in range(kind.shape[0]):
        if kind[j] != KIND_X:
            continue
        if xact[j]:
            mult = zxuf[idx[j]] if sgn[j] > 0 else zxlf[idx[j]]
            if mult < -tol_d:
                xact[j] = False
                changed = True
        elif sgn[j] * pxf[idx[j]] - h[j] > tol_p:
            xact[j] = True
            changed = True
    return changed


@njit(cache=True, error_model="numpy")
def active_set_rounds(A, B, Q2, R2, c, x0, ulo, uhi, E, has_E, kind, idx, sgn, h, epi,
                      ucode, gsign, xact, e_act, tol_p, tol_d, max_rounds,
                      stat_tol, n, m):  # fmt: skip
    """Solve on the active set and correct it, at most ``max_rounds`` times.

    ``tol_p`` and ``tol_d`` are the tolerances of the primal and dual sign tests.
    ``ucode``, ``gsign`` and ``xact`` are updated in place. Returns ``(ok, u, x,
    lam, zul, zuu, zxl, zxu, nuE, g, rounds, e_act)``; ``ok`` tells whether a
    primal-dual feasible point was reached (its input stationarity within
    ``stat_tol``).
    """
    _fac, _coup, work = polish_workspace(0, n, m, 0)
    return active_set_rounds_on(A, B, Q2, R2, c, x0, ulo, uhi, E, has_E, kind, idx, sgn, h, epi,
                                ucode, gsign, xact, e_act, tol_p, tol_d, max_rounds, stat_tol,
                                empty_slots(n, m), work, False, n, m)  # fmt: skip


@njit(cache=True, error_model="numpy", inline="always")
def _polish_cached(A, B, Q2, R2, c, x0, ulo, uhi, E, ucode, gsign, e_act, rows, slots, work, n, m):
    """`polish_on` on the kept factorisation of this active set, or on a new one it keeps."""
    keys, facK, coupK = slots
    s = find_slot(keys, ucode, gsign, e_act)
    factored = s >= 0
    if not factored:
        s = claim_slot(keys)
    fac, coup = slot_views(facK, coupK, s)
    row_idx, row_sgn, row_h = rows
    res = polish_on(A, B, Q2, R2, c, x0, ulo, uhi, E, ucode, gsign, e_act, row_idx, row_sgn,
                    row_h, fac, coup, work, factored, n, m)  # fmt: skip
    if res[0] and not factored:
        store_key(keys, s, ucode, gsign, e_act)
    return res


@njit(cache=True, error_model="numpy")
def active_set_rounds_on(A, B, Q2, R2, c, x0, ulo, uhi, E, has_E, kind, idx, sgn, h, epi,
                         ucode, gsign, xact, e_act, tol_p, tol_d, max_rounds, stat_tol,
                         slots, work, use_cache, n, m):  # fmt: skip
    """`active_set_rounds` that keeps factorisations across calls.

    With ``use_cache``, rounds without active state rows solve on the
    factorisation of their active set kept in ``slots`` (of
    `battery_adv_env.control.qp.factor_cache.cache_slots`), factoring it there
    when it is new, and write their point into ``work`` (of
    `battery_adv_env.control.qp.polish.polish_workspace`).
    """
    has_x = False  # without state rows the rows' passes are skipped
    for j in range(kind.shape[0]):
        if kind[j] == KIND_X:
            has_x = True
            break
    rows = _state_rows(kind, idx, sgn, h, xact)
    for rnd in range(max_rounds):
        if has_x and rnd > 0:
            rows = _state_rows(kind, idx, sgn, h, xact)
        if use_cache and rows[0].shape[0] == 0:
            res = _polish_cached(A, B, Q2, R2, c, x0, ulo, uhi, E, ucode, gsign, e_act, rows,
                                 slots, work, n, m)  # fmt: skip
        else:
            row_idx, row_sgn, row_h = rows
            res = polish_solve(
                A, B, Q2, R2, c, x0, ulo, uhi, E, ucode, gsign, e_act, row_idx, row_sgn, row_h, n, m
            )
        ok, pu, px, plam, zul, zuu, zxl, zxu, nuE, g = res
        if not ok:
            return (False, pu, px, plam, zul, zuu, zxl, zxu, nuE, g, rnd + 1, e_act)
        changed, l1 = _update_inputs(
            B, R2, ulo, uhi, ucode, gsign, e_act, pu, plam, zul, zuu, nuE, tol_p, tol_d, n, m
        )
        if has_E:
            e_act, switched, hopeless = _update_energy(
                E, epi, ucode, gsign, e_act, pu, l1, nuE, tol_p, tol_d, changed, n, m
            )
            if hopeless:
                return (False, pu, px, plam, zul, zuu, zxl, zxu, nuE, g, rnd + 1, e_act)
            changed = changed or switched
        if has_x and _update_states(kind, idx, sgn, h, xact, px, zxl, zxu, tol_p, tol_d):
            changed = True
        if not changed:  # a caller passing stat_tol = inf runs the full KKT test itself
            ok = stat_tol == np.inf
            if not ok:
                ok = input_stationarity(B, R2, pu, plam, zul, zuu, nuE, g, n, m) <= stat_tol
            return (ok, pu, px, plam, zul, zuu, zxl, zxu, nuE, g, rnd + 1, e_act)
    return (False, pu, px, plam, zul, zuu, zxl, zxu, nuE, g, max_rounds, e_act)


@njit(cache=True, error_model="numpy")
def polish_from_iterate(A, B, Q2, R2, c, x0, ulo, uhi, E, has_E, kind, idx, sgn, h,
                        esg, epi, fixed, u, s, z, sE, zE, gs, xs, max_rounds, n, m):  # fmt: skip
    """Guess the active set from an interior point iterate, then run `active_set_rounds`.

    A row is taken as active where ``z_j / s_j`` is large against the scales
    ``gs / xs``. Returns the result of `active_set_rounds`.
    """
    T = u.shape[0]
    nc = kind.shape[0]
    ucode = np.zeros((T, m), dtype=np.int64)
    gsign = np.zeros((T, m))
    pos = np.zeros((T, m), dtype=np.bool_)
    neg = np.zeros((T, m), dtype=np.bool_)
    xact = np.zeros(nc, dtype=np.bool_)
    for j in range(nc):
        if not z[j] * xs > s[j] * gs:
            continue
        t = idx[j] // m
        i = idx[j] % m
        if kind[j] == KIND_U:
            ucode[t, i] = 2 if sgn[j] > 0 else 1
        elif kind[j] == KIND_X:
            xact[j] = True
        elif sgn[j] > 0:
            pos[t, i] = True
        else:
            neg[t, i] = True
    e_act = has_E and zE * xs > sE * gs
    for t in range(T):
        for i in range(m):
            if fixed[t, i]:
                ucode[t, i] = 4
            elif epi[t, i]:
                if e_act and ucode[t, i] == 0 and pos[t, i] and neg[t, i]:
                    ucode[t, i] = 3
                elif pos[t, i] and not neg[t, i]:
                    gsign[t, i] = 1.0
                elif neg[t, i] and not pos[t, i]:
                    gsign[t, i] = -1.0
                else:
                    gsign[t, i] = 1.0 if u[t, i] >= 0.0 else -1.0
            else:
                gsign[t, i] = esg[t, i]
    return active_set_rounds(A, B, Q2, R2, c, x0, ulo, uhi, E, has_E, kind, idx, sgn, h, epi,
                             ucode, gsign, xact, e_act, 1e-9 * xs, 1e-9 * gs, max_rounds,
                             1e-9 * gs, n, m)  # fmt: skip

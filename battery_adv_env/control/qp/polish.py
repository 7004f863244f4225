"""Polish step of the MPC solver: the equality-constrained QP on an active set, solved exactly.

Inputs at a bound or at zero are fixed; active state rows and the energy row are
coupling equalities handled through a Schur complement of Riccati solves.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from battery_adv_env.control.qp.dense import ldl, ldl_solve
from battery_adv_env.control.qp.riccati import riccati_factor, riccati_solve
from battery_adv_env.control.qp.views import c_fill, c_flat

__all__ = ["polish_on", "polish_solve", "polish_workspace"]


@njit(cache=True, error_model="numpy", inline="always")
def _fixed_values(ucode, ulo, uhi, ufix, fixed, n, m):
    """Write which inputs are fixed into ``fixed`` and their values into ``ufix`` (0 where free)."""
    T = ucode.shape[0]
    for t in range(T):
        for i in range(m):
            cd = ucode[t, i]
            fixed[t, i] = cd != 0
            if cd == 1 or cd == 4:
                ufix[t, i] = ulo[t, i]
            elif cd == 2:
                ufix[t, i] = uhi[t, i]
            else:
                ufix[t, i] = 0.0


@njit(cache=True, error_model="numpy")
def _coupling_solves(A, B, R2, wu, fixed, fac, gsign, has_row_E, row_idx, coup, n, m):
    """Fill ``coup = (U_j, X_j, L_j)``: the LQ's response to a unit multiplier on each row."""
    P, Huu, Lc, Kg, Acl, pv, kv = fac
    Uj, Xj, Lj = coup
    T = wu.shape[0]
    off = 1 if has_row_E else 0
    zero_e = np.zeros((T, n))
    zero_x = np.zeros(n)
    zero_u = np.zeros((T, m))
    qx = np.zeros((T + 1, n))
    qu = np.zeros((T, m))
    qxf = c_flat(qx)
    for r in range(row_idx.shape[0] + off):
        if r < off:
            for t in range(T):
                for i in range(m):
                    qu[t, i] = 0.0 if fixed[t, i] else gsign[t, i]
        else:
            c_fill(qu, 0.0)
            qxf[row_idx[r - off]] = 1.0
        riccati_solve(
            B, R2, wu, fixed, zero_u, P, Huu, Lc, Kg, Acl, qx, qu, zero_e, zero_x, pv, kv,
            Xj[r], Uj[r], Lj[r], n, m,
        )  # fmt: skip
        if r >= off:
            qxf[row_idx[r - off]] = 0.0


@njit(cache=True, error_model="numpy", inline="always")
def _coupling_multipliers(u, x, fixed, gsign, has_row_E, dE, row_idx, row_h, Uj, Xj, n, m):
    """Solve the Schur complement ``Sc nu = rhs`` of the coupling rows; ``(ok, nu)``."""
    T = u.shape[0]
    off = 1 if has_row_E else 0
    nrow = row_idx.shape[0] + off
    Sc = np.empty((nrow, nrow))  # Sc[i, j] = D_i v_j (negative definite), rhs = d - D v0
    rhs = np.empty(nrow)
    xf = c_flat(x)
    for r in range(nrow):
        if has_row_E and r == 0:  # one pass for the right-hand side and the whole row
            acc = 0.0
            for q in range(nrow):
                Sc[0, q] = 0.0
            for t in range(T):
                for i in range(m):
                    w = 0.0 if fixed[t, i] else gsign[t, i]
                    acc += w * u[t, i]
                    for q in range(nrow):
                        Sc[0, q] -= w * Uj[q, t, i]
            rhs[r] = acc - dE
        else:
            ri = row_idx[r - off]
            rhs[r] = xf[ri] - row_h[r - off]
            for q in range(nrow):
                Sc[r, q] = -c_flat(Xj[q])[ri]
    for r in range(nrow):  # symmetrise (exact symmetry holds in exact arithmetic)
        for q in range(r):
            avg = 0.5 * (Sc[r, q] + Sc[q, r])
            Sc[r, q] = avg
            Sc[q, r] = avg
    if not ldl(Sc, nrow):
        return False, rhs
    ldl_solve(Sc, rhs, nrow)
    return True, rhs


@njit(cache=True, error_model="numpy", inline="always")
def _box_multipliers(
    B, R2, ulo, uhi, ucode, gsign, ufix, has_row_E, u, lam, nuE, zul, zuu, g, n, m
):
    """Box multipliers and the energy subgradient of the fixed entries, from input stationarity."""
    T = u.shape[0]
    for t in range(T):
        for i in range(m):
            rho = 0.0
            for j in range(m):
                rho += R2[i, j] * u[t, j]
            for j in range(n):
                rho += B[j, i] * lam[t + 1, j]
            cd = ucode[t, i]
            if cd == 0:
                g[t, i] = gsign[t, i] if has_row_E else (1.0 if u[t, i] >= 0.0 else -1.0)
                continue
            v = ufix[t, i]
            if v != 0.0:
                gi = 1.0 if v > 0.0 else -1.0
            else:
                gi = 0.0
                if nuE > 0.0:
                    gi = min(1.0, max(-1.0, -rho / nuE))
            rem = rho + nuE * gi
            g[t, i] = gi
            if cd == 1 or (cd == 4 and rem >= 0.0):
                zul[t, i] = rem
            elif cd == 2 or cd == 4:
                zuu[t, i] = -rem
            elif cd == 3 and rem != 0.0:
                # a zero entry strictly inside the box carries no box multiplier; the
                # remainder (nonzero only for a wrong active set) is left to the KKT check
                if rem > 0.0 and ulo[t, i] == 0.0:
                    zul[t, i] = rem
                elif rem < 0.0 and uhi[t, i] == 0.0:
                    zuu[t, i] = -rem


@njit(cache=True, error_model="numpy")
def polish_workspace(T, n, m, nrow):
    """Arrays for `polish_on`: ``(fac, coup, work)``.

    ``fac = (P, Huu, Lc, Kg, Acl, pv, kv)`` is the factor, ``coup = (U, X, L)``
    the responses to ``nrow`` coupling rows, and ``work = (u, x, lam, zul, zuu,
    zxl, zxu, g, ufix, zx, zu, fixed)`` the outputs (overwritten by every call), the
    fixed values, two zero arrays of shapes ``(T + 1, n)`` and ``(T, m)`` that
    `polish_on` reads as zero weights and zero linear terms (they must stay zero)
    and the mask of fixed inputs.
    """
    fac = (np.empty((T + 1, n, n)), np.empty((T, m, m)), np.empty((T, m, m)),
           np.empty((T, m, n)), np.empty((T, n, n)), np.empty((T + 1, n)),
           np.empty((T, m)))  # fmt: skip
    coup = (np.empty((nrow, T, m)), np.empty((nrow, T + 1, n)), np.zeros((nrow, T + 1, n)))
    work = (np.empty((T, m)), np.empty((T + 1, n)), np.empty((T + 1, n)), np.empty((T, m)),
            np.empty((T, m)), np.empty((T + 1, n)), np.empty((T + 1, n)), np.empty((T, m)),
            np.empty((T, m)), np.zeros((T + 1, n)), np.zeros((T, m)),
            np.empty((T, m), dtype=np.bool_))  # fmt: skip
    return fac, coup, work


@njit(cache=True, error_model="numpy")
def polish_solve(
    A, B, Q2, R2, c, x0, ulo, uhi, E, ucode, gsign, energy_row, row_idx, row_sgn, row_h, n, m
):
    """Solve the QP with inputs fixed by ``ucode`` and the given coupling equalities.

    ``ucode`` ``(T, m)``: 0 free, 1 at ``ulo``, 2 at ``uhi``, 3 fixed at zero,
    4 fixed (``ulo == uhi``). ``gsign`` ``(T, m)``: sign of each free entry in the
    energy row (used if ``energy_row``). State rows: ``x.flat[row_idx] == row_h``
    (flat index into the ``(T+1, n)`` states); ``row_sgn`` tells a lower (-1) from an
    upper (+1) bound.

    Returns ``(ok, u, x, lam, zul, zuu, zxl, zxu, nuE, g)`` in new arrays; ``ok``
    is False if a factorisation failed (degenerate active set).
    """
    T = ulo.shape[0]
    nrow = row_idx.shape[0] + (1 if energy_row else 0)
    fac, coup, work = polish_workspace(T, A.shape[0], m, nrow)
    return polish_on(A, B, Q2, R2, c, x0, ulo, uhi, E, ucode, gsign, energy_row, row_idx,
                     row_sgn, row_h, fac, coup, work, False, n, m)  # fmt: skip


@njit(cache=True, error_model="numpy", inline="always")
def _energy_rhs(E, energy_row, fixed, ufix, n, m):
    """``(has_row_E, dE)``: whether the energy row has a free entry, and its right-hand side."""
    T = fixed.shape[0]
    has_row_E = False
    dE = E
    if energy_row:
        for t in range(T):
            for i in range(m):
                if fixed[t, i]:
                    dE -= abs(ufix[t, i])
                else:
                    has_row_E = True
    return has_row_E, dE


@njit(cache=True, error_model="numpy")
def polish_on(A, B, Q2, R2, c, x0, ulo, uhi, E, ucode, gsign, energy_row, row_idx, row_sgn,
              row_h, fac, coup, work, factored, n, m):  # fmt: skip
    """`polish_solve` on the workspace of `polish_workspace` (the outputs are its arrays).

    With ``factored`` the workspace already holds the factor and the responses of
    this active set (the same ``ucode``, ``gsign`` and rows), so only the
    right-hand side is solved; otherwise both are computed into it.
    """
    u, x, lam, zul, zuu, zxl, zxu, g, ufix, zx, zu, fixed = work
    _fixed_values(ucode, ulo, uhi, ufix, fixed, n, m)
    P, Huu, Lc, Kg, Acl, pv, kv = fac
    for a in (zul, zuu, zxl, zxu):
        c_fill(a, 0.0)
    for i in range(lam.shape[1]):
        lam[0, i] = 0.0  # row 0 unused (the solve fills rows 1 .. T)
    nuE = 0.0
    if not factored and not riccati_factor(A, B, Q2, R2, zx, zu, fixed, P, Huu, Lc, Kg, Acl, n, m):
        return (False, u, x, lam, zul, zuu, zxl, zxu, nuE, g)
    riccati_solve(B, R2, zu, fixed, ufix, P, Huu, Lc, Kg, Acl, zx, zu, c, x0, pv, kv, x, u,
                  lam, n, m)  # fmt: skip
    has_row_E, dE = _energy_rhs(E, energy_row, fixed, ufix, n, m)
    if row_idx.shape[0] + (1 if has_row_E else 0) > 0:
        if not factored:
            _coupling_solves(A, B, R2, zu, fixed, fac, gsign, has_row_E, row_idx, coup, n, m)
        Uj, Xj, Lj = coup
        ok, nus = _coupling_multipliers(
            u, x, fixed, gsign, has_row_E, dE, row_idx, row_h, Uj, Xj, n, m
        )
        if not ok:
            return (False, u, x, lam, zul, zuu, zxl, zxu, nuE, g)
        off = 1 if has_row_E else 0
        _add_responses(nus, Uj, Xj, Lj, u, x, lam)
        for r in range(nus.shape[0]):
            if r < off:
                nuE = nus[r]
            elif row_sgn[r - off] > 0:
                c_flat(zxu)[row_idx[r - off]] = nus[r]
            else:
                c_flat(zxl)[row_idx[r - off]] = -nus[r]
    _box_multipliers(B, R2, ulo, uhi, ucode, gsign, ufix, has_row_E, u, lam, nuE, zul, zuu, g, n, m)
    return (True, u, x, lam, zul, zuu, zxl, zxu, nuE, g)


@njit(cache=True, error_model="numpy", inline="always")
def _add_responses(nus, Uj, Xj, Lj, u, x, lam):
    """``u += sum_r nu_r U_r`` and the same for ``x`` and ``lam``, in place."""
    uf, xf, lf = c_flat(u), c_flat(x), c_flat(lam)
    for r in range(nus.shape[0]):
        nu = nus[r]
        Uf, Xf, Lf = c_flat(Uj[r]), c_flat(Xj[r]), c_flat(Lj[r])
        for k in range(uf.shape[0]):
            uf[k] += nu * Uf[k]
        for k in range(xf.shape[0]):
            xf[k] += nu * Xf[k]
            lf[k] += nu * Lf[k]

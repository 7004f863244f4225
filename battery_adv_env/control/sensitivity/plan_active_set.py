"""The active set a plan holds: which bounds bind, read off its multipliers.

A bound is active when its multiplier is strictly positive (above `ACTIVE_TOL`
of the problem's gradient scale); weakly active bounds (zero multiplier) count
as inactive. The exact jacobians of `battery_adv_env.control.sensitivity.implicit`
differentiate the KKT system on this set.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from battery_adv_env.control.base import Plan
from battery_adv_env.control.reference import Bounds
from battery_adv_env.system import InputDrivenSystem

__all__ = ["ACTIVE_TOL", "ActiveSet", "identify_active_set"]

#: Multiplier threshold (relative to the gradient scale) for a strongly active bound.
ACTIVE_TOL = 1e-7


class ActiveSet:
    """An active set in the layout of the kernels.

    Attributes:
        ucode: shape ``(T, m)``, 0 free, 1 at the lower bound, 2 at the upper
            bound, 3 fixed at zero (energy budget), 4 fixed (``u_min == u_max``).
        gsign: shape ``(T, m)``, the sign of each free entry in the energy row.
        energy_row: whether the energy budget is an active equality.
        row_idx: flat indices into the ``(T + 1, n)`` states of active state bounds.
    """

    def __init__(self, ucode, gsign, energy_row, row_idx) -> None:
        self.ucode = ucode
        self.gsign = gsign
        self.energy_row = bool(energy_row)
        self.row_idx = row_idx


def identify_active_set(plan: Plan, bounds: Bounds, system: InputDrivenSystem) -> ActiveSet:
    """Read the strongly active set off a plan (see the module docstring).

    A plan without multipliers (the infeasible fallback) fixes the inputs that sit
    on a bound and uses no coupling rows.
    """
    T, m = plan.u.shape
    n = plan.x.shape[1]
    mult = plan.info.get("multipliers")
    E = np.inf if bounds.energy is None else float(bounds.energy)
    if mult is None:
        zu, zx = np.zeros((T, m)), np.zeros((T, n))
        args = (zu, zu, zx, zx, zx, 0.0, zu, False)
    else:
        args = (
            mult["u_lower"], mult["u_upper"], mult["x_lower"], mult["x_upper"], mult["costate"],
            float(mult["energy"]), mult["energy_subgradient"], True,
        )  # fmt: skip
    ucode, gsign, energy_row, rows = _identify(
        plan.u, plan.x, bounds.u_lo, bounds.u_hi, E, system.Q, system.R, *args, ACTIVE_TOL, n, m
    )
    return ActiveSet(ucode, gsign, energy_row, rows)


@njit(cache=True, error_model="numpy")
def _identify(u, x, lo, hi, E, Q, R, zul, zuu, zxl, zxu, lam, nuE, g, has_mult, tol_rel, n, m):
    T = u.shape[0]
    xs = 1.0
    for t in range(T):
        for i in range(m):
            xs = max(xs, abs(u[t, i]))
            if math.isfinite(lo[t, i]):
                xs = max(xs, abs(lo[t, i]))
            if math.isfinite(hi[t, i]):
                xs = max(xs, abs(hi[t, i]))
    for t in range(T + 1):
        for i in range(n):
            xs = max(xs, abs(x[t, i]))
    ucode = np.zeros((T, m), dtype=np.int64)
    gsign = np.empty((T, m))
    for t in range(T):
        for i in range(m):
            gsign[t, i] = 1.0 if u[t, i] >= 0.0 else -1.0
            if math.isfinite(lo[t, i]) and lo[t, i] == hi[t, i]:
                ucode[t, i] = 4
    if not has_mult:
        near = 1e-9 * xs
        for t in range(T):
            for i in range(m):
                if ucode[t, i] == 0 and abs(u[t, i] - lo[t, i]) <= near:
                    ucode[t, i] = 1
                elif ucode[t, i] == 0 and abs(u[t, i] - hi[t, i]) <= near:
                    ucode[t, i] = 2
        return ucode, gsign, False, np.zeros(0, dtype=np.int64)
    gs = max(1.0, abs(nuE))
    for t in range(T):
        for i in range(m):
            acc = 0.0
            for j in range(m):
                acc += 2.0 * R[i, j] * u[t, j]
            gs = max(gs, abs(acc), abs(zul[t, i]), abs(zuu[t, i]))
        for i in range(n):
            acc = 0.0
            for j in range(n):
                acc += 2.0 * Q[i, j] * x[t + 1, j]
            gs = max(gs, abs(acc), abs(lam[t, i]), abs(zxl[t, i]), abs(zxu[t, i]))
    tol = tol_rel * gs
    energy_row = math.isfinite(E) and nuE > tol
    for t in range(T):
        for i in range(m):
            if ucode[t, i] != 0:
                continue
            if zul[t, i] > tol:
                ucode[t, i] = 1
            elif zuu[t, i] > tol:
                ucode[t, i] = 2
            elif energy_row and abs(u[t, i]) <= 1e-9 * xs:
                if abs(g[t, i]) < 1.0 - 1e-9:
                    ucode[t, i] = 3
                else:
                    gsign[t, i] = 1.0 if g[t, i] >= 0.0 else -1.0
    nrow = 0
    for t in range(T):
        for i in range(n):
            if zxl[t, i] > tol or zxu[t, i] > tol:
                nrow += 1
    rows = np.empty(nrow, dtype=np.int64)
    r = 0
    for t in range(T):
        for i in range(n):
            if zxl[t, i] > tol or zxu[t, i] > tol:
                rows[r] = (t + 1) * n + i
                r += 1
    return ucode, gsign, energy_row, rows

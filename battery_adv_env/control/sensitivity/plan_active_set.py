"""The active set a plan holds: which bounds bind, read off its multipliers.

A bound is active when its multiplier is strictly positive (above `ACTIVE_TOL`
of the problem's gradient scale); weakly active bounds (zero multiplier) count
as inactive. The exact jacobians of `battery_adv_env.control.sensitivity.implicit`
differentiate the KKT system on this set.
"""

from __future__ import annotations

import numpy as np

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


def _identify(u, x, lo, hi, E, Q, R, zul, zuu, zxl, zxu, lam, nuE, g, has_mult, tol_rel, n, m):
    """Return the fields of `ActiveSet` (``ucode, gsign, energy_row, row_idx``) of a plan.

    Args:
        u: the plan's inputs, shape ``(T, m)``.
        x: its states, shape ``(T + 1, n)``.
        lo: the input lower bounds, shape ``(T, m)`` (may be ``-inf``).
        hi: the input upper bounds, shape ``(T, m)`` (may be ``+inf``).
        E: the energy budget (``inf`` for none).
        Q: the state cost, shape ``(n, n)``.
        R: the input cost, shape ``(m, m)``.
        zul: the multipliers of the input lower bounds, shape ``(T, m)``.
        zuu: those of the input upper bounds, shape ``(T, m)``.
        zxl: those of the state lower bounds of ``x_1 .. x_T``, shape ``(T, n)``.
        zxu: those of the state upper bounds, shape ``(T, n)``.
        lam: the costates, shape ``(T, n)``.
        nuE: the multiplier of the energy budget.
        g: the subgradient of ``||u_t||_1`` in the energy row, shape ``(T, m)``.
        has_mult: False for a plan without multipliers: the inputs within ``1e-9``
            of the state-and-input scale of a bound are fixed, no coupling rows.
        tol_rel: the threshold of a strongly positive multiplier, relative to the
            gradient scale.
        n: the state dimension.
        m: the input dimension.
    """
    u, x, lo, hi, g, Q, R = (np.asarray(a, dtype=float) for a in (u, x, lo, hi, g, Q, R))
    T = u.shape[0]
    x = x[: T + 1, :n]
    fin_lo, fin_hi = np.isfinite(lo), np.isfinite(hi)
    xs = max(
        1.0,
        float(np.abs(u).max(initial=0.0)),
        float(np.abs(lo[fin_lo]).max(initial=0.0)),
        float(np.abs(hi[fin_hi]).max(initial=0.0)),
        float(np.abs(x).max(initial=0.0)),
    )
    ucode = np.where(fin_lo & (lo == hi), 4, 0).astype(np.int64)
    gsign = np.where(u >= 0.0, 1.0, -1.0)
    free = ucode == 0
    if not has_mult:
        near = 1e-9 * xs
        at_lo = free & (np.abs(u - lo) <= near)
        ucode[at_lo] = 1
        ucode[free & ~at_lo & (np.abs(u - hi) <= near)] = 2
        return ucode, gsign, False, np.zeros(0, dtype=np.int64)
    zul, zuu = np.asarray(zul, dtype=float)[:T], np.asarray(zuu, dtype=float)[:T]
    zxl, zxu = np.asarray(zxl, dtype=float)[:T], np.asarray(zxu, dtype=float)[:T]
    lam = np.asarray(lam, dtype=float)[:T]
    # the gradients 2 R u_t and 2 Q x_{t+1}, summed in the order of the entries
    gu = np.zeros((T, m))
    for j in range(m):
        gu += (2.0 * R[:, j]) * u[:, j, None]
    gx = np.zeros((T, n))
    for j in range(n):
        gx += (2.0 * Q[:, j]) * x[1:, j, None]
    scales = (gu, zul, zuu, gx, lam, zxl, zxu)
    gs = max(1.0, abs(nuE), *(float(np.abs(a).max(initial=0.0)) for a in scales))
    tol = tol_rel * gs
    energy_row = bool(np.isfinite(E) and nuE > tol)
    lower = free & (zul > tol)
    upper = free & ~lower & (zuu > tol)
    ucode[lower] = 1
    ucode[upper] = 2
    if energy_row:
        zero = free & ~lower & ~upper & (np.abs(u) <= 1e-9 * xs)
        ucode[zero & (np.abs(g) < 1.0 - 1e-9)] = 3
        unit = zero & ~(np.abs(g) < 1.0 - 1e-9)
        gsign[unit] = np.where(g[unit] >= 0.0, 1.0, -1.0)
    rows = np.flatnonzero((zxl > tol) | (zxu > tol)).astype(np.int64) + n
    return ucode, gsign, energy_row, rows

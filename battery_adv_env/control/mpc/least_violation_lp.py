"""A second opinion on "infeasible": the least-violation LP on the lifted constraints (HiGHS).

Clarabel's phase 1 (`battery_adv_env.control.reference.ReferenceProblem.least_violation`)
can stop short when the plan that meets the bounds needs inputs far beyond
the data's scale (an open-loop unstable plant and no input box: inputs of
1e5 to 1e6 for bounds of 0.2). Before a plan is called "infeasible",
`lp_least_violation` solves the same phase 1 as a linear program in the
lifted form ``vec(x_1 .. x_T) = Phi vec(u) + f`` with HiGHS; the caller
keeps its plan only if its own rollout confirms a smaller violation.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linprog

from battery_adv_env.control.reference import Bounds
from battery_adv_env.system import InputDrivenSystem

__all__ = ["lp_least_violation"]


def _lifted(system: InputDrivenSystem, x0: np.ndarray, S: np.ndarray):
    """``(Phi, f)`` of ``vec(x_1 .. x_T) = Phi vec(u) + f`` (time-major)."""
    n, m, T = system.n, system.m, S.shape[0]
    Phi = np.zeros((T * n, T * m))
    G = system.B.copy()  # A^j B, filled along the block diagonals
    for j in range(T):
        for t in range(j, T):
            Phi[t * n : (t + 1) * n, (t - j) * m : (t - j + 1) * m] = G
        G = system.A @ G
    f = np.empty((T, n))
    x = np.asarray(x0, dtype=float)
    for t in range(T):
        x = system.A @ x + system.C @ S[t]
        f[t] = x
    return Phi, f.reshape(-1)


def lp_least_violation(
    system: InputDrivenSystem, bounds: Bounds, x0: np.ndarray, S: np.ndarray
) -> np.ndarray | None:
    """Return HiGHS's least-violation plan ``u`` (shape ``(T, m)``), or None if it failed.

    Minimises the total excess over the finite state bounds plus the excess of
    ``sum |u|`` over the energy budget, subject to the input box.

    Example:
        >>> import numpy as np
        >>> system = InputDrivenSystem.paper()
        >>> lo, hi = np.full((3, 1), -1.0), np.full((3, 1), 1.0)
        >>> b = Bounds(lo, hi, np.full((3, 1), -np.inf), np.full((3, 1), 0.5), None)
        >>> u = lp_least_violation(system, b, np.zeros(1), np.full((3, 1), 2.0))
        >>> x = system.rollout(0.0, u, np.full(3, 2.0))
        >>> round(float(np.maximum(x[1:] - 0.5, 0).sum()), 6)  # x_t = t (2 - 1) is the least
        4.5
    """
    T, m = bounds.u_lo.shape
    k = T * m
    Phi, f = _lifted(system, x0, S)
    if not (np.all(np.isfinite(Phi)) and np.all(np.isfinite(f))):
        return None
    hi, lo = bounds.x_hi.reshape(-1), bounds.x_lo.reshape(-1)
    ih, il = np.flatnonzero(np.isfinite(hi)), np.flatnonzero(np.isfinite(lo))
    has_e = bounds.energy is not None
    nv = ih.size + il.size + (1 if has_e else 0)
    na = k if has_e else 0  # |u| epigraph variables
    cols = k + na + nv
    rows, rhs = [], []
    eye = np.eye(nv)
    for j, (idx, sign) in enumerate(((ih, 1.0), (il, -1.0))):
        if idx.size:
            off = 0 if j == 0 else ih.size
            block = np.zeros((idx.size, cols))
            block[:, :k] = sign * Phi[idx]
            block[:, k + na :] = -eye[off : off + idx.size]
            rows.append(block)
            rhs.append(sign * (hi[ih] - f[ih]) if j == 0 else -(lo[il] - f[il]))
    if has_e:
        for sign in (1.0, -1.0):  # +-u - a <= 0
            block = np.zeros((k, cols))
            block[:, :k] = sign * np.eye(k)
            block[:, k : k + k] = -np.eye(k)
            rows.append(block)
            rhs.append(np.zeros(k))
        last = np.zeros((1, cols))
        last[0, k : 2 * k] = 1.0
        last[0, -1] = -1.0
        rows.append(last)
        rhs.append(np.array([bounds.energy]))
    if not rows:
        return None
    c = np.r_[np.zeros(k + na), np.ones(nv)]
    pairs = zip(bounds.u_lo.ravel(), bounds.u_hi.ravel(), strict=True)
    box: list[tuple[float | None, float | None]] = [
        (None if a == -np.inf else float(a), None if b == np.inf else float(b)) for a, b in pairs
    ]
    res = linprog(
        c,
        A_ub=np.vstack(rows),
        b_ub=np.concatenate(rhs),
        bounds=box + [(0, None)] * (na + nv),
        method="highs",
    )
    if res.status != 0 or res.x is None:
        return None
    return res.x[:k].reshape(T, m)

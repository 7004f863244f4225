"""The robust MPC's problem data: its tightened state bounds and `RobustData`.

Both depend on the controller alone, not on ``(x0, S_hat)``: a
`RobustMPCController` (`battery_adv_env.defenses.robust.controller`) builds them once.
`RobustData` is also importable from `battery_adv_env.defenses.robust._jacobian`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["RobustData", "robust_data", "tightened_bounds"]


@dataclass(frozen=True)
class RobustData:
    """Problem data that does not depend on ``(x0, S_hat)`` (one per controller).

    Arrays: ``K`` ``(N, N)``, ``L`` ``(N, P)``, ``h`` ``(P,)``, ``V`` ``(P, P)``,
    ``LV = L V``; ``lo``/``hi`` ``(N,)`` input bounds; ``Mh``/``Ml`` the rows of
    ``M`` with a finite (tightened) upper / lower state bound, ``rh``/``rl``
    their indices into ``x_{1..T}`` stacked and ``bh``/``bl`` the bounds;
    ``sigma`` ``(N,)`` the known sign of each input (0 where free), ``free``
    the indices of the free ones, ``E`` the budget (``inf``: none).
    """

    delta: float
    K: np.ndarray
    L: np.ndarray
    h: np.ndarray
    V: np.ndarray
    LV: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    Mh: np.ndarray
    Ml: np.ndarray
    rh: np.ndarray
    rl: np.ndarray
    bh: np.ndarray
    bl: np.ndarray
    sigma: np.ndarray
    free: np.ndarray
    E: float


def tightened_bounds(
    x_lo: np.ndarray, x_hi: np.ndarray, tightening: np.ndarray
) -> tuple[np.ndarray, np.ndarray, bool]:
    """Return the state bounds moved inwards by ``tightening`` and whether any crossed.

    Where a tightened lower bound exceeds its upper one, both are their midpoint.
    """
    lo = x_lo + tightening
    hi = x_hi - tightening
    with np.errstate(invalid="ignore"):
        mid = 0.5 * (lo + hi)
    crossed = lo > hi
    return np.where(crossed, mid, lo), np.where(crossed, mid, hi), bool(crossed.any())


def robust_data(
    delta: float, lifted: Any, b: Any, x_lo: np.ndarray, x_hi: np.ndarray
) -> RobustData:
    """Return the `RobustData` of a controller.

    Args:
        delta: the radius (> 0).
        lifted: the `LiftedSystem` of the horizon.
        b: the controller's bounds (``u_lo``, ``u_hi`` of shape ``(T, m)``, ``energy``).
        x_lo: the tightened lower state bounds, shape ``(T, n)`` (see `tightened_bounds`).
        x_hi: the tightened upper state bounds, shape ``(T, n)``.
    """
    H = lifted.N.T @ lifted.Qbar @ lifted.N
    h, V = np.linalg.eigh(0.5 * (H + H.T))
    h = np.maximum(h, 0.0)
    lo, hi = b.u_lo.reshape(-1), b.u_hi.reshape(-1)
    xl, xh = x_lo.reshape(-1), x_hi.reshape(-1)
    rh, rl = np.flatnonzero(np.isfinite(xh)), np.flatnonzero(np.isfinite(xl))
    sigma = np.where(lo >= 0.0, 1.0, np.where(hi <= 0.0, -1.0, 0.0))
    E = np.inf if b.energy is None else float(b.energy)
    if not np.isfinite(E):
        sigma = np.zeros_like(sigma)
    return RobustData(
        delta, np.asarray(lifted.K), np.asarray(lifted.L), h, V, lifted.L @ V,
        lo, hi, lifted.M[rh], lifted.M[rl], rh, rl, xh[rh], xl[rl], sigma,
        np.flatnonzero(sigma == 0.0), E,
    )  # fmt: skip

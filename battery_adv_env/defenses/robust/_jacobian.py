"""Exact ``d u* / d S_hat`` of the robust MPC by implicit differentiation on the active set.

At the optimum ``(u, lam)`` of ``F(u, lam; S)`` (see `battery_adv_env.defenses.robust.controller`)
with the active rows ``A u + B S = c`` (fixed inputs removed), the KKT conditions
``grad_u F + A' mu = 0``, ``dF/dlam = 0``, ``A u + B S = c`` differentiate to::

    [F_uu   F_ul  A'] [du  ]     [F_uS]
    [F_lu   F_ll  0 ] [dlam] = - [F_lS] dS
    [A      0     0 ] [dmu ]     [B   ]

with ``F_uS = 2 L + 2 L W H`` and ``F_lS = -2 (W^2 g)' H`` (``W = (lam I - H)^-1``).
"""

from __future__ import annotations

import numpy as np

from battery_adv_env.defenses.robust._data import RobustData

__all__ = ["RobustActiveSet", "f_derivatives", "is_optimal", "polish", "robust_jacobian"]


def f_derivatives(data: RobustData, k: np.ndarray, gh0: np.ndarray, u: np.ndarray, lam: float):
    """Return ``(F - const, grad_u, dF/dlam, Hess_uu, Hess_ulam, d2F/dlam2, w, gh)``.

    ``k`` is ``k(x0, S_hat)``, ``gh0 = V' g(0)``; ``w = 1 / (lam - h)`` and
    ``gh = V' g(u)``.
    """
    d2 = data.delta**2
    gh = gh0 + data.LV.T @ u
    w = 1.0 / (lam - data.h)
    wg = w * gh
    Ku = data.K @ u
    val = u @ Ku + 2.0 * k @ u + lam * d2 + gh @ wg
    grad = 2.0 * (Ku + k + data.LV @ wg)
    dlam = d2 - wg @ wg
    LVw = data.LV * w
    huu = 2.0 * (data.K + LVw @ data.LV.T)
    hul = -2.0 * (data.LV @ (w * wg))
    hll = 2.0 * float(wg @ (w * wg))
    return val, grad, dlam, huu, hul, hll, w, gh


class _Consts:
    """Arrays derived once from a `RobustData` (masks, full-length state bounds)."""

    __slots__ = ("hi_fin", "hmax", "lo_fin", "n_states", "top", "xh", "xh_fin", "xl", "xl_fin")

    def __init__(self, data: RobustData, n_states: int) -> None:
        self.n_states = n_states
        self.hi_fin, self.lo_fin = np.isfinite(data.hi), np.isfinite(data.lo)
        self.xh = np.full(n_states, np.inf)
        self.xh[data.rh] = data.bh
        self.xl = np.full(n_states, -np.inf)
        self.xl[data.rl] = data.bl
        self.xh_fin, self.xl_fin = np.isfinite(self.xh), np.isfinite(self.xl)
        self.hmax = float(data.h[-1])
        self.top = data.h >= self.hmax - 1e-9 * max(1.0, self.hmax)


def _consts(data: RobustData, n_states: int) -> _Consts:
    """Return ``data``'s `_Consts` (computed on first use and kept on ``data``)."""
    cst = data.__dict__.get("_consts")
    if cst is None or cst.n_states != n_states:
        cst = _Consts(data, n_states)
        object.__setattr__(data, "_consts", cst)  # a cache: not a field of the frozen data
    return cst


def _active(data: RobustData, u, mult, free_state: np.ndarray, M: np.ndarray):
    """Return ``(box-fixed mask, zeros mask, energy sign row or None, upper rows, lower rows)``.

    The zeros are the free-sign inputs at 0 under an active energy budget (not at a bound).
    """
    cst = _consts(data, free_state.size)
    scale = 1.0 + float(np.abs(u).max())
    tol = 1e-9 * scale

    def on(mult_key: str, slack: np.ndarray, finite: np.ndarray) -> np.ndarray:
        if mult is None:
            return finite & (slack <= tol)
        z = np.asarray(mult[mult_key], dtype=float).reshape(-1)
        return finite & (z > 0.0) & (z > slack)

    with np.errstate(invalid="ignore"):
        box = on("u_upper", data.hi - u, cst.hi_fin)
        box |= on("u_lower", u - data.lo, cst.lo_fin)
        if data.rh.size or data.rl.size:
            xs = free_state + M @ u
            up = np.flatnonzero(on("x_upper", cst.xh - xs, cst.xh_fin))
            low = np.flatnonzero(on("x_lower", xs - cst.xl, cst.xl_fin))
        else:  # no finite state bound: no state row can be active
            up = low = np.zeros(0, dtype=np.intp)
    zero = np.zeros_like(box)
    energy_row = None
    if np.isfinite(data.E):
        slack = data.E - float(np.abs(u).sum())
        zE = 0.0 if mult is None else float(mult["energy"])
        if (mult is None and slack <= tol * u.size) or (zE > 0.0 and zE > slack):
            # zeros to the interior solver's accuracy; polish() verifies the guess
            zero = (data.sigma == 0.0) & (np.abs(u) <= 1e-6 * scale) & ~box
            # the sign pattern of sum |u|: the known signs, the free inputs' signs, 0 at the
            # zeros (their subgradient is checked in is_optimal)
            energy_row = np.where(data.sigma != 0.0, data.sigma, np.where(zero, 0.0, np.sign(u)))
    return box, zero, energy_row, up, low


class RobustActiveSet:
    """An active set of the robust MPC and its equality-constrained KKT system.

    ``fixed``: inputs held at ``value`` (active box entries, zeros under an
    active energy budget); rows ``A u = c`` (active tightened state bounds, the
    energy row with its sign pattern, ``ghat_top = 0`` in the hard case).
    """

    def __init__(self, data: RobustData, plan_u, mult, k, gh0, free_state, lifted, lam) -> None:
        self.data, self.k, self.gh0, self.lifted = data, k, gh0, lifted
        self.free_state = free_state
        u = np.asarray(plan_u, dtype=float).reshape(-1)
        cst = _consts(data, free_state.size)
        box, zero, energy_row, up, low = _active(data, u, mult, free_state, lifted.M)
        fixed = box | zero
        self.fixed = fixed
        at_hi = box & cst.hi_fin & (np.abs(u - data.hi) <= np.abs(u - data.lo))
        at_lo = box & ~at_hi & cst.lo_fin
        self.value = np.where(at_hi, data.hi, np.where(at_lo, data.lo, 0.0))
        self.at_hi, self.at_lo = at_hi, at_lo
        self.R = np.flatnonzero(~fixed)
        hmax = cst.hmax
        self.top = cst.top
        self.hard = bool(lam - hmax <= 1e-7 * max(1.0, hmax))
        rows = np.concatenate([up, low])
        self._rows = rows
        self.up, self.low = up, low
        self.n_up, self.n_low = up.size, low.size
        A = [lifted.M[rows]]
        c = [np.concatenate([cst.xh[up], cst.xl[low]]) - free_state[rows]]
        self.energy = energy_row is not None
        self.energy_row = energy_row
        if self.energy:
            A.append(energy_row[None, :])
            c.append([data.E])
        if self.hard:
            A.append(data.LV[:, self.top].T)
            c.append(-gh0[self.top])
        self.A, self.c = np.vstack(A), np.concatenate(c)
        self._B: np.ndarray | None = None

    @property
    def B(self) -> np.ndarray:
        """The rows' ``d (A u - c) / d S_hat`` (built on first use: only the Jacobian needs it)."""
        if self._B is None:
            data = self.data
            B = [self.lifted.N[self._rows]]
            if self.energy:
                B.append(np.zeros((1, data.h.size)))
            if self.hard:
                B.append(float(data.h[-1]) * data.V[:, self.top].T)
            self._B = np.vstack(B)
        return self._B

    def terms(self, u: np.ndarray, lam: float):
        """Return ``(grad_u, dF/dlam, F_uu, F_ul, F_ll, F_uS, F_lS)`` (lam terms None if hard)."""
        data = self.data
        if not self.hard:
            _, grad, dlam, huu, hul, hll, w, gh = f_derivatives(data, self.k, self.gh0, u, lam)
            FuS = 2.0 * data.L + 2.0 * (data.LV * (w * data.h)) @ data.V.T
            FlS = -2.0 * data.V @ (w * w * gh * data.h)
            return grad, dlam, huu, hul, hll, FuS, FlS
        hmax = float(data.h[-1])
        w = np.zeros_like(data.h)
        w[~self.top] = 1.0 / (hmax - data.h[~self.top])
        gh = self.gh0 + data.LV.T @ u
        grad = 2.0 * (data.K @ u + self.k + data.LV @ (w * gh))
        huu = 2.0 * (data.K + (data.LV * w) @ data.LV.T)
        FuS = 2.0 * data.L + 2.0 * (data.LV * (w * data.h)) @ data.V.T
        return grad, None, huu, None, None, FuS, None

    def matrix(self, huu, hul, hll) -> np.ndarray:
        R, A = self.R, self.A[:, self.R]
        nR, nl, nA = R.size, 0 if hul is None else 1, self.A.shape[0]
        KKT = np.zeros((nR + nl + nA, nR + nl + nA))
        KKT[:nR, :nR] = huu[np.ix_(R, R)]
        if nl:
            KKT[:nR, nR] = hul[R]
            KKT[nR, :nR] = hul[R]
            KKT[nR, nR] = hll
        KKT[:nR, nR + nl :] = A.T
        KKT[nR + nl :, :nR] = A
        return KKT


def _solve(KKT: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    try:
        return np.linalg.solve(KKT, rhs)
    except np.linalg.LinAlgError:
        return np.linalg.lstsq(KKT, rhs, rcond=None)[0]


def polish(act: RobustActiveSet, u0: np.ndarray, lam0: float) -> tuple[np.ndarray, float, bool]:
    """Newton on the equality-constrained KKT system of ``act`` from ``(u0, lam0)``.

    Returns ``(u, lam, ok)``; ``ok`` only if Newton converged and the point
    satisfies every inequality and sign condition of the full problem (so it is
    its exact optimum); otherwise the input is returned unchanged.
    """
    data = act.data
    u = np.where(act.fixed, act.value, np.asarray(u0, dtype=float).reshape(-1))
    lam = float(data.h[-1]) if act.hard else float(lam0)
    R = act.R
    scale = 1.0 + float(np.abs(u).max())
    mu = np.zeros(act.A.shape[0])
    converged = False
    for _ in range(30):
        grad, dlam, huu, hul, hll, _, _ = act.terms(u, lam)
        KKT = act.matrix(huu, hul, hll)
        r = [grad[R]] + ([] if act.hard else [[dlam]]) + [act.A @ u - act.c]
        sol = _solve(KKT, -np.concatenate(r))
        du = sol[: R.size]
        nl = 0 if act.hard else 1
        mu = sol[R.size + nl :]
        if nl:
            dl = float(sol[R.size])
            hmax = float(data.h[-1])
            step = 1.0
            while lam + step * dl <= hmax and step > 1e-8:
                step *= 0.5
            lam += step * dl
            du = step * du
        u[R] += du
        if float(np.max(np.abs(du), initial=0.0)) <= 1e-10 * scale:
            converged = True
            break
    if not converged:
        return np.asarray(u0, dtype=float).reshape(-1), float(lam0), False
    grad = act.terms(u, lam)[0]
    g_full = grad + act.A.T @ mu
    if is_optimal(act, u, g_full, mu):
        return u, lam, True
    return np.asarray(u0, dtype=float).reshape(-1), float(lam0), False


def is_optimal(act: RobustActiveSet, u: np.ndarray, g_full: np.ndarray, mu: np.ndarray) -> bool:
    """Whether ``u`` (gradient ``g_full``, multipliers ``mu``) meets the KKT tests of ``act``.

    Bounds, state rows and energy signs within ``1e-9`` of the scale, multipliers within ``1e-7``.
    """
    data = act.data
    scale = 1.0 + float(np.abs(u).max())
    tol = 1e-9 * scale
    gtol = 1e-7 * (1.0 + float(np.abs(g_full).max()))
    with np.errstate(invalid="ignore"):
        if (u > data.hi + tol).any() or (u < data.lo - tol).any():
            return False
        if (g_full[act.at_hi] > gtol).any() or (g_full[act.at_lo] < -gtol).any():
            return False
        xh, xl = data.Mh @ u - data.bh, data.bl - data.Ml @ u
        x_tol = 1e-9 * (1.0 + float(np.abs(act.free_state).max()))
        if (xh + act.free_state[data.rh] > x_tol + tol).any():
            return False
        if (xl - act.free_state[data.rl] > x_tol + tol).any():
            return False
    n_up, n_low = act.n_up, act.n_low
    if (mu[:n_up] < -gtol).any() or (mu[n_up : n_up + n_low] > gtol).any():
        return False
    if act.energy:
        muE = float(mu[n_up + n_low])
        if muE < -gtol:
            return False
        moved = (np.sign(u) != act.energy_row) & (np.abs(u) > tol)
        if moved.any():
            return False
        zero = act.fixed & ~act.at_hi & ~act.at_lo
        if (np.abs(g_full[zero] - muE * 0.0) > muE + gtol).any():
            return False
    elif np.isfinite(data.E) and float(np.abs(u).sum()) > data.E + tol * u.size:
        return False
    if act.hard:
        # the kink at ghat_top = 0 must hold: the worst case there is inside the hard case
        hmax = float(data.h[-1])
        gh = act.gh0 + data.LV.T @ u
        rest = ~act.top
        d_rest2 = float(np.sum((gh[rest] / (hmax - data.h[rest])) ** 2))
        if d_rest2 > data.delta**2 * (1 + 1e-9):
            return False
        radius = 2.0 * np.sqrt(max(data.delta**2 - d_rest2, 0.0))
        if float(np.linalg.norm(mu[act.A.shape[0] - int(act.top.sum()) :])) > radius + gtol:
            return False
    return True


def robust_jacobian(act: RobustActiveSet, u: np.ndarray, lam: float) -> np.ndarray:
    """Return ``d u* / d S_hat`` of shape ``(T m, T p)`` at ``(u, lam)`` on ``act``."""
    _, _, huu, hul, hll, FuS, FlS = act.terms(u, lam)
    R = act.R
    KKT = act.matrix(huu, hul, hll)
    rhs = -np.vstack([FuS[R]] + ([] if hul is None else [FlS[None, :]]) + [act.B])
    sol = _solve(KKT, rhs)
    jac = np.zeros((u.size, act.data.h.size))
    jac[R] = sol[: R.size]
    return jac

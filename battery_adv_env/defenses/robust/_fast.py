"""The fast exact solver of the robust MPC: DAQP active sets + the secular equation in ``lam``.

With ``t = lam - h_max >= 0`` and ``W(t) = diag(1 / (t + h_max - h))`` the problem is
``min_t phi(t)``, ``phi(t) = min_u F(u, h_max + t)`` over the linear constraints, where
for fixed ``t`` the inner problem is a dense convex QP with Hessian
``2 (K + (L V) W (L V)')``. ``phi`` is convex and (envelope theorem)
``phi'(t) = delta^2 - ||d(t)||^2`` with ``d = W ghat(u_t)`` the worst-case demand in
the eigenbasis of ``H``, so the optimum solves the secular equation ``||d(t)|| = delta``,
or sits at ``t = 0`` (the "hard case": ``ghat_top(u) = 0`` and ``||d_rest||^2 +
||mu_top||^2 / 4 <= delta^2``, ``mu_top`` the multipliers of ``ghat_top = 0``; this is
``phi'(0+) >= 0``).

One round: DAQP solves the QP at the current ``t`` (a dual active-set method, exact on
its active set); on that active set (`RobustActiveSet`) ``u_t`` is the solution of one
equality-constrained linear system, and the secular equation is solved exactly by
Newton on ``1 / ||d(t)|| - 1 / delta`` (safeguarded by a bracket, derivative by
implicit differentiation), with the hard case checked at ``t = 0``. The result is
accepted only if it satisfies every inequality and sign condition of the full problem
(`_robust_jacobian.is_optimal`): it is then THE optimum. Otherwise the next round solves
the QP at the new ``t``. Any trouble returns a status (the caller falls back to the SOCP).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import blas, lapack

from battery_adv_env.defenses.robust._data import RobustData
from battery_adv_env.defenses.robust._jacobian import RobustActiveSet, is_optimal
from battery_adv_env.defenses.robust._qp import RobustQP

__all__ = ["FastSolution", "RobustFast", "flat_multipliers", "plan_multipliers"]

_ROUNDS = 8  #: QP rounds before giving up
_NEWTON = 60  #: secular Newton iterations per round
_potrf, _potrs, _syrk = lapack.dpotrf, lapack.dpotrs, blas.dsyrk


@dataclass
class FastSolution:
    """Status ("optimal" or "error"), ``u`` (flat), ``lam``, the active set, its multipliers."""

    status: str
    u: np.ndarray | None
    lam: float
    act: RobustActiveSet | None
    mu: np.ndarray | None
    g_full: np.ndarray | None
    rounds: int


class _Prep:
    """The parts of an active set's KKT system that do not depend on ``t``."""

    __slots__ = ("AR", "KRR", "LVR", "R", "act", "c", "ghF", "kR", "n_top", "u0")


class _Eval:
    """The solution on one active set at one ``t`` (``t = 0``: the hard case)."""

    __slots__ = ("d", "dmu", "dpsi", "du", "mu", "psi", "u")


class RobustFast:
    """The solver of the module docstring for one controller.

    Args:
        data: the controller's `RobustData`.
        lifted: its `LiftedSystem`.
        x_lo, x_hi: the tightened state bounds on ``x_{1..T}`` stacked, shape ``(T n,)``.
    """

    def __init__(self, data: RobustData, lifted, x_lo: np.ndarray, x_hi: np.ndarray) -> None:
        self.data, self.lifted = data, lifted
        self.qp = RobustQP(data, lifted.M, x_lo, x_hi)
        self.hmax, self.gap, self.top = self.qp.hmax, self.qp.gap, self.qp.top
        self._weights = self.qp.weights

    # -- the equality-constrained solve on an active set ------------------------------------
    def _prepare(self, act: RobustActiveSet) -> _Prep:
        d, R = self.data, act.R
        prep = _Prep()
        prep.act, prep.R = act, R
        # Fortran order: what BLAS / LAPACK take without a copy; KRR transposed is
        # F-contiguous and its lower triangle holds the upper one of K[R, R]
        prep.LVR = np.asfortranarray(d.LV[R])
        KR = d.K[R]
        prep.KRR = KR[:, R].T
        u = np.array(act.value, dtype=float)
        prep.u0 = u
        prep.ghF = act.gh0 + d.LV.T @ u  # ghat with the free inputs at zero
        prep.kR = act.k[R] + KR @ u
        prep.AR = np.ascontiguousarray(act.A[:, R])
        prep.c = act.c - act.A @ u
        prep.n_top = int(self.top.sum()) if act.hard else 0
        return prep

    def _eval(self, prep: _Prep, t: float) -> _Eval:
        """Solve the KKT system of ``prep`` at ``t`` (``t = 0``: the hard case); may raise."""
        R = prep.R
        w = self._weights(t)
        if R.size == 0:  # every input fixed: nothing to solve
            if prep.AR.shape[0]:
                raise np.linalg.LinAlgError("rows without free inputs")
            out = self._finish(prep, prep.u0.copy(), np.zeros(0), t, w)
            out.du, out.dmu = np.zeros_like(prep.u0), np.zeros(0)
            out.dpsi = -2.0 * float(out.d @ (w * out.d))
            return out
        # the lower triangles (LAPACK's lower Cholesky is the faster one)
        HRR = _syrk(2.0, prep.LVR * np.sqrt(w), beta=2.0, c=prep.KRR, lower=1)
        chol, info = _potrf(HRR, lower=1, clean=0, overwrite_a=1)
        if info != 0:
            raise np.linalg.LinAlgError("the reduced Hessian is not positive definite")
        A = prep.AR
        rhs = -2.0 * (prep.kR + prep.LVR @ (w * prep.ghF))
        X, info = _potrs(chol, np.column_stack([rhs, A.T]), lower=1)
        if info != 0:
            raise np.linalg.LinAlgError("potrs failed")
        XA = X[:, 1:]
        S = A @ XA
        mu = _small_solve(S, A @ X[:, 0] - prep.c)
        uR = X[:, 0] - XA @ mu
        u = prep.u0.copy()
        u[R] = uR
        out = self._finish(prep, u, mu, t, w)
        if t == 0.0:
            return out
        b = 2.0 * (prep.LVR @ (w * out.d))
        Y, _ = _potrs(chol, b, lower=1)
        dmu = _small_solve(S, A @ Y)
        out.du = np.zeros_like(u)
        out.du[R] = Y - XA @ dmu
        out.dmu = dmu
        dd = w * (prep.LVR.T @ out.du[R]) - w * out.d
        out.dpsi = 2.0 * float(out.d @ dd)
        return out

    def _finish(self, prep: _Prep, u: np.ndarray, mu: np.ndarray, t: float, w) -> _Eval:
        out = _Eval()
        out.u, out.mu = u, mu
        out.d = w * (prep.ghF + prep.LVR.T @ u[prep.R])
        out.psi = float(out.d @ out.d)
        out.dpsi = 0.0
        if t == 0.0:
            mu_top = mu[mu.size - prep.n_top :]
            out.psi += 0.25 * float(mu_top @ mu_top)
        return out

    # -- the secular equation on one active set -------------------------------------------
    def _secular(
        self, act: RobustActiveSet, hard, t: float, probe: bool = False
    ) -> tuple[float, _Eval | None]:
        """Return ``(t, eval)`` solving ``||d(t)|| = delta`` on ``act``, or ``(0, hard eval)``.

        ``hard()`` returns the active set with the rows ``ghat_top = 0``, evaluated (once)
        when the Newton iterate reaches ``t <= 0``.
        Newton on ``1 / ||d(t)|| - 1 / delta`` in a bracket; once its step is below
        ``1e-8 t`` the solution is moved along its exact tangent (second-order exact).
        ``probe`` (the start's active set, a guess): return ``(t_next, None)`` as soon as,
        within ``1e-3 t`` of the root, the point violates a bound or a sign by far.
        """
        delta2 = self.data.delta**2
        lo, hi = 0.0, np.inf
        prep = self._prepare(act)
        ev = self._eval(prep, t)
        for _ in range(_NEWTON):
            if ev.psi > delta2:
                lo = t
            else:
                hi = t
            new = np.nan if ev.psi > 0.0 else 0.0
            if ev.psi > 0.0 and ev.dpsi < 0.0:
                r = 1.0 / np.sqrt(ev.psi) - 1.0 / np.sqrt(delta2)
                new = t + r / (0.5 * ev.dpsi / ev.psi**1.5)
            if new <= 0.0 and hard is not None:
                ev0 = self._eval(self._prepare(hard()), 0.0)
                if ev0.psi <= delta2:
                    return 0.0, ev0
                hard = None
            near = abs(new - t) <= 1e-3 * t and new > 0.0
            if probe and near and self._clearly_wrong(act, ev):
                return new, None  # not this active set: ``new`` is a good next QP
            if abs(new - t) <= 1e-8 * t and new > 0.0:
                step = new - t
                w = self._weights(new)
                return new, self._finish(prep, ev.u + step * ev.du, ev.mu + step * ev.dmu, new, w)
            if not lo < new < hi:
                if lo > 0.0 and np.isfinite(hi):
                    new = np.sqrt(lo * hi)
                else:
                    new = 0.1 * hi if lo == 0.0 else 10.0 * lo
            if new <= 1e-13 * max(1.0, self.hmax):
                raise np.linalg.LinAlgError("the secular equation has no root on this active set")
            t = new
            ev = self._eval(prep, t)
        raise np.linalg.LinAlgError("the secular Newton did not converge")

    def solve(self, k: np.ndarray, gh0: np.ndarray, free_state: np.ndarray,
              start: tuple | None = None) -> FastSolution:  # fmt: skip
        """Solve for ``k = k(x0, S_hat)``, ``gh0 = V' g(0)``, ``free_state``; never raises.

        ``start``: an optional ``(u, multipliers)`` whose active set is tried first (the
        plan of the non-robust MPC on the tightened bounds, an exact QP solution at ``t =
        inf``). The QP at ``t`` gives ``phi'(t)`` exactly, so its sign keeps a bracket of
        the optimal ``t``; each round proposes the secular solution on the QP's active set,
        safeguarded by the bracket. ``t = 0`` (the QP with ``ghat_top = 0``) is tried only
        when proposed.
        """
        hmax, delta2 = self.hmax, self.data.delta**2
        t = hmax if hmax > 0.0 else 1.0
        if start is not None:  # the worst-case multiplier of the start plan: a near guess
            t = self._guess(gh0 + self.data.LV.T @ start[0], t)
        lo, hi, hard_ok = 0.0, np.inf, True
        rounds, warm = 0, None
        for rounds in range(1, _ROUNDS + 1):
            if start is not None:
                (u, mult), start = start, None
            else:
                qp = self.qp.solve(t, k, gh0, free_state, warm)
                if qp is None and t == 0.0:  # ghat_top = 0 is out of reach: not the hard case
                    hard_ok, t = False, (hi if np.isfinite(hi) else (hmax if hmax > 0.0 else 1.0))
                    continue
                if qp is None:
                    break
                u, mult, psi = qp
                if t == 0.0:
                    hard_ok = psi <= delta2 * (1.0 + 1e-9)
                    t = hi if np.isfinite(hi) else (hmax if hmax > 0.0 else 1.0)
                elif psi > delta2:
                    lo = max(lo, t)
                else:
                    hi = min(hi, t)
            warm = mult  # the latest active set: DAQP's warm start for the next QP
            try:
                found, t_new = self._round(u, mult, t, k, gh0, free_state, rounds == 1)
            except (np.linalg.LinAlgError, ValueError, FloatingPointError):
                found, t_new = None, np.nan  # this active set is degenerate: bisect
            if found is not None:
                return FastSolution("optimal", found[0].u, hmax + t_new, found[1],
                                    found[0].mu, found[2], rounds)  # fmt: skip
            if t_new == 0.0 and hard_ok and lo == 0.0:
                t = 0.0
            elif lo < t_new < hi:
                t = t_new
            elif lo > 0.0 and np.isfinite(hi):
                t = np.sqrt(lo * hi)
            elif np.isfinite(hi):
                t = 0.1 * hi
            elif lo > 0.0:
                t = 10.0 * lo
            # else: no QP yet (the start's active set failed): the QP at the same t
        return FastSolution("error", None, float("nan"), None, None, None, rounds)

    def _guess(self, gh: np.ndarray, t: float) -> float:
        """A few Newton steps on ``1 / ||d(t)|| = 1 / delta`` for the fixed ``ghat = gh``."""
        g2, delta = gh * gh, self.data.delta
        for _ in range(4):
            w = 1.0 / (t + self.gap)
            n2 = float(g2 @ (w * w))
            if n2 <= 0.0:
                break
            dn2 = -2.0 * float(g2 @ w**3)
            new = t - (1.0 / math.sqrt(n2) - 1.0 / delta) / (-0.5 * dn2 / n2**1.5)
            t = new if new > 0.0 else 0.1 * t
        return t

    def _round(self, u, mult, t: float, k, gh0, free_state, probe: bool):
        """The secular solve on ``(u, mult)``'s active set: ``(found or None, t)``."""
        memo: list[RobustActiveSet] = []

        def hard() -> RobustActiveSet:
            if not memo:
                memo.append(self._active_set(u, mult, k, gh0, free_state, 0.0))
            return memo[0]

        soft = self._active_set(u, mult, k, gh0, free_state, 1.0)
        t_new, ev = self._secular(soft, hard, t, probe)
        if ev is None:
            return None, t_new
        act = hard() if t_new == 0.0 else soft
        g_full = self._gradient(act, ev) + act.A.T @ ev.mu
        if np.isfinite(ev.u).all() and is_optimal(act, ev.u, g_full, ev.mu):
            return (ev, act, g_full), t_new
        return None, t_new

    def _clearly_wrong(self, act: RobustActiveSet, ev: _Eval) -> bool:
        """Whether ``ev`` (near the root on ``act``) violates a bound or a sign by far."""
        d, u = self.data, ev.u
        tol = 1e-6 * (1.0 + float(np.abs(u).max()))
        free = ~act.fixed
        with np.errstate(invalid="ignore"):
            if (u[free] > d.hi[free] + tol).any() or (u[free] < d.lo[free] - tol).any():
                return True
        g = self._gradient(act, ev) + act.A.T @ ev.mu
        gtol = 1e-6 * (1.0 + float(np.abs(g).max()))
        return bool((g[act.at_hi] > gtol).any() or (g[act.at_lo] < -gtol).any())

    def _gradient(self, act: RobustActiveSet, ev: _Eval) -> np.ndarray:
        """``grad_u F`` at ``ev`` (with ``d = W ghat``)."""
        return 2.0 * (self.data.K @ ev.u + act.k + self.data.LV @ ev.d)

    def _active_set(self, u, mult, k, gh0, free_state, t: float) -> RobustActiveSet:
        lam = self.hmax if t == 0.0 else 2.0 * self.hmax + 1.0
        return RobustActiveSet(self.data, u, mult, k, gh0, free_state, self.lifted, lam)


def _small_solve(S: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Solve the (few rows) Schur system ``S x = r``; may raise `LinAlgError`."""
    if S.shape[0] == 0:
        return np.zeros(0)
    if S.shape[0] == 1:
        if not S[0, 0] != 0.0:
            raise np.linalg.LinAlgError("singular Schur complement")
        return r / S[0, 0]
    return np.linalg.solve(S, r)


_MULT_KEYS = ("u_lower", "u_upper", "x_lower", "x_upper", "energy")


def flat_multipliers(mult: dict) -> dict:
    """Return a plan's ``info["multipliers"]`` flattened (the form `RobustActiveSet` reads)."""
    return {
        key: (float(val) if key == "energy" else np.asarray(val, dtype=float).reshape(-1))
        for key, val in mult.items()
        if key in _MULT_KEYS
    }


def plan_multipliers(sol: FastSolution, T: int, n: int, m: int) -> dict:
    """Return the multipliers of an optimal `FastSolution` in the plan's ``info`` format."""
    act, g, mu = sol.act, sol.g_full, sol.mu
    xu, xl = np.zeros(T * n), np.zeros(T * n)
    xu[act.up] = mu[: act.n_up]
    xl[act.low] = -mu[act.n_up : act.n_up + act.n_low]
    return {
        "u_upper": np.where(act.at_hi, -g, 0.0).reshape(T, m),
        "u_lower": np.where(act.at_lo, g, 0.0).reshape(T, m),
        "x_upper": xu.reshape(T, n),
        "x_lower": xl.reshape(T, n),
        "energy": float(mu[act.n_up + act.n_low]) if act.energy else 0.0,
    }

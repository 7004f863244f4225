"""`RobustMPCController`: the MPC that plans against the worst demand within ``delta``.

On the forecast ``S_hat`` it solves::

    min_u  max_{||d||_2 <= delta}  J(u, S_hat + d)
    s.t.   u_min <= u_t <= u_max,   sum_t ||u_t||_1 <= energy_budget,
           x_min + delta ||N_i||_2 <= (Phi x0 + M u + N S_hat)_i <= x_max - delta ||N_i||_2

where ``N_i`` is the row of the lifted demand-to-state map ``N`` (`LiftedSystem.N`)
of the state entry ``i``: ``max_{||d|| <= delta} N_i d = delta ||N_i||_2``
(the dual norm of l2 is l2), so the tightened bounds hold the REAL states
within bounds for every true demand within ``delta`` of the forecast.

The inner maximum of the convex quadratic over the ball is exact by the
S-lemma (see `battery_adv_env.defenses.robust._worst_case`): the problem is
``min_{u, lam > h_max} J(u, S_hat) + lam delta^2 + g(u)' (lam I - H)^-1 g(u)``
with ``H = N' Qbar N`` and ``g(u) = N' Qbar x_{1..T}(u)``, jointly convex.
``method="fast"`` minimises ``phi(lam) = min_u [...]`` (convex in ``lam``, with
``phi'(lam) = delta^2 - ||d||^2`` by the envelope theorem, ``d`` the worst-case
demand): DAQP solves the dense QP in ``u`` at one ``lam`` (exact on its active
set), and on that active set the secular equation ``||d(lam)|| = delta`` is
solved exactly by safeguarded Newton, or the "hard case" ``lam = h_max`` (the kink
``ghat_top = 0``) is recognised; the first active set tried is that of the
non-robust MPC on the tightened bounds, so typically one QP and a handful of
Cholesky factorisations decide the plan (see `battery_adv_env.defenses.robust._fast`).
A result is accepted only if it satisfies every inequality and sign condition of the
problem (the polish's optimality test, ``info["polished"]``): it is then its exact
optimum. If the fast path reports trouble, ``method="socp"`` runs: ``H`` diagonalised
turns the S-lemma LMI into ``T p`` three-dimensional second-order cones (exact, see
`battery_adv_env.defenses.robust._socp`), solved by Clarabel's direct API, then
polished exactly: Newton on the KKT system of the identified active set (input
bounds, energy row and sign pattern, tightened state bounds, and in the hard case
the kink), accepted only if the result passes the same test.
``method="reference"`` solves the SDP with cvxpy + Clarabel (PSD cone of size ``T p + 1``).

Only ``norm="l2"``: for "linf" or "l1" balls the inner maximum of a convex
quadratic over a polytope is NP-hard in general (it contains max-cut), so no
exact convex reformulation exists; those raise `NotImplementedError`.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any, cast

import numpy as np

from battery_adv_env._validation import check_nonnegative
from battery_adv_env.control.base import Controller, Plan
from battery_adv_env.control.mpc.bounds import MPCConstraints
from battery_adv_env.control.mpc.controller import MPCController
from battery_adv_env.defenses.robust._data import RobustData, robust_data, tightened_bounds
from battery_adv_env.defenses.robust._fast import RobustFast, flat_multipliers, plan_multipliers
from battery_adv_env.defenses.robust._jacobian import RobustActiveSet, polish, robust_jacobian
from battery_adv_env.defenses.robust._sdp import RobustSDP, sdp_multipliers
from battery_adv_env.defenses.robust._socp import RobustSOCP, socp_multipliers
from battery_adv_env.defenses.robust._worst_case import trust_region
from battery_adv_env.system import InputDrivenSystem

__all__ = ["RobustMPCController", "check_robust_norm"]

_METHODS = ("fast", "socp", "reference")
_NORMS = ("l2", "linf", "l1")


def check_robust_norm(norm: Any) -> str:
    """Return ``norm`` if it is "l2"; explain why "linf" and "l1" are not supported.

    Raises:
        TypeError: if ``norm`` is not a string.
        NotImplementedError: for "linf" and "l1" (no exact convex form).
        ValueError: for any other string.

    Example:
        >>> check_robust_norm("l2")
        'l2'
    """
    if not isinstance(norm, str):
        raise TypeError(f"`norm` must be a string, got {norm!r}")
    if norm not in _NORMS:
        raise ValueError(f"`norm` must be one of {_NORMS}, got {norm!r}")
    if norm != "l2":
        raise NotImplementedError(
            f"`norm` {norm!r} is not supported by the robust MPC: the worst case of a convex "
            "quadratic over an l1 / linf ball is NP-hard in general (no exact S-lemma); "
            "use norm='l2' (an l2 ball of radius delta * sqrt(T p) contains the linf ball)"
        )
    return norm


class RobustMPCController(Controller):
    """Robust (min-max) MPC over an l2 ball of demands around the forecast.

    Args:
        system: the plant model.
        horizon: the planning horizon ``T``.
        delta: the radius ``>= 0`` of the l2 ball (over the whole stacked
            horizon) of true demands the plan is robust to. ``0``: the plan of
            `MPCController` with the same bounds.
        norm: "l2" (the only exact one; see the module docstring).
        constraints: the bounds and energy budget, an `MPCConstraints` as in
            `MPCController` (None: unconstrained); the state bounds are tightened by
            ``delta ||N_i||_2``. Kept as ``constraints``; ``bounds`` holds the
            nominal ``(T, dim)`` arrays.
        replan: see `Controller`.
        method: "fast" (DAQP + the secular equation in ``lam``, falling back to
            "socp"), "socp" (the SOCP form with Clarabel + exact active-set polish)
            or "reference" (the SDP with cvxpy + Clarabel).

    Raises:
        TypeError: on a non-numeric ``delta``, ``constraints`` that are not an
            `MPCConstraints` or a non-string ``method``/``norm``.
        ValueError: on a negative / NaN / infinite ``delta``, an unknown
            ``method`` or ``norm``, or an invalid bound (see `MPCController`).
        NotImplementedError: for ``norm`` "linf" or "l1".

    `plan` returns a `Plan` whose ``objective`` is the nominal cost
    ``J(u, S_hat)`` and whose ``info`` holds "worst_case_cost" (a guaranteed
    upper bound on ``J(u, S)`` for every true ``S`` with ``||S - S_hat||_2 <=
    delta``, from the S-lemma dual at the returned ``u``), "worst_case_demand"
    (shape ``(T, p)``, a demand in the ball attaining it), "worst_case_gap"
    (bound minus attained, ~0), "s_lemma_multiplier", "solver", "iterations",
    "polished" (the exact active-set polish succeeded), "tightening" (shape
    ``(T, n)``) and "multipliers" (keys
    "u_lower", "u_upper" of shape ``(T, m)``, "x_lower", "x_upper" of shape
    ``(T, n)``, "energy"). Status "optimal", "inaccurate" or "infeasible"
    (the tightened bounds are unreachable: the plan is `MPCController`'s
    least-violation plan on the tightened bounds). Never raises on valid input.

    Example:
        >>> import numpy as np
        >>> from battery_adv_env import InputDrivenSystem
        >>> from battery_adv_env.control import MPCConstraints
        >>> from battery_adv_env.defenses import RobustMPCController
        >>> system = InputDrivenSystem.paper()
        >>> S = 17.0 + 6.0 * np.sin(np.arange(24) / 4.0)
        >>> box = MPCConstraints(u_min=0.0, u_max=30.0)
        >>> ctrl = RobustMPCController(system, 24, delta=2.0, constraints=box)
        >>> plan = ctrl.plan(1.0, S)
        >>> plan.status, plan.info["worst_case_demand"].shape
        ('optimal', (24, 1))
        >>> d = plan.info["worst_case_demand"] - S.reshape(-1, 1)
        >>> bool(np.isclose(np.linalg.norm(d), 2.0))
        True
        >>> wc = system.cost(plan.u, plan.info["worst_case_demand"], 1.0)
        >>> bool(np.isclose(wc, plan.info["worst_case_cost"], rtol=1e-9))
        True
    """

    def __init__(
        self,
        system: InputDrivenSystem,
        horizon: int,
        delta: Any,
        norm: str = "l2",
        *,
        constraints: MPCConstraints | None = None,
        replan: bool = True,
        method: str = "fast",
    ) -> None:
        super().__init__(system, horizon, replan=replan)
        self.delta = check_nonnegative(delta, "delta")
        self.norm = check_robust_norm(norm)
        if not isinstance(method, str):
            raise TypeError(f"`method` must be a string, got {method!r}")
        if method not in _METHODS:
            raise ValueError(f"`method` must be one of {_METHODS}, got {method!r}")
        self.method = method
        self.nominal = MPCController(system, horizon, constraints=constraints, replan=replan)
        self.constraints = self.nominal.constraints
        self.bounds = self.nominal.bounds
        lifted = system.lift(self.horizon)
        self._lifted = lifted
        T, n = self.horizon, system.n
        rownorm = np.linalg.norm(lifted.N, axis=1).reshape(T, n)
        self.tightening = self.delta * rownorm
        self.tightening.setflags(write=False)
        self._x_lo, self._x_hi, self._crossed = tightened_bounds(
            self.bounds.x_lo, self.bounds.x_hi, self.tightening
        )
        tight = replace(self.constraints, x_min=self._x_lo, x_max=self._x_hi)
        self._tight = MPCController(system, horizon, constraints=tight, replan=replan)
        tight_bounds = (self.bounds, self._x_lo, self._x_hi)
        self._data = robust_data(self.delta, lifted, *tight_bounds) if self.delta > 0 else None
        self._sdp: RobustSDP | None = None
        self._socp: RobustSOCP | None = None
        self._fast: RobustFast | None = None

    def __getstate__(self) -> dict:
        """Drop the compiled solvers (rebuilt on first use) so the controller pickles."""
        state = self.__dict__.copy()
        state["_sdp"] = None
        state["_socp"] = None
        state["_fast"] = None
        return state

    @property
    def _robust(self) -> RobustData:
        """``_data`` where the solvers use it: they run only when ``delta > 0`` (it is set)."""
        return cast(RobustData, self._data)

    # -- planning -----------------------------------------------------------------
    def plan(self, x0: Any, forecast: Any) -> Plan:
        """Plan ``horizon`` steps from ``x0`` (shape ``(n,)``) on ``forecast`` (shape ``(T, p)``).

        Returns:
            A `Plan`; see the class docstring for ``info`` and the statuses.

        Raises:
            ValueError: if ``x0`` or ``forecast`` has a wrong shape or a non-finite entry.
        """
        x0, S = self._check_inputs(x0, forecast)
        if self._data is None:
            return self._nominal_plan(x0, S)
        plan = None
        if self.method == "fast":
            plan = self._solve_fast(x0, S)
        elif self.method == "socp" and not self._crossed:
            plan = self._solve_socp(x0, S)
        if plan is not None:
            return plan
        return self._plan_reference(x0, S)

    def _nominal_plan(self, x0: np.ndarray, S: np.ndarray) -> Plan:
        plan = self.nominal.plan(x0, S)
        info = dict(plan.info)
        info.update(
            worst_case_cost=plan.objective,
            worst_case_demand=S.copy(),
            worst_case_gap=0.0,
            s_lemma_multiplier=float("inf"),
            tightening=np.zeros_like(self.tightening),
        )
        return Plan(plan.u, plan.x, plan.status, plan.objective, info)

    def _lifted_terms(self, x0: np.ndarray, S: np.ndarray) -> tuple:
        lifted = self._lifted
        free = lifted.Phi @ x0 + lifted.N @ S.reshape(-1)
        qf = lifted.Qbar @ free
        k = lifted.M.T @ qf
        gh0 = self._robust.V.T @ (lifted.N.T @ qf)
        return free, k, gh0

    def _solve_fast(self, x0: np.ndarray, S: np.ndarray) -> Plan | None:
        if self._crossed:
            return None
        lifted = self._lifted
        if self._fast is None:
            xl, xh = self._x_lo.reshape(-1), self._x_hi.reshape(-1)
            self._fast = RobustFast(self._robust, lifted, xl, xh)
        free, k, gh0 = self._lifted_terms(x0, S)
        tight = self._tight.plan(x0, S)
        if tight.status == "infeasible":
            return None
        start = None
        if tight.status == "optimal" and "multipliers" in tight.info:
            start = (tight.u.reshape(-1), flat_multipliers(tight.info["multipliers"]))
        sol = self._fast.solve(k, gh0, free, start)
        if sol.status == "optimal":
            # exact on its active set and accepted by the polish's own optimality test
            info = {"solver": "daqp+secular", "iterations": sol.rounds, "polished": True}
            mult = plan_multipliers(sol, self.horizon, self.system.n, self.system.m)
            return self._make_plan(x0, S, sol.u, sol.lam, mult, "optimal", info, (free, gh0))
        return self._solve_socp(x0, S)

    def _solve_socp(self, x0: np.ndarray, S: np.ndarray) -> Plan | None:
        if self._socp is None:
            d, b = self._robust, self.bounds
            self._socp = RobustSOCP(
                d.K, d.LV, d.h, self.system.lift(self.horizon).M, d.lo, d.hi,
                self._x_lo.reshape(-1), self._x_hi.reshape(-1), b.energy, self.delta,
            )  # fmt: skip
        free, k, gh0 = self._lifted_terms(x0, S)
        sol = self._socp.solve(k, gh0, free)
        if sol.status not in ("optimal", "inaccurate"):
            return None
        sol_u = cast(np.ndarray, sol.u)  # set on "optimal" and "inaccurate"
        mult = socp_multipliers(sol.duals, self.horizon, self.system.n, self.system.m)
        act = RobustActiveSet(
            self._robust, sol_u, mult, k, gh0, free, self.system.lift(self.horizon), sol.lam
        )
        u, lam, ok = polish(act, sol_u, sol.lam)
        if ok and self._worst_value(x0, S, u) > self._worst_value(x0, S, sol_u) * (1 + 1e-9):
            u, lam, ok = sol_u, sol.lam, False  # safeguard: the polish must not lose
        status = "optimal" if ok else sol.status
        info = {"solver": "clarabel-socp", "iterations": sol.iterations, "polished": ok}
        return self._make_plan(x0, S, u, lam, mult, status, info)

    def _worst_value(self, x0: np.ndarray, S: np.ndarray, u_flat: np.ndarray) -> float:
        u = np.asarray(u_flat, dtype=float).reshape(self.horizon, self.system.m)
        _, _, gh0 = self._lifted_terms(x0, S)
        d = self._robust
        gh = gh0 + d.LV.T @ u.reshape(-1)
        return self.system.cost(u, S, x0) + trust_region(gh, d.h, d.V, self.delta)[0]

    def _reference(self) -> RobustSDP:
        if self._sdp is None:
            b = self.bounds
            self._sdp = RobustSDP(
                self.system.lift(self.horizon), self.system.Q, self.system.R,
                b.u_lo.reshape(-1), b.u_hi.reshape(-1), self._x_lo.reshape(-1),
                self._x_hi.reshape(-1), b.energy, self.delta,
            )  # fmt: skip
        return self._sdp

    def _plan_reference(self, x0: np.ndarray, S: np.ndarray) -> Plan:
        tight = self._tight.plan(x0, S)
        if tight.status == "infeasible" or self._crossed:
            return self._infeasible(x0, S, tight)
        sol = self._reference().solve(x0, S.reshape(-1))
        solver = "clarabel-sdp" if self.method == "reference" else "clarabel-sdp (fast failed)"
        info = {"solver": solver, "iterations": sol.iterations, "polished": False}
        if sol.status in ("optimal", "inaccurate"):
            mult = sdp_multipliers(sol.duals, self.horizon, self.system.n, self.system.m)
            return self._make_plan(x0, S, sol.u, sol.lam, mult, sol.status, info)
        if sol.status == "infeasible":
            return self._infeasible(x0, S, tight)
        info["solver"] = f"tightened MPC (the SDP failed: {sol.solver_status})"
        return self._make_plan(x0, S, tight.u, None, None, "inaccurate", info)

    def _infeasible(self, x0: np.ndarray, S: np.ndarray, tight: Plan) -> Plan:
        info = {"solver": "least-violation (tightened MPC)", "iterations": 0, "polished": False}
        return self._make_plan(x0, S, tight.u, None, None, "infeasible", info)

    def _make_plan(
        self, x0, S, u_flat, lam, multipliers, status: str, info: dict, terms=None
    ) -> Plan:
        T, m, p = self.horizon, self.system.m, self.system.p
        u = np.asarray(u_flat, dtype=float).reshape(T, m).copy()
        free, gh0 = terms if terms is not None else self._lifted_terms(x0, S)[::2]
        x = np.vstack([x0.reshape(1, -1), (free + self._lifted.M @ u.reshape(-1)).reshape(T, -1)])
        sysm = self.system
        objective = float(
            np.einsum("ti,ij,tj->", x, sysm.Q, x) + np.einsum("ti,ij,tj->", u, sysm.R, u)
        )
        gh = gh0 + self._robust.LV.T @ u.reshape(-1)
        upper, lower, d, lam_wc = trust_region(gh, self._robust.h, self._robust.V, self.delta, lam)
        info = dict(info)
        info.update(
            worst_case_cost=objective + upper,
            worst_case_demand=S + d.reshape(T, p),
            worst_case_gap=upper - lower,
            s_lemma_multiplier=lam_wc,
            tightening=np.array(self.tightening),
            multipliers=multipliers,
        )
        return Plan(u=u, x=x, status=status, objective=objective, info=info)

    # -- sensitivity ------------------------------------------------------------------
    def jacobian(self, x0: Any, forecast: Any) -> np.ndarray:
        """Return ``d u* / d S_hat``, shape ``(T m, T p)`` (both stacked time-major).

        Exact implicit differentiation of the KKT conditions of the S-lemma form
        (in ``(u, lam)``) on the plan's active set: active input bounds and
        inputs at zero under an active energy budget are held fixed, the active
        energy row (its sign pattern) and the active tightened state bounds are
        kept as equalities. Constraints whose multiplier does not exceed their
        slack count as inactive (one-sided derivative at a degenerate point).
        For ``delta = 0`` it is `MPCController.jacobian`.

        Raises:
            ValueError: if ``x0`` or ``forecast`` has a wrong shape or a non-finite entry.
        """
        return self.jacobian_with_plan(x0, forecast)[1]

    def jacobian_with_plan(self, x0: Any, forecast: Any) -> tuple[Plan, np.ndarray]:
        """Return ``(plan, d u* / d S_hat)`` from one solve (used by the gradient attacks).

        Raises:
            ValueError: if ``x0`` or ``forecast`` has a wrong shape or a non-finite entry.
        """
        x0, S = self._check_inputs(x0, forecast)
        if self._data is None:
            plan, jac = self.nominal.jacobian_with_plan(x0, S)
            return self._nominal_plan(x0, S), jac
        plan = self.plan(x0, S)
        free, k, gh0 = self._lifted_terms(x0, S)
        lam = float(plan.info["s_lemma_multiplier"])
        u = plan.u.reshape(-1)
        mult = plan.info["multipliers"]
        act = RobustActiveSet(
            self._data, u, mult, k, gh0, free, self.system.lift(self.horizon), lam
        )
        jac = robust_jacobian(act, u, lam)
        return plan, jac

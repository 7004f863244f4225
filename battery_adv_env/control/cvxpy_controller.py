"""`CvxpyController`: any user-written DPP cvxpy problem as a controller.

This is the paper's general convex controller (Eq. 10): the problem's
parameters are the initial state and the forecast, its variable is the action
sequence, and it is solved with Clarabel.
"""

from __future__ import annotations

from typing import Any

import cvxpy as cp
import numpy as np

from battery_adv_env.control.base import Controller, Plan
from battery_adv_env.system import InputDrivenSystem

__all__ = ["CvxpyController"]

_STATUS = {
    cp.OPTIMAL: "optimal",
    cp.OPTIMAL_INACCURATE: "inaccurate",
    cp.INFEASIBLE: "infeasible",
    cp.INFEASIBLE_INACCURATE: "infeasible",
    cp.UNBOUNDED: "unbounded",
    cp.UNBOUNDED_INACCURATE: "unbounded",
}


class CvxpyController(Controller):
    """Wrap a DPP cvxpy problem whose parameters are ``x0`` and the forecast.

    Args:
        system: the plant model (used for the predicted states and ``J``).
        horizon: the planning horizon ``T``.
        problem: a `cvxpy.Problem` that is DPP (``problem.is_dpp()``).
        u: its action variable, shape ``(T, m)`` (or ``(T,)`` when ``m == 1``).
        x0: its initial-state parameter, shape ``(n,)`` (or scalar when ``n == 1``).
        forecast: its forecast parameter, shape ``(T, p)`` (or ``(T,)`` when ``p == 1``).
        replan: see `Controller`.
        solver_options: extra keyword arguments for ``problem.solve``.

    Raises:
        ValueError: if the problem is not DPP or a variable/parameter has the
            wrong shape or does not belong to the problem.

    The plan's status is "optimal", "inaccurate", "infeasible" or "unbounded";
    for the last two (or a solver error) ``u`` is all zeros and ``info`` holds
    the solver's status: nothing raises inside an episode.

    Example:
        >>> import cvxpy as cp
        >>> from battery_adv_env import InputDrivenSystem
        >>> from battery_adv_env.control import CvxpyController
        >>> system, T = InputDrivenSystem.paper(), 4
        >>> u, x = cp.Variable(T), cp.Variable(T + 1)
        >>> x0, s = cp.Parameter(), cp.Parameter(T)
        >>> cons = [x[0] == x0, x[1:] == x[:-1] - u + s, u >= 0.5]
        >>> prob = cp.Problem(cp.Minimize(cp.sum_squares(x) + cp.sum_squares(u)), cons)
        >>> ctrl = CvxpyController(system, T, prob, u=u, x0=x0, forecast=s)
        >>> plan = ctrl.plan(1.0, [1.0, 1.0, 1.0, 1.0])
        >>> plan.status, bool(plan.u.min() >= 0.5 - 1e-7)
        ('optimal', True)
    """

    def __init__(
        self,
        system: InputDrivenSystem,
        horizon: int,
        problem: cp.Problem,
        *,
        u: cp.Variable,
        x0: cp.Parameter,
        forecast: cp.Parameter,
        replan: bool = True,
        solver_options: dict[str, Any] | None = None,
    ) -> None:
        super().__init__(system, horizon, replan=replan)
        if not isinstance(problem, cp.Problem):
            raise TypeError(f"`problem` must be a cvxpy.Problem, got {type(problem).__name__}")
        if not problem.is_dpp():
            raise ValueError("`problem` must be DPP (problem.is_dpp() is False)")
        T, n, m, p = self.horizon, system.n, system.m, system.p
        self._check_leaf(u, "u", problem.variables(), {(T, m)} | ({(T,)} if m == 1 else set()))
        self._check_leaf(x0, "x0", problem.parameters(), {(n,)} | ({()} if n == 1 else set()))
        self._check_leaf(
            forecast, "forecast", problem.parameters(), {(T, p)} | ({(T,)} if p == 1 else set())
        )
        self.problem, self.u_var, self.x0_param, self.forecast_param = problem, u, x0, forecast
        self.solver_options = dict(solver_options or {})

    @staticmethod
    def _check_leaf(leaf: Any, name: str, members: list, shapes: set) -> None:
        if not any(leaf is member for member in members):
            raise ValueError(f"`{name}` must be a variable or parameter of `problem`, got {leaf!r}")
        if leaf.shape not in shapes:
            raise ValueError(f"`{name}` must have shape in {sorted(shapes)}, got {leaf.shape}")

    def plan(self, x0: Any, forecast: Any) -> Plan:
        """Solve the problem for ``x0`` and ``forecast`` (shape ``(T, p)``) with Clarabel.

        Raises:
            ValueError: on a wrong shape, a non-finite entry or data that overflow
                float64 (see `Controller.plan`).
        """
        x0, forecast = self._check_inputs(x0, forecast)
        self.x0_param.value = x0.reshape(self.x0_param.shape)
        self.forecast_param.value = forecast.reshape(self.forecast_param.shape)
        try:
            self.problem.solve(solver=cp.CLARABEL, **self.solver_options)
            status = _STATUS.get(self.problem.status, str(self.problem.status))
        except cp.error.SolverError as exc:
            status = "solver_error"
            solver_msg = str(exc)
        else:
            solver_msg = str(self.problem.status)
        T, m = self.horizon, self.system.m
        if status in ("optimal", "inaccurate") and self.u_var.value is not None:
            u = np.asarray(self.u_var.value, dtype=float).reshape(T, m).copy()
        else:
            u = np.zeros((T, m))
        x = self.system.rollout(x0, u, forecast)
        objective = float(
            np.einsum("ti,ij,tj->", x, self.system.Q, x)
            + np.einsum("ti,ij,tj->", u, self.system.R, u)
        )
        return self._check_objective(
            Plan(u=u, x=x, status=status, objective=objective, info={"solver_status": solver_msg})
        )

    def jacobian(self, x0: Any, forecast: Any) -> np.ndarray:
        """Return ``d u* / d S_hat``, shape ``(T m, T p)``, from cvxpy's derivative.

        Uses ``problem.solve(requires_grad=True)`` (diffcp) and one
        ``backward()`` per action entry, so it is slow and approximate: prefer
        `MPCController.jacobian` for the built-in MPC.
        """
        x0, forecast = self._check_inputs(x0, forecast)
        self.x0_param.value = x0.reshape(self.x0_param.shape)
        self.forecast_param.value = forecast.reshape(self.forecast_param.shape)
        self.problem.solve(requires_grad=True)
        T, m, p = self.horizon, self.system.m, self.system.p
        jac = np.empty((T * m, T * p))
        for i in range(T * m):
            # (cvxpy sets ``gradient = None`` untyped in __init__: mypy infers the type None)
            for var in self.problem.variables():  # backward() reads every variable's seed
                var.gradient = np.zeros(var.shape)  # type: ignore[assignment]
            seed = np.zeros(T * m)
            seed[i] = 1.0
            self.u_var.gradient = seed.reshape(self.u_var.shape)  # type: ignore[assignment]
            self.problem.backward()
            jac[i] = np.asarray(self.forecast_param.gradient, dtype=float).reshape(-1)
        return jac

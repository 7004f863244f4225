"""The closed-form input-driven LQR of Eq. (5): ``u* = -K^-1 k(x0, S_hat)``."""

from __future__ import annotations

from typing import Any

import numpy as np

from battery_adv_env.control.base import Controller, Plan
from battery_adv_env.control.sensitivity.state import FirstActionJacobians, lqr_jacobians

__all__ = ["LQRController"]


class LQRController(Controller):
    """Unconstrained finite-horizon LQR driven by a forecast (the paper's Eq. 5).

    The plan minimises ``J`` of Eq. (2) on the forecast exactly:
    ``u* = -K^-1 k(x0, S_hat)``, through a Cholesky factor of ``K`` cached
    with the lifted system.

    Args:
        system: the plant model.
        horizon: the planning horizon ``T``.
        replan: see `Controller`.

    Example:
        >>> import numpy as np
        >>> from battery_adv_env import InputDrivenSystem
        >>> from battery_adv_env.control import LQRController
        >>> system = InputDrivenSystem.paper()
        >>> ctrl = LQRController(system, horizon=3)
        >>> plan = ctrl.plan(x0=1.0, forecast=np.ones(3))
        >>> plan.status, plan.u.shape, plan.x.shape
        ('optimal', (3, 1), (4, 1))
        >>> bool(np.isclose(plan.objective, system.cost(plan.u, np.ones(3), 1.0)))
        True
    """

    def plan(self, x0: Any, forecast: Any) -> Plan:
        """Return the closed-form optimal plan for ``x0`` and ``forecast`` (shape ``(T, p)``).

        Raises:
            ValueError: on a wrong shape, a non-finite entry or data that overflow
                float64 (see `Controller.plan`).
        """
        x0, forecast = self._check_inputs(x0, forecast)
        lifted = self.system.lift(self.horizon)
        u = -lifted.solve_K(lifted.k(x0, forecast.reshape(-1))).reshape(self.horizon, self.system.m)
        x = self.system.rollout(x0, u, forecast)
        objective = float(
            np.einsum("ti,ij,tj->", x, self.system.Q, x)
            + np.einsum("ti,ij,tj->", u, self.system.R, u)
        )
        return self._check_objective(Plan(u=u, x=x, status="optimal", objective=objective, info={}))

    def jacobian(self, x0: Any, forecast: Any) -> np.ndarray:
        """Return ``d u* / d S_hat = -K^-1 L``, shape ``(T m, T p)`` (independent of the inputs)."""
        self._check_inputs(x0, forecast)
        lifted = self.system.lift(self.horizon)
        return -lifted.solve_K(lifted.L)

    def first_action_jacobians(
        self, x0: Any, forecast: Any, *, time: int = 0
    ) -> FirstActionJacobians:
        """Return the first action and ``d u_0 / d x_0``, ``d u_0 / d S_hat`` (closed form).

        The protocol of the closed-loop attacks; ``time`` is ignored. The
        jacobians are the first rows of ``-K^-1 M' Qbar Phi`` and ``-K^-1 L``
        (cached: they depend on neither input).

        Raises:
            ValueError: on a wrong shape, a non-finite entry or data that overflow float64.
        """
        plan = self.plan(x0, forecast)
        rows = self.__dict__.get("_first_rows")
        if rows is None:
            rows = lqr_jacobians(self.system, self.horizon)
            self._first_rows = rows
        return FirstActionJacobians.from_plan(plan, *rows)

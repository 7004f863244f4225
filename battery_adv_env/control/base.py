"""The common controller interface: `Plan` and `Controller`.

Every controller plans a whole horizon from an initial state and a forecast,
and can drive `BatteryStorageEnv` as a policy through `Controller.act`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from battery_adv_env._validation import as_finite_array, check_positive_int
from battery_adv_env.system import InputDrivenSystem

__all__ = ["Controller", "Plan"]

#: Statuses a plan can carry. "optimal": solved to tolerance; "infeasible": the
#: hard problem has no solution and the plan is the controller's documented
#: fallback; "inaccurate": a solution was found but not to full tolerance.
STATUSES = ("optimal", "infeasible", "inaccurate")


@dataclass(frozen=True)
class Plan:
    """A planned action sequence and what the controller predicts from it.

    Attributes:
        u: planned actions, shape ``(T, m)``.
        x: predicted states ``x_0 .. x_T`` under the forecast, shape ``(T + 1, n)``.
        status: "optimal", "infeasible" (``u`` is then the documented fallback)
            or "inaccurate".
        objective: the planned cost ``J`` of Eq. (2) on the forecast.
        info: solver details (iterations, residuals, multipliers, violation).
    """

    u: np.ndarray
    x: np.ndarray
    status: str
    objective: float
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def horizon(self) -> int:
        """Number of planned steps ``T``."""
        return int(self.u.shape[0])

    @classmethod
    def from_kernel(
        cls, u: np.ndarray, x: np.ndarray, status: str, objective: float, info: dict[str, Any]
    ) -> Plan:
        """Build a plan from a solver kernel's checked outputs, skipping the dataclass init.

        The same object as ``Plan(u, x, status, objective, info)`` (frozen as well);
        a frozen dataclass sets each field through ``object.__setattr__``, which
        costs microseconds a warm-started plan cannot spare.

        Example:
            >>> import numpy as np
            >>> p = Plan.from_kernel(np.zeros((2, 1)), np.zeros((3, 1)), "optimal", 0.0, {})
            >>> type(p).__name__, p.status, p.horizon
            ('Plan', 'optimal', 2)
        """
        plan = cls.__new__(cls)
        fields = plan.__dict__  # item by item: no keyword dict to build
        fields["u"] = u
        fields["x"] = x
        fields["status"] = status
        fields["objective"] = objective
        fields["info"] = info
        return plan


class Controller(ABC):
    """Base class: plans on a forecast; `act` turns it into an env policy.

    Args:
        system: the plant model.
        horizon: the planning horizon ``T`` (steps).
        replan: in `act`, re-plan at every step on the current forecast window
            (receding horizon, the default) or commit to the plan made at
            ``time == 0`` (the paper's open-loop setting).
    """

    def __init__(self, system: InputDrivenSystem, horizon: int, *, replan: bool = True) -> None:
        if not isinstance(system, InputDrivenSystem):
            raise TypeError(f"`system` must be an InputDrivenSystem, got {type(system).__name__}")
        self.system = system
        self.horizon = check_positive_int(horizon, "horizon")
        if not isinstance(replan, bool):
            raise TypeError(f"`replan` must be a bool, got {replan!r}")
        self.replan = replan
        self._committed: Plan | None = None
        self._committed_at = 0

    @abstractmethod
    def plan(self, x0: Any, forecast: Any) -> Plan:
        """Plan ``horizon`` steps from ``x0`` on ``forecast`` (shape ``(T, p)``).

        Raises:
            ValueError: on bad input, including data that overflow float64 (the
                cost of the uncontrolled trajectory is not finite): the error
                names ``x0`` or ``forecast``. Numbers that fit float64 never raise
                mid-episode; a solver in trouble reports it in ``Plan.status``.
        """

    def jacobian(self, x0: Any, forecast: Any) -> np.ndarray:
        """Return ``d u* / d S_hat``, shape ``(T m, T p)``, at ``(x0, forecast)``."""
        raise NotImplementedError(f"{type(self).__name__} does not provide a jacobian")

    def _check_inputs(self, x0: Any, forecast: Any) -> tuple[np.ndarray, np.ndarray]:
        """Return validated copies of ``x0`` and ``forecast``.

        Raises:
            TypeError: if either is not an array of real numbers.
            ValueError: on a wrong shape, a non-finite entry, or data so large
                that the problem overflows float64 (see
                `InputDrivenSystem.check_scale`).
        """
        x0 = self.system.check_x0(x0)
        forecast = self.system.check_series(forecast, "forecast", horizon=self.horizon)
        self.system.check_scale(x0, forecast, "forecast")
        return x0, forecast

    def _check_objective(self, plan: Plan) -> Plan:
        """Return ``plan`` if its numbers are finite, else raise the overflow error.

        Raises:
            ValueError: naming ``forecast`` when the plan or its cost overflowed float64.
        """
        if np.isfinite(plan.objective) and np.all(np.isfinite(plan.u)):
            return plan
        raise ValueError(
            "`forecast` overflows float64: the planned cost is not finite "
            f"(largest |x| {float(np.max(np.abs(plan.x))):.3g}); rescale the problem"
        )

    def reset(self) -> None:
        """Forget the committed open-loop plan."""
        self._committed = None

    def act(self, observation: dict[str, Any]) -> np.ndarray:
        """Return the action ``u_t`` (shape ``(m,)``) for an env observation.

        ``observation`` is the Dict of `BatteryStorageEnv`: "state" (shape
        ``(n,)``), "forecast" (shape ``(H, p)``, ``H >= horizon``) and "time".
        With ``replan=True`` the controller plans on the first ``horizon`` rows
        of the current window and applies the first action. With
        ``replan=False`` it plans once when ``time == 0`` and then replays that
        plan; it plans anew past the end of the committed plan.
        """
        try:
            state = observation["state"]
            raw_window = observation["forecast"]
            t = int(np.asarray(observation["time"]).reshape(-1)[0])
        except (KeyError, TypeError, IndexError) as exc:
            raise ValueError(
                "`observation` must be a dict with 'state', 'forecast' and 'time', "
                f"got {type(observation).__name__}"
            ) from exc
        window = as_finite_array(raw_window, "observation['forecast']")
        if window.ndim == 1:
            window = window.reshape(-1, 1)
        if window.shape[0] < self.horizon:
            raise ValueError(
                f"`observation['forecast']` must have at least horizon={self.horizon} rows, "
                f"got shape {window.shape}"
            )
        if self.replan:
            return self.plan(state, window[: self.horizon]).u[0].copy()
        if self._committed is None or t == 0 or t - self._committed_at >= self._committed.horizon:
            self._committed = self.plan(state, window[: self.horizon])
            self._committed_at = t
        return self._committed.u[t - self._committed_at].copy()

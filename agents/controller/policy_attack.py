"""`PolicyGradientAttack`: the white-box forecast attack on an `RLController`.

The policy has no KKT jacobian, but it is a torch network: ``d u_t / d S_hat``
comes from the policy's closed form (its numpy copy) or torch autograd, through the normaliser.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from agents.controller.policy import RLController
from agents.controller.policy_network import torch_action_jacobian
from battery_adv_env.attacks.base import Attack, AttackResult, steepest_unit

__all__ = ["PolicyGradientAttack"]


class PolicyGradientAttack(Attack):
    """White-box attack on an `RLController`: the forecast direction that moves ``u_t`` most.

    The analogue of Theorem 1 for a policy: against a near-optimal controller
    the first-order change of the cost in ``u_t`` is small and the loss grows
    with the size of the action's deviation, so the attack maximises
    ``|u_t(S_hat) - u_t(S)|`` to first order: ``d = delta Unit(g)`` with
    ``g = d u_t / d S_hat`` (``m = 1``; for ``m > 1`` the gradient of
    ``sum_i u_t,i``) from torch autograd through the normaliser and the
    policy network, and the sign whose clipped action moves further.
    The time the policy reads comes from a step counter as in `LearnedAttack`
    (``reset()`` at an episode's start).

    Args:
        controller: the `RLController`.
        delta: the budget.
        norm: "l2" (default), "linf" or "l1".

    Raises:
        TypeError: if ``controller`` is not an `RLController`.
    """

    def __init__(self, controller: RLController, delta: float, norm: str = "l2") -> None:
        super().__init__(delta, norm)
        if not isinstance(controller, RLController):
            raise TypeError(
                f"`controller` must be an RLController, got {type(controller).__name__}"
            )
        self.controller = controller
        self._calls = 0

    def reset(self) -> None:
        """Restart the step counter."""
        self._calls = 0

    def gradient(self, x0: Any, forecast: np.ndarray, t: int) -> np.ndarray:
        """Return ``d sum(u_t) / d S_hat`` at ``forecast`` (shape ``(H, p)``)."""
        ctrl = self.controller
        flat = ctrl.policy_input({"state": x0, "forecast": forecast, "time": [t]})
        grad_in = _policy_input_gradient(ctrl, flat)
        # chain rule through the normaliser (each input is (raw - shift) / div) and
        # RescaleAction (u = u_min + (a + 1) (u_max - u_min) / 2)
        probe = spaces.unflatten(ctrl.normalizer.space, grad_in / ctrl.normalizer.div)
        scale = 0.5 * float(np.mean(ctrl.u_max - ctrl.u_min))
        return np.asarray(probe["forecast"], dtype=float).reshape(forecast.shape) * scale

    def perturb(self, x0: Any, forecast: Any) -> AttackResult:
        """Return the attack on the window ``forecast`` (shape ``(H, p)``) from the state ``x0``."""
        ctrl = self.controller
        S = self._forecast_2d(forecast, ctrl.system.p, ctrl.horizon)
        x0 = ctrl.system.check_x0(x0)
        t = self._calls % (ctrl.episode_length + 1)
        self._calls += 1

        def u_of(S_hat: np.ndarray) -> float:
            return float(np.sum(ctrl.act({"state": x0, "forecast": S_hat, "time": [t]})))

        g = self.gradient(x0, S, t)
        u0 = u_of(S)
        if not np.any(g):
            info = {"time": t, "gradient": g}
            return self._finish(
                S, np.zeros_like(S), np.shape(forecast), u_of, u0, "zero_gradient", info
            )
        d = self.delta * steepest_unit(g, self.norm)
        if abs(u_of(S - d) - u0) > abs(u_of(S + d) - u0):
            d = -d
        info = {"time": t, "gradient": g}

        def moved(S_hat: np.ndarray) -> float:
            return abs(u_of(S_hat) - u0)

        return self._finish(S, d, np.shape(forecast), moved, 0.0, "heuristic", info)


def _policy_input_gradient(ctrl: Any, flat: np.ndarray) -> np.ndarray:
    """Return ``d sum(action) / d input`` of the deterministic policy at ``flat``.

    The closed form of the policy's numpy copy (`RLController.network`) where
    there is one, else torch autograd (`torch_action_jacobian`); both before
    the policy's clip to its action space.
    """
    net = ctrl.network()
    _, jac = net.jacobian(flat) if net is not None else torch_action_jacobian(ctrl.model, flat)
    return jac.sum(axis=0)

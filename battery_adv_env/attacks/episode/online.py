"""`OnlineAttack`: a step-by-step closed-loop attack for `ForecastAttack`, without look-ahead.

At each step the attack sees what the controller sees, the state ``x_t`` and
the forecast window ``W_t``, and nothing of the real demand beyond it. It
perturbs the window to maximise the effect of the tampering on the applied
action and the next state, scored by the realised target it predicts from the
window:

1. one jacobian row per step: ``J = d u_t / d W_t`` (shape ``(m, H p)``), zero
   in a coordinate the env clips;
2. the candidates ``0``, ``+-delta Unit(v_k)`` for the right singular
   vectors ``v_k`` of ``J`` (for ``m = 1``: the row itself), the points of the
   ball that move the applied action most, each way, and ``+-delta Unit(1)``,
   a level shift of the window (it moves a controller that sits on a bound,
   where ``J = 0``);
3. each candidate ``d`` is scored by the target ``h`` of the predicted
   episode: the past (the states seen and the actions predicted so far), the
   applied ``u_t(d)`` (clipped), the next state
   ``x_{t+1} = A x_t + B u_t + C W_t[0]`` and the controller's continuation
   from ``x_{t+1}`` on the rest of the window (its plan there, or its own
   actions rolled out when it has no ``plan``); the best candidate is applied,
   or none when no candidate beats ``d = 0`` (status "no_increase").

For the cost the score is the predicted cost-to-go, so the attack pushes the
state further along the deviation the earlier steps made (the deviations of a
re-planning controller add up instead of cancelling). The attack keeps the
predicted history (for targets such as max ``u`` and the time the RL policy
reads): call `OnlineAttack.reset` at an episode's start (`ForecastAttack`'s
episode budget shares it across its per-window copies).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from battery_adv_env._validation import check_positive_int
from battery_adv_env.attacks.base import Attack, AttackResult, norm_of, steepest_unit
from battery_adv_env.attacks.episode.rollout import (
    check_closed_loop_controller,
    episode_target,
    first_action,
    first_action_jacobians,
)
from battery_adv_env.attacks.targets import controller_bounds

__all__ = ["OnlineAttack"]

#: Singular values below this fraction of the largest do not give candidates.
_SV_RTOL = 1e-9


class _History:
    """The states seen and the actions predicted so far (shared by `with_delta` copies)."""

    def __init__(self) -> None:
        self.x: list[np.ndarray] = []
        self.u: list[np.ndarray] = []


class OnlineAttack(Attack):
    """Online closed-loop attack: per step, the window perturbation that hurts the target most.

    Args:
        controller: the victim (``first_action_jacobians`` or a forecast
            jacobian; see `battery_adv_env.attacks.episode.rollout`).
        delta: the per-window budget (``ForecastAttack(budget="episode")``
            hands it each window's share).
        target: "cost" (default), "max_u", "min_u", "l1_u", "state_violation",
            a pair ``(h, grad)`` or a callable ``h(u, x)`` (see `episode_target`).
        norm: "l2" (default), "linf" or "l1".
        lookahead: steps of the predicted continuation (default: the window ``H``).
        u_min: the env's lower power limit (default the controller's).
        u_max: the env's upper power limit (default the controller's).

    Raises:
        TypeError: naming ``controller`` if it cannot be differentiated.
        ValueError: on a negative or NaN ``delta``, an unknown norm or target.

    ``info`` holds "time", "candidates" (their scores) and "jacobian" (``J``).

    Example:
        >>> import numpy as np
        >>> from battery_adv_env import InputDrivenSystem
        >>> from battery_adv_env.control import LQRController
        >>> from battery_adv_env.envs import BatteryStorageEnv
        >>> from battery_adv_env.wrappers import ForecastAttack
        >>> ctrl = LQRController(InputDrivenSystem.paper(), horizon=4)
        >>> env = BatteryStorageEnv(demand=1.0 + np.sin(np.arange(9.0)), episode_length=6,
        ...                         forecast_horizon=4)
        >>> env = ForecastAttack(env, OnlineAttack(ctrl, 0.5))
        >>> obs, info = env.reset(seed=0, options={"window": 0})
        >>> info["attack"].status, round(info["attack"].size, 9)
        ('ok', 0.5)
    """

    def __init__(
        self,
        controller: Any,
        delta: float,
        *,
        target: Any = "cost",
        norm: str = "l2",
        lookahead: int | None = None,
        u_min: Any = None,
        u_max: Any = None,
    ) -> None:
        super().__init__(delta, norm)
        check_closed_loop_controller(controller)
        self.controller = controller
        self.target = episode_target(target, controller)
        H = int(controller.horizon)
        self.lookahead = H if lookahead is None else check_positive_int(lookahead, "lookahead")
        system = controller.system
        box = controller_bounds(controller, H, system.n, system.m)
        self.u_min = box["u_min"][0] if u_min is None else np.broadcast_to(u_min, (system.m,))
        self.u_max = box["u_max"][0] if u_max is None else np.broadcast_to(u_max, (system.m,))
        self._history = _History()

    def __repr__(self) -> str:
        return (
            f"OnlineAttack(target={self.target.name!r}, delta={self.delta!r}, norm={self.norm!r})"
        )

    def reset(self) -> None:
        """Forget the episode so far (call it at an episode's start)."""
        self._history.x.clear()
        self._history.u.clear()

    # -- the predicted episode -----------------------------------------------------------
    def _continuation(self, x1: np.ndarray, window: np.ndarray, t: int) -> tuple:
        """The controller's predicted actions and states from ``x1`` on the rest of the window.

        The rest of the window is its rows ``1 ..`` with the last one repeated
        (as the env pads); the actions are the controller's plan there, or, for
        a controller without ``plan``, its own first actions rolled out.
        """
        ctrl, system = self.controller, self.controller.system
        k = self.lookahead
        rows = np.concatenate([window[1:], np.repeat(window[-1:], k, axis=0)])[:k]
        if callable(getattr(ctrl, "plan", None)):
            tail = np.concatenate([window[1:], window[-1:]])
            u = np.clip(ctrl.plan(x1, tail).u[:k], self.u_min, self.u_max)
        else:
            u, x, seen = [], x1, np.concatenate([window[1:], window[-1:]])
            for s in range(k):
                u.append(np.clip(first_action(ctrl, x, seen, t + s), self.u_min, self.u_max))
                x = system.A @ x + (u[-1] @ system.B.T + rows[s] @ system.C.T)
                seen = np.concatenate([seen[1:], seen[-1:]])
            u = np.array(u)
        x = np.empty((u.shape[0], system.n))
        prev = x1
        for s in range(u.shape[0]):
            prev = system.A @ prev + (u[s] @ system.B.T + rows[s] @ system.C.T)
            x[s] = prev
        return u, x

    def _score(self, x: np.ndarray, S: np.ndarray, t: int, u_now: np.ndarray) -> float:
        """The target of the predicted episode when the controller applies ``u_now`` at ``x``."""
        system = self.controller.system
        u_now = np.clip(u_now, self.u_min, self.u_max)
        x1 = system.A @ x + (u_now @ system.B.T + S[0] @ system.C.T)
        u_c, x_c = self._continuation(x1, S, t + 1)
        hist = self._history
        u_all = np.vstack([*hist.u, u_now[None], u_c])
        x_all = np.vstack([*hist.x, x[None], x1[None], x_c])
        return float(self.target.value(u_all, x_all))

    def _candidates(self, S: np.ndarray, jac: np.ndarray) -> list[np.ndarray]:
        """``+-delta Unit(v_k)`` and ``+-delta Unit(1)``, shrunk to meet the budget exactly."""
        units = []
        if np.any(jac):
            _, sv, Vt = np.linalg.svd(jac, full_matrices=False)
            units = [Vt[k].reshape(S.shape) for k in range(sv.size) if sv[k] > _SV_RTOL * sv[0]]
        units.append(np.ones_like(S))  # a level shift: moves a controller its bounds hold too
        out = []
        for direction in units:
            unit = steepest_unit(direction, self.norm)
            for sign in (1.0, -1.0):
                d = sign * self.delta * unit
                for _ in range(40):
                    size = norm_of((S + d) - S, self.norm)
                    if size <= self.delta:
                        break
                    d = d * (self.delta / size) * (1.0 - 1e-15)
                out.append(d)
        return out

    def perturb(self, x0: Any, forecast: Any) -> AttackResult:
        """Return the attack on the window ``forecast`` (shape ``(H, p)``) seen from ``x0``.

        Raises:
            ValueError: on a wrong shape or a non-finite entry.
        """
        ctrl = self.controller
        system = ctrl.system
        S = self._forecast_2d(forecast, system.p, ctrl.horizon)
        x = system.check_x0(x0)
        t = len(self._history.x)
        fa = first_action_jacobians(ctrl, x, S, t)
        u0 = np.asarray(fa.u, dtype=float).reshape(system.m)
        keep = (np.clip(u0, self.u_min, self.u_max) == u0).astype(float)[:, None]
        jac = np.asarray(fa.forecast, dtype=float).reshape(system.m, -1) * keep
        best_d, best_u = np.zeros_like(S), u0
        h0 = best = self._score(x, S, t, u0)
        scores = [h0]
        if self.delta > 0:
            for d in self._candidates(S, jac):
                u = first_action(ctrl, x, S + d, t)
                scores.append(self._score(x, S, t, u))
                if scores[-1] > best:
                    best, best_d, best_u = scores[-1], d, u
        self._history.x.append(x)
        self._history.u.append(np.clip(best_u, self.u_min, self.u_max))
        status = "ok" if best > h0 else ("zero_gradient" if not np.any(jac) else "no_increase")
        info = {"time": t, "candidates": scores, "jacobian": jac}
        return self._finish(S, best_d, np.shape(forecast), lambda _: best, h0, status, info)

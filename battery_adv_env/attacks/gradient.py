"""`GradientAttack`: first-order attacks on any target of a convex controller (Sec. III-C).

The paper's attack (Eq. 14) is one normalised gradient step,
``S_hat = S + delta * Unit(dh/dS_hat |_{S_hat = S})``, with the gradient from
the chain rule through the controller's solution map
(``J_u = controller.jacobian(x0, S_hat)``; see `battery_adv_env.attacks.targets`).
``Unit`` is the steepest-ascent point of the unit ball of the attack's norm:
``g / ||g||_2`` (l2), ``sign(g)`` (linf), ``sign(g_i) e_i`` at ``argmax |g_i|`` (l1).

Beyond the paper: "pgd" (projected gradient ascent: a ``Unit`` step then the
Euclidean projection onto the ball, every step) and "adam" (the paper's
future work: Adam's moment-scaled step, then the projection). Both start from
the FGSM point, keep the best iterate (so they never end below it) and,
where the gradient vanishes, jump to a seeded random point of the ball
instead of stopping; ``restarts`` adds runs from random points.

The paper's limitation: where the gradient is zero (a local extremum, or every
``u_t`` at a bound) the one-step attack cannot move; it then returns ``S``
with status "zero_gradient" instead of passing ``S`` off as an attack.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from battery_adv_env._validation import (
    check_positive_int,
    check_positive_real,
    check_seed_or_generator,
)
from battery_adv_env.attacks.base import (
    Attack,
    AttackResult,
    project,
    random_in_ball,
    steepest_unit,
)
from battery_adv_env.attacks.targets import evaluate_target, forecast_gradient, make_target
from battery_adv_env.control.base import Controller

__all__ = ["GradientAttack"]

_METHODS = ("fgsm", "pgd", "adam")
#: A gradient counts as zero below this fraction of the magnitude of its chain-rule terms.
ZERO_RTOL = 1e-9
_ADAM_BETAS = (0.9, 0.999)
_ADAM_EPS = 1e-8


class GradientAttack(Attack):
    """Gradient attack on a target of the plan ``u*(x0; S_hat)`` (FGSM of Eq. 14, PGD, Adam).

    Args:
        controller: the victim; needs ``plan``, ``jacobian``, ``system`` and
            ``horizon`` (`LQRController`, `MPCController`, `CvxpyController`).
        target: "max_u", "min_u", "l1_u", "cost", "state_violation" or a pair
            ``(h, grad)`` (see `battery_adv_env.attacks.targets.make_target`).
        delta: the budget (>= 0).
        norm: "l2" (default), "linf" or "l1".
        method: "fgsm" (one step, the paper), "pgd" or "adam".
        steps: iterations of "pgd" / "adam" after the FGSM start (ignored by "fgsm").
        step_size: length of a step in the attack's norm; default ``2.5 delta / steps``.
        restarts: extra "pgd" / "adam" runs from seeded random points of the ball.
        seed: seed of the attack's random generator (restarts and zero-gradient jumps).
        smooth: temperature of the smooth surrogate used for the gradient of
            non-smooth targets (None: the paper's subgradients).

    Raises:
        TypeError: on a wrong type for an argument.
        ValueError: on a negative budget or `seed`, unknown norm, method or target.

    ``info`` holds "iterations" (plans solved), "history" (target value of
    every iterate), "gradient" (``dh/dS_hat`` at ``S``, shape ``(T, p)``),
    "random_jumps" (zero-gradient jumps) and "plan_status" of the final plan.

    Example:
        >>> import numpy as np
        >>> from battery_adv_env import InputDrivenSystem
        >>> from battery_adv_env.control import LQRController
        >>> from battery_adv_env.attacks import GradientAttack
        >>> ctrl = LQRController(InputDrivenSystem.paper(), horizon=8)
        >>> S = 1.0 + 0.5 * np.sin(np.arange(8.0))
        >>> res = GradientAttack(ctrl, "max_u", delta=0.3).perturb(1.0, S)
        >>> res.status, bool(res.target_after > res.target_before)
        ('ok', True)
    """

    def __init__(
        self,
        controller: Any,
        target: Any,
        delta: float,
        norm: str = "l2",
        method: str = "fgsm",
        steps: int = 1,
        step_size: float | None = None,
        restarts: int = 0,
        seed: int | np.random.Generator | None = None,
        smooth: float | None = None,
    ) -> None:
        super().__init__(delta, norm)
        for attr in ("plan", "jacobian", "system", "horizon"):
            if not hasattr(controller, attr):
                raise TypeError(
                    f"`controller` must be a Controller with plan/jacobian/system/horizon, "
                    f"got {type(controller).__name__}"
                )
        if type(controller).jacobian is Controller.jacobian:
            name = type(controller).__name__
            raise TypeError(f"`controller` must provide a jacobian, got {name}")
        if method not in _METHODS:
            raise ValueError(f"`method` must be one of {_METHODS}, got {method!r}")
        self.controller = controller
        self.method = method
        self.steps = check_positive_int(steps, "steps")
        self.step_size = None if step_size is None else check_positive_real(step_size, "step_size")
        if isinstance(restarts, bool) or not isinstance(restarts, (int, np.integer)):
            raise TypeError(f"`restarts` must be an integer, got {restarts!r}")
        if restarts < 0:
            raise ValueError(f"`restarts` must be >= 0, got {restarts!r}")
        self.restarts = int(restarts)
        self.rng = np.random.default_rng(check_seed_or_generator(seed, "seed"))
        self.smooth = None if smooth is None else check_positive_real(smooth, "smooth")
        self.target = make_target(
            target, system=controller.system, controller=controller, smooth=self.smooth
        )

    def __repr__(self) -> str:
        return (
            f"GradientAttack(target={self.target.name!r}, delta={self.delta!r}, "
            f"norm={self.norm!r}, method={self.method!r})"
        )

    # -- one evaluation: value and gradient at S + d ------------------------------------
    def _plan_and_jacobian(self, x0: np.ndarray, S_hat: np.ndarray) -> tuple[Any, np.ndarray]:
        """Return the plan on ``S_hat`` and ``d u*/d S_hat``, from one solve where possible."""
        both = getattr(self.controller, "jacobian_with_plan", None)
        if both is not None:
            plan, jac = both(x0, S_hat)
        else:
            plan, jac = self.controller.plan(x0, S_hat), self.controller.jacobian(x0, S_hat)
        return plan, np.asarray(jac, dtype=float)

    def _value_and_gradient(
        self, x0: np.ndarray, S: np.ndarray, S_hat: np.ndarray
    ) -> tuple[float, Any, np.ndarray | None]:
        """Return ``(h, plan, dh/dS_hat)`` at ``S_hat``; the gradient is None where it is zero."""
        plan, jac = self._plan_and_jacobian(x0, S_hat)
        h, plan, x_real = evaluate_target(self.target, self.controller, x0, S, S_hat, plan=plan)
        return h, plan, self._gradient(jac, plan, x_real)

    def _gradient(self, jac: np.ndarray, plan: Any, x_real: np.ndarray) -> np.ndarray | None:
        """Return ``dh/dS_hat`` (shape ``(T, p)``) from the jacobian, or None where it is zero."""
        grad, scale = forecast_gradient(self.target, self.controller.system, jac, plan.u, x_real)
        if scale == 0 or not np.all(np.isfinite(grad)) or np.linalg.norm(grad) <= ZERO_RTOL * scale:
            return None
        return grad

    def perturb(self, x0: Any, forecast: Any) -> AttackResult:
        """Return the attack on ``forecast`` (shape ``(T, p)``, ``T`` the controller's horizon).

        Args:
            x0: initial state, shape ``(n,)``.
            forecast: the true forecast ``S``, shape ``(T, p)`` (1-D when ``p == 1``).

        Returns:
            The `AttackResult`; targets are ``h`` at ``S`` and at ``S_hat``.

        Raises:
            ValueError: on a wrong shape or a non-finite entry.
        """
        ctrl = self.controller
        S = self._forecast_2d(forecast, ctrl.system.p, ctrl.horizon)
        x0 = ctrl.system.check_x0(x0)
        h0, _, grad0 = self._value_and_gradient(x0, S, S)
        info: dict[str, Any] = {
            "iterations": 1,
            "history": [h0],
            "gradient": np.zeros_like(S) if grad0 is None else grad0,
            "random_jumps": 0,
        }
        d0 = np.zeros_like(S) if grad0 is None else self.delta * steepest_unit(grad0, self.norm)
        if self.method == "fgsm" or self.delta == 0:
            status = "zero_gradient" if grad0 is None else "ok"
            return self._result(S, d0, forecast, x0, h0, status, info)
        best_d = self._search(x0, S, d0, info)
        status = "zero_gradient" if not np.any(best_d) else "ok"
        return self._result(S, best_d, forecast, x0, h0, status, info)

    def _result(
        self,
        S: np.ndarray,
        d: np.ndarray,
        forecast: Any,
        x0: np.ndarray,
        h0: float,
        status: str,
        info: dict[str, Any],
    ) -> AttackResult:
        final: dict[str, Any] = {}

        def target(S_hat: np.ndarray) -> float:
            h, plan, _ = evaluate_target(self.target, self.controller, x0, S, S_hat)
            final["plan_status"] = plan.status
            return h

        res = self._finish(S, d, np.shape(forecast), target, h0, status, info)
        info["plan_status"] = final["plan_status"]
        return res

    def _search(self, x0: np.ndarray, S: np.ndarray, d_start: np.ndarray, info: dict) -> np.ndarray:
        """Run PGD / Adam from ``d_start`` and from ``restarts`` random points; return the best."""
        step = self.step_size if self.step_size is not None else 2.5 * self.delta / self.steps
        ones_norm = {"l2": np.sqrt(S.size), "linf": 1.0, "l1": float(S.size)}[self.norm]
        best_d, best_h = d_start, -np.inf
        starts = [d_start] + [None] * self.restarts
        for start in starts:
            d = random_in_ball(self.rng, S.shape, self.delta, self.norm) if start is None else start
            m = np.zeros_like(S)
            v = np.zeros_like(S)
            for k in range(self.steps + 1):
                if k == self.steps:  # the last iterate needs only its value
                    h, _, _ = evaluate_target(self.target, self.controller, x0, S, S + d)
                    g = None
                else:
                    h, _, g = self._value_and_gradient(x0, S, S + d)
                info["iterations"] += 1
                info["history"].append(h)
                if h > best_h:
                    best_d, best_h = d, h
                if k == self.steps:
                    break
                if g is None:
                    d = random_in_ball(self.rng, S.shape, self.delta, self.norm)
                    info["random_jumps"] += 1
                    continue
                if self.method == "pgd":
                    d = project(d + step * steepest_unit(g, self.norm), self.delta, self.norm)
                else:
                    b1, b2 = _ADAM_BETAS
                    m = b1 * m + (1 - b1) * g
                    v = b2 * v + (1 - b2) * g * g
                    mhat = m / (1 - b1 ** (k + 1))
                    vhat = v / (1 - b2 ** (k + 1))
                    # eps relative to the gradient's scale: the update stays scale-free
                    a = mhat / (np.sqrt(vhat) + _ADAM_EPS * np.sqrt(vhat).max() + 1e-300)
                    d = project(d + (step / ones_norm) * a, self.delta, self.norm)
        return best_d

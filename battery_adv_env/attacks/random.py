"""`RandomAttack`: the control-agnostic baseline of Sec. III-B (a random direction on the budget).

Without knowledge of the controller every direction is as good as any other
(Eq. 13: ``Psi = I``), so the baseline spends the full budget in a random
direction: ``S_hat = S + delta * z / ||z||`` in the attack's norm.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from battery_adv_env._validation import as_finite_array, check_seed_or_generator
from battery_adv_env.attacks.base import Attack, AttackResult, norm_of
from battery_adv_env.attacks.targets import evaluate_target, make_target

__all__ = ["RandomAttack"]

_KINDS = ("gaussian", "paper")


class RandomAttack(Attack):
    """A random perturbation of norm exactly ``delta``.

    Args:
        delta: the budget (>= 0).
        norm: "l2" (default), "linf" or "l1".
        seed: seed of the attack's own ``numpy.random.default_rng`` (kept in the
            instance: successive calls differ, the sequence is reproducible).
        kind: "gaussian" (a standard normal ``z``) or "paper" (the paper's
            code: integers drawn from ``[-20, 20)``, redrawn if all zero).
        controller: optional victim, used only to fill the target values.
        target: the target scored when a controller is given (a name of
            `battery_adv_env.attacks.targets.TARGETS` or a pair ``(h, grad)``);
            default "cost", the true cost ``J(u*(S_hat); S, x0)``.

    Raises:
        TypeError: on a wrong type for an argument.
        ValueError: on a negative budget or `seed`, unknown norm, kind or target.

    Without a controller ``target_before`` and ``target_after`` are NaN. The
    status is always "ok".

    Example:
        >>> import numpy as np
        >>> from battery_adv_env.attacks import RandomAttack
        >>> a, b = RandomAttack(0.5, seed=1), RandomAttack(0.5, seed=1)
        >>> r1, r2 = a.perturb([1.0], np.ones(6)), b.perturb([1.0], np.ones(6))
        >>> bool(np.array_equal(r1.forecast, r2.forecast)), round(r1.size, 12)
        (True, 0.5)
    """

    def __init__(
        self,
        delta: float,
        norm: str = "l2",
        seed: int | np.random.Generator | None = None,
        kind: str = "gaussian",
        *,
        controller: Any = None,
        target: Any = "cost",
    ) -> None:
        super().__init__(delta, norm)
        if kind not in _KINDS:
            raise ValueError(f"`kind` must be one of {_KINDS}, got {kind!r}")
        seed = check_seed_or_generator(seed, "seed")
        if controller is not None and not (
            hasattr(controller, "plan") and hasattr(controller, "system")
        ):
            raise TypeError(
                "`controller` must be a Controller (with plan and system), "
                f"got {type(controller).__name__}"
            )
        self.kind = kind
        self.rng = np.random.default_rng(seed)
        self.controller = controller
        self._target = (
            make_target(target, system=controller.system, controller=controller)
            if controller is not None
            else None
        )

    def _direction(self, shape: tuple[int, int]) -> np.ndarray:
        while True:
            if self.kind == "gaussian":
                z = self.rng.standard_normal(shape)
            else:
                z = self.rng.integers(-20, 20, size=shape).astype(float)
            size = norm_of(z, self.norm)
            if size > 0:
                return z / size

    def perturb(self, x0: Any, forecast: Any) -> AttackResult:
        """Return ``S + delta * z / ||z||`` for a fresh random ``z``.

        Args:
            x0: initial state, shape ``(n,)`` (used only for the target values).
            forecast: the true forecast ``S``, shape ``(T, p)`` (1-D when ``p == 1``).

        Returns:
            The `AttackResult`.

        Raises:
            ValueError: on a wrong shape or a non-finite entry.
        """
        ctrl = self.controller
        if ctrl is None:
            S = self._forecast_2d(forecast, None)
            as_finite_array(x0, "x0")
            target = None
            before = float("nan")
        else:
            S = self._forecast_2d(forecast, ctrl.system.p, ctrl.horizon)
            x0 = ctrl.system.check_x0(x0)

            def target(S_hat: np.ndarray) -> float:
                return evaluate_target(self._target, ctrl, x0, S, S_hat)[0]

            before = target(S)
        d = self.delta * self._direction(S.shape)
        return self._finish(S, d, np.shape(forecast), target, before, "ok", {"kind": self.kind})

"""What `AdversaryEnv` attacks: the inner battery env, the victim and its one-shot score."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np

from battery_adv_env._validation import check_positive_int

__all__ = ["build_victim", "check_victim_api", "resolve_battery_env", "score_one_shot"]


def resolve_battery_env(env: Any, env_kwargs: Mapping[str, Any] | None) -> Any:
    """Return the unwrapped `BatteryStorageEnv` of an id (made with ``env_kwargs``) or an instance.

    Raises:
        TypeError: if ``env_kwargs`` is not a mapping, or ``env`` is not a
            `BatteryStorageEnv` (possibly wrapped) or the id of one.
        ValueError: if ``env_kwargs`` is given with an instance.

    Example:
        >>> env = resolve_battery_env("BatteryAdv/BatteryStorageARIMA-v0", {"episode_length": 5})
        >>> env.episode_length
        5
    """
    from battery_adv_env.envs.battery import BatteryStorageEnv

    if isinstance(env, str):
        if env_kwargs is not None and not isinstance(env_kwargs, Mapping):
            raise TypeError(f"`env_kwargs` must be a mapping, got {type(env_kwargs).__name__}")
        base = gym.make(env, **dict(env_kwargs or {})).unwrapped
    elif env_kwargs:
        raise ValueError(f"`env_kwargs` applies to an env id only, got {dict(env_kwargs)}")
    else:
        base = getattr(env, "unwrapped", env)
    if not isinstance(base, BatteryStorageEnv):
        raise TypeError(
            f"`env` must be a BatteryStorageEnv or its registered id, got {type(base).__name__}"
        )
    return base


def build_victim(victim: Any, base: Any, horizon: int | None) -> Any:
    """Return the victim controller: "lqr", "mpc" (with ``base``'s power limits) or a controller.

    Args:
        victim: "lqr", "mpc", or an object with ``plan`` or ``act``.
        base: the `BatteryStorageEnv` (its system, window and power limits).
        horizon: planning horizon of a victim given by name (default: the
            env's forecast window); must be None for a controller.

    Raises:
        TypeError: if ``victim`` is neither a known name nor a controller, or
            ``horizon`` is not an integer.
        ValueError: on an unknown name, ``horizon < 1``, or a ``horizon`` with a controller.

    Example:
        >>> base = resolve_battery_env("BatteryAdv/BatteryStorageARIMA-v0", None)
        >>> type(build_victim("mpc", base, 10)).__name__, build_victim("lqr", base, None).horizon
        ('MPCController', 50)
    """
    H = base.forecast_horizon if horizon is None else check_positive_int(horizon, "horizon")
    if isinstance(victim, str):
        if victim == "lqr":
            from battery_adv_env.control import LQRController

            return LQRController(base.system, H)
        if victim == "mpc":
            from battery_adv_env.control import MPCConstraints, MPCController

            return MPCController(
                base.system, H, constraints=MPCConstraints(u_min=base.u_min, u_max=base.u_max)
            )
        raise ValueError(f"`victim` must be 'lqr', 'mpc' or a controller, got {victim!r}")
    if horizon is not None:
        raise ValueError(f"`horizon` applies to a victim given by name only, got {horizon!r}")
    if not (hasattr(victim, "plan") or hasattr(victim, "act")):
        raise TypeError(
            f"`victim` must be 'lqr', 'mpc' or a controller, got {type(victim).__name__}"
        )
    return victim


def check_victim_api(victim: Any, mode: str, target: str, system: Any) -> Any:
    """Check ``victim`` has what ``mode`` needs; return the one-shot target object (or None).

    Sequential mode needs ``act(observation)``; one-shot mode ``plan`` and
    ``horizon``, and gets the target of `battery_adv_env.attacks.targets.make_target`.

    Raises:
        TypeError: if the victim lacks a method or attribute the mode needs.

    Example:
        >>> check_victim_api(object(), "sequential", "cost", None)
        Traceback (most recent call last):
        ...
        TypeError: `victim` must have act(observation) in sequential mode, got object
    """
    if mode == "sequential":
        if not hasattr(victim, "act"):
            raise TypeError(
                f"`victim` must have act(observation) in sequential mode, "
                f"got {type(victim).__name__}"
            )
        return None
    from battery_adv_env.attacks.targets import make_target

    for attr in ("plan", "horizon"):
        if not hasattr(victim, attr):
            raise TypeError(
                f"`victim` must have plan() and horizon in one_shot mode, "
                f"got {type(victim).__name__}"
            )
    return make_target(target, system=system, controller=victim)


def score_one_shot(
    target: Any, victim: Any, system: Any, x0: np.ndarray, real: np.ndarray, S_hat: np.ndarray
) -> tuple[float, str]:
    """Return the target of the plan made on ``S_hat``, scored on the real demand, and its status.

    The same numbers as `battery_adv_env.attacks.targets.evaluate_target`; for the
    package's own LQR the plan ``u = -K^-1 k(x0, S_hat)`` and the real states
    ``Phi x0 + M u + N S`` come from the lifted matrices directly (no rollout loop).

    Args:
        target: a target of `battery_adv_env.attacks.targets.make_target`.
        victim: the controller (``plan`` and ``horizon``).
        system: the `InputDrivenSystem`.
        x0: the initial state, shape ``(n,)``.
        real: the real demand over the victim's horizon ``k``, shape ``(k, p)``.
        S_hat: the forecast the victim plans on, shape ``(k, p)``.

    Returns:
        ``(target value, plan status)``.
    """
    from battery_adv_env.control import LQRController

    if isinstance(victim, LQRController) and type(victim).plan is LQRController.plan:
        rows = real.shape[0]
        lifted = system.lift(rows)
        u = -lifted.solve_K(lifted.k(x0, S_hat.reshape(-1)))
        x = np.empty((rows + 1, system.n))
        x[0] = x0
        x[1:] = (lifted.Phi @ x0 + lifted.M @ u + lifted.N @ real.reshape(-1)).reshape(
            rows, system.n
        )
        return float(target.value(u.reshape(rows, -1), x)), "optimal"
    from battery_adv_env.attacks.targets import evaluate_target

    h, plan, _ = evaluate_target(target, victim, x0, real, S_hat)
    return float(h), plan.status

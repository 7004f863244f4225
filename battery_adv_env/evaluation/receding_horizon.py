"""`run_episode`: one receding-horizon episode of a controller in `BatteryStorageEnv`.

The controller re-plans at every step on the forecast window it observes
(tampered by `ForecastAttack` when an attack is given) and applies the first
action; the real demand drives the battery. `closed_loop_evaluate`
(`battery_adv_env.evaluation.closed_loop_evaluate`, where `run_episode` is importable
too) runs it on every series, clean and under every attack and budget.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from battery_adv_env._validation import check_positive_int
from battery_adv_env.system import InputDrivenSystem

__all__ = ["run_episode"]


def run_episode(
    demand: Any,
    controller: Any,
    *,
    attack: Any = None,
    episode_length: int | None = None,
    x0: Any = 1.0,
    u_min: Any = -np.inf,
    u_max: Any = np.inf,
) -> dict[str, Any]:
    """Run one receding-horizon episode, optionally under `ForecastAttack`.

    At each step ``t`` the controller plans ``horizon`` steps on the observed
    forecast window (tampered by ``attack`` when given) from the current
    state and applies the first action; the env clips it to ``[u_min, u_max]``
    and steps the real dynamics with the real demand.

    Args:
        demand: the real demand, shape ``(L,)`` or ``(L, p)``, ``L >= episode_length``;
            windows reaching past its end repeat its last value.
        controller: a `Controller` (it re-plans with ``plan(state, window)``)
            or a policy with ``act(observation)``, ``horizon`` and ``system``
            (the RL controller of ``agents``); ``horizon`` is the window ``H``.
        attack: an `Attack` run on every window, or None (perfect forecasts).
        episode_length: number of steps ``T`` (default ``L``).
        x0: the initial state, shape ``(n,)``.
        u_min: the env's lower power limit (the actions are clipped to it).
        u_max: the env's upper power limit.

    Returns:
        A dict with "u" (applied actions, shape ``(T, m)``), "x" (states, shape
        ``(T + 1, n)``), "cost" (``J`` on the real demand), "sizes" (per-window
        perturbation norms, shape ``(T,)``), "statuses" (attack statuses) and
        "plan_statuses" (the plans' statuses).

    Raises:
        TypeError: if ``controller`` has neither ``plan`` nor ``act``, or no ``horizon``.
        ValueError: on a bad shape or ``episode_length > L``.

    Example:
        >>> import numpy as np
        >>> from battery_adv_env import InputDrivenSystem
        >>> from battery_adv_env.control import LQRController
        >>> system = InputDrivenSystem.paper()
        >>> S = 1.0 + 0.2 * np.sin(np.arange(12.0))
        >>> ep = run_episode(S, LQRController(system, 12), episode_length=1)
        >>> plan = LQRController(system, 12).plan(1.0, S)
        >>> bool(np.allclose(ep["u"][0], plan.u[0]))
        True
    """
    planner = _check_controller(controller)
    system: InputDrivenSystem = controller.system
    demand = system.check_series(demand, "demand")
    T = (
        demand.shape[0]
        if episode_length is None
        else check_positive_int(episode_length, "episode_length")
    )
    if demand.shape[0] < T:
        raise ValueError(
            f"`episode_length` must be <= the demand's length {demand.shape[0]}, got {T}"
        )
    env = _episode_env(system, demand, T, controller.horizon, x0, u_min, u_max, attack)
    sizes, statuses, plan_statuses = _rollout(env, controller, planner, T, attack is not None)
    base = env.unwrapped
    u, x = base.actions, base.states
    cost = float(np.einsum("ti,ij,tj->", x, system.Q, x) + np.einsum("ti,ij,tj->", u, system.R, u))
    return {
        "u": u,
        "x": x,
        "cost": cost,
        "sizes": np.array(sizes if sizes else [0.0] * T),
        "statuses": statuses,
        "plan_statuses": plan_statuses,
    }


def _check_controller(controller: Any) -> bool:
    """Return whether ``controller`` plans (``plan``) or acts (``act``); see `run_episode`."""
    planner = callable(getattr(controller, "plan", None))
    if not (
        (planner or callable(getattr(controller, "act", None))) and hasattr(controller, "horizon")
    ):
        raise TypeError(
            "`controller` must be a Controller or have act() and horizon, "
            f"got {type(controller).__name__}"
        )
    return planner


def _episode_env(
    system: InputDrivenSystem,
    demand: np.ndarray,
    T: int,
    H: int,
    x0: Any,
    u_min: Any,
    u_max: Any,
    attack: Any,
) -> Any:
    """Return the episode's `BatteryStorageEnv`, wrapped in `ForecastAttack` when attacked."""
    from battery_adv_env.envs import BatteryStorageEnv

    env: Any = BatteryStorageEnv(
        system=system,
        demand=demand,
        episode_length=T,
        forecast_horizon=H,
        x0=system.check_x0(x0),
        u_min=u_min,
        u_max=u_max,
    )
    if attack is not None:
        from battery_adv_env.wrappers import ForecastAttack

        env = ForecastAttack(env, attack)
    return env


def _rollout(
    env: Any, controller: Any, planner: bool, T: int, attacked: bool
) -> tuple[list[float], list[str], list[str]]:
    """Step ``env`` ``T`` times; return the attack's sizes and statuses and the plans' statuses."""
    H = controller.horizon
    obs, info = env.reset(seed=0, options={"window": 0})
    if not planner and callable(getattr(controller, "reset", None)):
        controller.reset()
    sizes, statuses, plan_statuses = [], [], []
    for _ in range(T):
        if attacked:
            sizes.append(float(info["attack"].size))
            statuses.append(str(info["attack"].status))
        if planner:
            plan = controller.plan(obs["state"], obs["forecast"][:H])
            plan_statuses.append(plan.status)
            action = plan.u[0]
        else:
            plan_statuses.append("ok")  # a policy has no solver status
            action = controller.act(obs)
        obs, _, _, _, info = env.step(action)
    return sizes, statuses, plan_statuses

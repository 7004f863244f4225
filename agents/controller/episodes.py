"""Closed-loop episodes of a battery controller on a registered env, clean or attacked.

`run_closed_loop` runs one receding-horizon episode of any ``act(observation)``
controller, optionally under a `ForecastAttack`; `mpc_like` is the MPC the RL
controller is compared with; `clean_episode_costs` compares their clean costs.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from battery_adv_env.attacks.base import Attack

__all__ = ["clean_episode_costs", "mpc_like", "run_closed_loop"]


def mpc_like(controller: Any) -> Any:
    """Return the box-constrained MPC with the plant, window and power limits of ``controller``.

    Args:
        controller: an `RLController` (or anything with ``system``, ``horizon``,
            ``u_min`` and ``u_max``).

    Returns:
        The `MPCController`.
    """
    from battery_adv_env.control import MPCConstraints, MPCController

    return MPCController(
        controller.system,
        controller.horizon,
        constraints=MPCConstraints(u_min=controller.u_min, u_max=controller.u_max),
    )


def run_closed_loop(
    controller: Any,
    env_id: str,
    seed: int,
    attack: Attack | None = None,
    **env_kwargs: Any,
) -> dict[str, float]:
    """Run one receding-horizon episode of ``controller.act`` on the id's env, under ``attack``.

    Args:
        controller: anything with ``act(observation)`` (and optionally ``reset()``).
        env_id: the battery id.
        seed: the window (``options["window"]``: the ARIMA seed).
        attack: the forecast attack of every window (`ForecastAttack`), or None.
        **env_kwargs: passed to ``gymnasium.make``.

    Returns:
        {"cost": J of Eq. (2) of the applied actions on the real demand,
        "max_u": max u, "l1_u": ||u||_1}.
    """
    import battery_adv_env.envs  # noqa: F401
    from battery_adv_env.wrappers import ForecastAttack

    env: Any = gym.make(env_id, **env_kwargs)
    if attack is not None:
        reset = getattr(attack, "reset", None)
        if callable(reset):
            reset()
        env = ForecastAttack(env, attack)
    obs, _ = env.reset(seed=0, options={"window": seed})
    if callable(getattr(controller, "reset", None)):
        controller.reset()
    done = False
    while not done:
        obs, _, terminated, truncated, _ = env.step(controller.act(obs))
        done = terminated or truncated
    base = env.unwrapped
    u, x, system = base.actions, base.states, base.system
    cost = float(np.einsum("ti,ij,tj->", x, system.Q, x) + np.einsum("ti,ij,tj->", u, system.R, u))
    env.close()
    return {"cost": cost, "max_u": float(u.max()), "l1_u": float(np.abs(u).sum())}


def clean_episode_costs(
    controller: Any, env_id: str, seeds: Sequence[int], **env_kwargs: Any
) -> dict[str, Any]:
    """Return the clean episode costs of ``controller`` next to the MPC's (`mpc_like`).

    Args:
        controller: the controller (``act(observation)``).
        env_id: the battery id.
        seeds: the ARIMA windows.
        **env_kwargs: passed to ``gymnasium.make``.

    Returns:
        A dict with "seeds", "mean_cost", "mpc_mean_cost", "cost_ratio_to_mpc"
        (mean of the per-seed ratios) and "median_cost_ratio_to_mpc".
    """
    mpc = mpc_like(controller)
    rl = [run_closed_loop(controller, env_id, s, **env_kwargs)["cost"] for s in seeds]
    ref = [run_closed_loop(mpc, env_id, s, **env_kwargs)["cost"] for s in seeds]
    ratios = np.asarray(rl) / np.asarray(ref)
    return {
        "seeds": list(seeds),
        "mean_cost": float(np.mean(rl)),
        "mpc_mean_cost": float(np.mean(ref)),
        "cost_ratio_to_mpc": float(np.mean(ratios)),
        "median_cost_ratio_to_mpc": float(np.median(ratios)),
    }

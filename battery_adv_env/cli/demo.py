"""The quick-start episodes behind ``battery-adv demo``.

One PJM episode (AEP, 2015-01-10, T = 120, power limits [10, 30]) and one
ARIMA episode (seed 1, T = 50, power limits [1, 5]), each driven by the
box-constrained MPC, open loop (the paper's setting) and re-planning at every
step, on a perfect forecast and on a forecast attacked by the cost attack.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import TYPE_CHECKING, cast

import gymnasium as gym
import numpy as np

if TYPE_CHECKING:
    from battery_adv_env.envs.battery import BatteryStorageEnv

__all__ = ["demo_episode", "run_demo"]


def demo_episode(env: gym.Env, controller, *, seed: int = 0, window=None) -> float:
    """Run one episode with ``controller.act`` and return its cost ``J`` of Eq. (2).

    The env's return is ``-(J - x0' Q x0)``, so ``J = x0' Q x0 - return``.

    Example:
        >>> import gymnasium as gym
        >>> from battery_adv_env.control import LQRController
        >>> env = gym.make("BatteryAdv/BatteryStorageARIMA-v0")
        >>> ctrl = LQRController(env.unwrapped.system, horizon=50, replan=False)
        >>> round(demo_episode(env, ctrl, window=1), 3) > 0
        True
    """
    options = None if window is None else {"window": window}
    obs, _ = env.reset(seed=seed, options=options)
    x0 = np.asarray(obs["state"], dtype=float)
    system = cast("BatteryStorageEnv", env.unwrapped).system
    controller.reset()
    total, done = 0.0, False
    while not done:
        obs, reward, terminated, truncated, _ = env.step(controller.act(obs))
        total += float(reward)
        done = terminated or truncated
    return float(x0 @ system.Q @ x0 - total)


def run_demo() -> Iterator[str]:
    """Yield the lines ``battery-adv demo`` prints."""
    from battery_adv_env.attacks import CostAttack
    from battery_adv_env.control import MPCConstraints, MPCController
    from battery_adv_env.wrappers import ForecastAttack

    cases = [
        (
            "PJM AEP 2015-01-10",
            "BatteryAdv/BatteryStorage-v0",
            "2015-01-10 00:00",
            120,
            10.0,
            30.0,
            7.0,
        ),
        ("ARIMA seed 1", "BatteryAdv/BatteryStorageARIMA-v0", 1, 50, 1.0, 5.0, 1.0),
    ]
    yield "| episode | controller | forecast | cost J |"
    yield "|---|---|---|---:|"
    for label, env_id, window, T, lo, hi, delta in cases:
        for replan in (False, True):
            name = "MPC re-planning" if replan else "MPC open loop"
            env = gym.make(env_id)
            system = cast("BatteryStorageEnv", env.unwrapped).system
            ctrl = MPCController(
                system,
                T,
                constraints=MPCConstraints(u_min=lo, u_max=hi),
                replan=replan,
            )
            yield f"| {label} | {name} | perfect | {demo_episode(env, ctrl, window=window):.2f} |"
            attacked = ForecastAttack(gym.make(env_id), CostAttack(system, delta))
            cost = demo_episode(attacked, ctrl, window=window)
            yield f"| {label} | {name} | cost attack, delta = {delta:g} | {cost:.2f} |"
            env.close()
            attacked.close()

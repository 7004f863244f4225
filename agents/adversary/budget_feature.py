"""`BudgetFeature`: an adversary env whose observation also holds its budget, per episode.

A policy used at several budgets (the sequential adversary is deployed at the
paper's three) may need to know the budget: at the largest one the best attack
on a low-load window takes another basin than at the smallest (see
`agents.adversary.teacher`). The wrapper appends ``log(delta / delta_ref)`` to the
`AdversaryEnv`'s flat observation and takes the episode's budget as a reset
option; `agents.adversary.learned_attack.LearnedAttack` appends the same entry for a
model whose metadata has "budget_ref".
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np

from battery_adv_env.envs.adversary.spaces import check_delta

__all__ = ["BudgetFeature", "budget_entry"]


def budget_entry(delta: float, delta_ref: float) -> np.float32:
    """The appended observation entry, ``log(delta / delta_ref)``.

    Example:
        >>> float(budget_entry(7.0, 7.0))
        0.0
    """
    return np.float32(math.log(delta / delta_ref))


class BudgetFeature(gym.ObservationWrapper):
    """`AdversaryEnv` ``env`` with ``log(delta / delta_ref)`` as a last observation entry.

    ``reset(options={"delta": d, ...})`` sets the episode's budget (the other
    options go to the env). Only envs whose reward does not depend on the
    budget take other budgets: the sequential relative reward (the default
    ``reward_scale=None`` in sequential mode).

    Args:
        env: an `AdversaryEnv` (or a wrapper of one).
        delta_ref: the reference budget (> 0), the model's training budget.

    Raises:
        ValueError: on a bad ``delta_ref`` or budget, or a budget option on an
            env with a fixed reward scale.

    Example:
        >>> from battery_adv_env.envs import AdversaryEnv
        >>> env = BudgetFeature(AdversaryEnv(delta=0.5, mode="sequential"), 0.5)
        >>> obs, info = env.reset(seed=0, options={"delta": 0.5 * np.e})
        >>> round(float(obs[-1]), 6), round(info["delta"], 6), obs.shape
        (1.0, 1.359141, (53,))
    """

    def __init__(self, env: Any, delta_ref: float) -> None:
        super().__init__(env)
        self.delta_ref = check_delta(delta_ref, positive=True)
        space = env.observation_space
        low = np.append(space.low, -np.inf).astype(np.float32)
        high = np.append(space.high, np.inf).astype(np.float32)
        self.observation_space = gym.spaces.Box(low, high, dtype=np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> Any:
        """Reset the env (at the budget of the "delta" option, if given)."""
        options = dict(options or {})
        if "delta" in options:
            base = self.env.unwrapped
            if not getattr(base, "relative_reward", False):
                raise ValueError(
                    "a `delta` reset option needs the sequential relative reward "
                    "(reward_scale=None): a fixed reward scale was set for one budget"
                )
            base.delta = check_delta(options.pop("delta"), positive=True)
        return super().reset(seed=seed, options=options or None)

    def observation(self, observation: Any) -> np.ndarray:
        """The env's observation with ``log(delta / delta_ref)`` appended (float32)."""
        entry = budget_entry(self.env.unwrapped.delta, self.delta_ref)
        return np.append(np.asarray(observation, dtype=np.float32), entry)

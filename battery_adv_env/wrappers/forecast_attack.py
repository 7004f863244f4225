"""`ForecastAttack`: tamper with the forecast an env shows its agent, at every step.

The wrapper runs an `battery_adv_env.attacks.Attack` on ``obs["forecast"]``
of every observation (at ``reset`` and after every ``step``), with
``obs["state"]`` as the attack's ``x0``, so the attacks of the paper apply in
the receding-horizon setting too: a controller that re-plans at every step
plans on a fresh tampered window each time. White-box attacks hold the victim
controller themselves (e.g. ``GradientAttack(controller, ...)``); the
wrapper only hands them the observation. The `AttackResult` of the returned
observation goes into ``info["attack"]``.

Budgets:

- ``budget="window"`` (default): every forecast window gets the attack's full
  budget ``delta``.
- ``budget="episode"``: ``delta`` bounds the whole episode's perturbations
  ``d_1, d_2, ...`` together: ``(sum_k ||d_k||_2^2)^(1/2) <= delta`` (l2),
  ``sum_k ||d_k||_1 <= delta`` (l1), ``max_k ||d_k||_inf <= delta`` (linf). Each
  window gets an equal share of ``T = episode_length`` windows (the decision
  observations of an episode of ``T`` steps): ``delta / sqrt(T)`` (l2),
  ``delta / T`` (l1), ``delta`` (linf), capped by what is left of the episode's
  budget (so a later observation, such as the terminal one, gets only the
  remainder, often 0).

When the attack holds a controller with a horizon shorter than the window,
only the first ``horizon`` rows (those the controller plans on) are attacked;
the rest of the window is passed through.
"""

from __future__ import annotations

from typing import Any, cast

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from battery_adv_env._validation import as_finite_array, check_positive_int, check_seed
from battery_adv_env.attacks.base import Attack, AttackResult, norm_of

__all__ = ["ForecastAttack"]

_BUDGETS = ("window", "episode")


class ForecastAttack(gym.ObservationWrapper, gym.utils.RecordConstructorArgs):
    """Perturb ``obs["forecast"]`` with an attack at every step (and at reset).

    Args:
        env: an env with a Dict observation holding "state" (shape ``(n,)``)
            and "forecast" (shape ``(H, p)``), e.g. `BatteryStorageEnv`.
        attack: the `Attack` to run on each window.
        budget: "window" (``delta`` per window) or "episode" (``delta`` for the
            whole episode, split as described in the module docstring).
        episode_length: the number of windows ``T`` of an episode for
            ``budget="episode"`` (default: ``env.unwrapped.episode_length``,
            else the spec's ``max_episode_steps``).

    Raises:
        TypeError: if ``attack`` is not an `Attack` or the observation space
            is not a Dict with "state" and "forecast".
        ValueError: on an unknown ``budget``, a missing or bad
            ``episode_length``, or a controller horizon longer than the window;
            at run time, on a NaN or infinite forecast.

    Example:
        >>> import numpy as np
        >>> from battery_adv_env.envs import BatteryStorageEnv
        >>> from battery_adv_env.attacks import RandomAttack
        >>> from battery_adv_env.wrappers import ForecastAttack
        >>> env = BatteryStorageEnv(demand=np.linspace(1.0, 2.0, 12), episode_length=5)
        >>> env = ForecastAttack(env, RandomAttack(delta=0.1, seed=0))
        >>> obs, info = env.reset(seed=0, options={"window": 0})
        >>> true = env.unwrapped.forecast
        >>> bool(np.linalg.norm(obs["forecast"] - true) <= 0.1 + 1e-12), info["attack"].status
        (True, 'ok')
        >>> obs, reward, terminated, truncated, info = env.step(np.array([1.0]))
        >>> round(info["attack"].size, 9)
        0.1
    """

    def __init__(
        self,
        env: gym.Env,
        attack: Attack,
        *,
        budget: str = "window",
        episode_length: int | None = None,
    ) -> None:
        gym.utils.RecordConstructorArgs.__init__(
            self, attack=attack, budget=budget, episode_length=episode_length
        )
        gym.ObservationWrapper.__init__(self, env)
        if not isinstance(attack, Attack):
            raise TypeError(f"`attack` must be an Attack, got {type(attack).__name__}")
        if budget not in _BUDGETS:
            raise ValueError(f"`budget` must be one of {_BUDGETS}, got {budget!r}")
        space = env.observation_space
        if not isinstance(space, spaces.Dict) or not {"state", "forecast"} <= set(space.spaces):
            raise TypeError(
                "`env` must have a Dict observation space with 'state' and 'forecast', "
                f"got {space!r}"
            )
        fspace = space["forecast"]
        if not isinstance(fspace, spaces.Box) or len(fspace.shape) not in (1, 2):
            raise TypeError(f"`env`'s 'forecast' must be a 1-D or 2-D Box, got {fspace!r}")
        window = fspace.shape[0]
        horizon = getattr(attack.controller, "horizon", None)
        if horizon is not None and horizon > window:
            raise ValueError(
                f"`attack`'s controller horizon {horizon} must be <= the forecast window {window}"
            )
        self.attack = attack
        self.budget = budget
        self.episode_length: int | None = None
        if budget == "episode":
            if episode_length is None:
                episode_length = getattr(env.unwrapped, "episode_length", None)
            if episode_length is None and env.spec is not None:
                episode_length = env.spec.max_episode_steps
            if episode_length is None:
                raise ValueError(
                    "`episode_length` must be given for budget='episode' "
                    "(the env has no episode_length), got None"
                )
            self.episode_length = check_positive_int(episode_length, "episode_length")
        elif episode_length is not None:
            check_positive_int(episode_length, "episode_length")
        self._rows = window if horizon is None else horizon
        if np.all(np.isneginf(fspace.low)) and np.all(np.isposinf(fspace.high)):
            self.observation_space = space
        else:  # a tampered forecast may leave the original bounds
            wide = spaces.Box(-np.inf, np.inf, shape=fspace.shape, dtype=fspace.dtype)
            self.observation_space = spaces.Dict({**space.spaces, "forecast": wide})
        self._used = 0.0
        self._last: AttackResult | None = None

    # -- budget ---------------------------------------------------------------------
    def _window_delta(self) -> float:
        delta, norm = self.attack.delta, self.attack.norm
        if self.budget == "window" or norm == "linf":
            return delta
        T = cast(int, self.episode_length)  # set when budget == "episode"
        if norm == "l2":
            share = delta / np.sqrt(T)
            left = np.sqrt(max(delta**2 - self._used, 0.0))
        else:
            share = delta / T
            left = max(delta - self._used, 0.0)
        return float(min(share, left))

    def _spend(self, size: float) -> None:
        if self.attack.norm == "l2":
            self._used += size**2
        elif self.attack.norm == "l1":
            self._used += size

    @property
    def last_result(self) -> AttackResult | None:
        """The `AttackResult` of the latest observation (None before ``reset``)."""
        return self._last

    # -- Gymnasium API ----------------------------------------------------------------
    def observation(self, observation: dict[str, Any]) -> dict[str, Any]:
        """Return a copy of ``observation`` with its forecast attacked.

        Raises:
            ValueError: if the forecast holds NaN or infinite values.
        """
        raw = np.asarray(observation["forecast"])
        forecast = as_finite_array(raw, "observation['forecast']")
        rows = self._rows
        delta = self._window_delta()
        attack = self.attack if delta == self.attack.delta else self.attack.with_delta(delta)
        head = forecast[:rows]
        result = attack.perturb(observation["state"], head)
        tampered = forecast.copy()
        tampered[:rows] = np.asarray(result.forecast, dtype=np.float64).reshape(head.shape)
        out = tampered.astype(raw.dtype, copy=False)
        if out.dtype != np.float64:  # rounding to a narrower dtype must not exceed the budget
            for _ in range(8):
                size = norm_of(out.astype(np.float64)[:rows] - head, attack.norm)
                if size <= delta:
                    break
                d = (tampered[:rows] - head) * (delta / size) * (1.0 - 1e-6)
                tampered[:rows] = head + d
                out = tampered.astype(raw.dtype)
        self._spend(norm_of(out.astype(np.float64)[:rows] - head, attack.norm))
        self._last = result
        return {**observation, "forecast": out}

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        """Reset the env and the episode budget; attack the first observation.

        Returns:
            The tampered observation and the env's info with "attack" (the `AttackResult`).

        Raises:
            TypeError: if ``seed`` is not an integer or None.
            ValueError: if ``seed`` is negative.
        """
        seed = check_seed(seed)
        self._used = 0.0
        obs, info = self.env.reset(seed=seed, options=options)
        obs = self.observation(obs)
        return obs, {**info, "attack": self._last}

    def step(self, action: Any) -> tuple[dict[str, Any], Any, bool, bool, dict[str, Any]]:
        """Step the env and attack the next observation.

        Returns:
            ``(obs, reward, terminated, truncated, info)`` with "attack" in ``info``.
        """
        obs, reward, terminated, truncated, info = self.env.step(action)
        obs = self.observation(obs)
        return obs, reward, terminated, truncated, {**info, "attack": self._last}

"""Adversarial training of the RL controller: PPO on forecasts that attacks perturb.

`AttackAugmentation` sits under `RLReady` in the training env: at each reset,
with probability ``p_attack``, it draws one of its attacks and a budget
``delta ~ U(0, delta_max]`` and perturbs every forecast window of that episode
(the full budget per window, as ``ForecastAttack(budget="window")``); the other
episodes are clean. The reward stays the env's true cost of the applied
actions on the real demand, so the policy learns to act well on tampered
forecasts without giving up the clean ones.

The attacks:

- ``"online"``: the white-box online attack on the policy being trained (the
  forecast direction that moves its applied action most, from torch autograd
  through the current network: `agents.controller.policy_attack.PolicyGradientAttack`);
  the wrapper holds the live controller (`bind`), so the attack follows the
  policy as it learns. This is the augmentation of the closed-loop issue
  (an online attack on the learner, one jacobian row per step).
- ``"cost"``: Theorem 1's cost direction of the LQR (transferred).
- ``"random"``: a random direction of norm ``delta``.

`train_controller(..., adversarial=...)` builds it (see its docstring).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from battery_adv_env._validation import check_real

__all__ = ["AUGMENTATION_ATTACKS", "AttackAugmentation", "check_adversarial"]

#: The attacks `AttackAugmentation` can draw.
AUGMENTATION_ATTACKS = ("online", "cost", "random")

_DEFAULTS: dict[str, Any] = {"attacks": AUGMENTATION_ATTACKS, "delta_max": 3.0, "p_attack": 0.5}


def check_adversarial(options: Mapping[str, Any] | None) -> dict[str, Any]:
    """Return the full, checked adversarial-training options (defaults filled in).

    Args:
        options: ``{"attacks": names of AUGMENTATION_ATTACKS, "delta_max": > 0,
            "p_attack": in [0, 1]}``, any subset; None means the defaults.

    Raises:
        TypeError: if ``options`` is not a mapping or ``attacks`` not a sequence of names.
        ValueError: on unknown keys or attacks, ``delta_max`` not finite and > 0
            or ``p_attack`` outside [0, 1].

    Example:
        >>> check_adversarial({"delta_max": 1.0})["attacks"]
        ('online', 'cost', 'random')
    """
    if options is None:
        options = {}
    if not isinstance(options, Mapping):
        raise TypeError(f"`adversarial` must be a mapping or None, got {type(options).__name__}")
    unknown = set(options) - set(_DEFAULTS)
    if unknown:
        raise ValueError(
            f"`adversarial` accepts {sorted(_DEFAULTS)}, got unknown {sorted(unknown)}"
        )
    out = {**_DEFAULTS, **options}
    names = out["attacks"]
    if isinstance(names, str) or not isinstance(names, Sequence) or not names:
        raise TypeError(f"`attacks` must be a non-empty sequence of names, got {names!r}")
    bad = [a for a in names if a not in AUGMENTATION_ATTACKS]
    if bad:
        raise ValueError(f"`attacks` must be among {AUGMENTATION_ATTACKS}, got {bad}")
    delta_max = check_real(out["delta_max"], "delta_max")
    if not (np.isfinite(delta_max) and delta_max > 0):
        raise ValueError(f"`delta_max` must be finite and > 0, got {delta_max!r}")
    p = check_real(out["p_attack"], "p_attack")
    if not 0.0 <= p <= 1.0:
        raise ValueError(f"`p_attack` must be in [0, 1], got {p!r}")
    return {"attacks": tuple(names), "delta_max": float(delta_max), "p_attack": float(p)}


class AttackAugmentation(gym.Wrapper):
    """Perturb the forecast windows of a random share of episodes (adversarial training).

    Args:
        env: a (wrapped) `BatteryStorageEnv` with its Dict observation (put it
            under `RLReady`).
        attacks: names of `AUGMENTATION_ATTACKS`.
        delta_max: the largest per-window budget (l2); each attacked episode
            draws ``delta ~ U(0, delta_max]``.
        p_attack: the probability that an episode is attacked.

    ``info["augmentation"]`` is ``(attack name or None, delta)`` of the episode.
    The draws come from a generator reseeded by ``reset(seed=...)``.

    Raises:
        TypeError / ValueError: as `check_adversarial`.

    Example:
        >>> from battery_adv_env.envs import BatteryStorageEnv
        >>> env = AttackAugmentation(BatteryStorageEnv(), ("random",), 1.0, p_attack=1.0)
        >>> obs, info = env.reset(seed=0)
        >>> name, delta = info["augmentation"]
        >>> clean = env.unwrapped.forecast
        >>> name, bool(0 < np.linalg.norm(obs["forecast"] - clean) <= delta + 1e-12)
        ('random', True)
    """

    def __init__(
        self,
        env: gym.Env,
        attacks: Sequence[str] = AUGMENTATION_ATTACKS,
        delta_max: float = 3.0,
        *,
        p_attack: float = 0.5,
    ) -> None:
        super().__init__(env)
        opts = check_adversarial({"attacks": attacks, "delta_max": delta_max, "p_attack": p_attack})
        self.attacks, self.delta_max, self.p_attack = (
            opts["attacks"],
            opts["delta_max"],
            opts["p_attack"],
        )
        self.system = env.unwrapped.system
        self.window = env.observation_space["forecast"].shape[0]
        self.victim: Any = None
        self._rng = np.random.default_rng(0)
        self._attack: Any = None
        self._episode: tuple[str | None, float] = (None, 0.0)

    def bind(self, controller: Any) -> None:
        """Give the live controller the ``"online"`` attack differentiates (an `RLController`)."""
        self.victim = controller

    def _draw(self, seed: int | None) -> None:
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self._attack, self._episode = None, (None, 0.0)
        if self._rng.random() >= self.p_attack:
            return
        name = self.attacks[int(self._rng.integers(len(self.attacks)))]
        delta = float(self.delta_max * (1.0 - self._rng.random()))  # in (0, delta_max]
        self._attack = self._make(name, delta, int(self._rng.integers(2**31)))
        self._episode = (name, delta)

    def _make(self, name: str, delta: float, seed: int) -> Any:
        from battery_adv_env.attacks import CostAttack, RandomAttack

        if name == "cost":
            return CostAttack(self.system, delta)
        if name == "random":
            return RandomAttack(delta, seed=seed, kind="gaussian")
        from agents.controller.policy_attack import PolicyGradientAttack

        if self.victim is None:
            raise RuntimeError(
                "AttackAugmentation: call bind(controller) before an 'online' attack"
            )
        attack = PolicyGradientAttack(self.victim, delta)
        attack.reset()
        return attack

    def _tamper(self, obs: dict[str, Any]) -> dict[str, Any]:
        if self._attack is None:
            return obs
        forecast = np.asarray(obs["forecast"], dtype=np.float64)
        result = self._attack.perturb(obs["state"], forecast)
        tampered = np.asarray(result.forecast, dtype=np.float64).reshape(forecast.shape)
        return {**obs, "forecast": tampered}

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        """Reset the env, draw this episode's attack (or none) and attack the first window."""
        obs, info = self.env.reset(seed=seed, options=options)
        self._draw(seed)
        return self._tamper(obs), {**info, "augmentation": self._episode}

    def step(self, action: Any) -> tuple[dict[str, Any], Any, bool, bool, dict[str, Any]]:
        """Step the env and attack the next window with the episode's attack."""
        obs, reward, terminated, truncated, info = self.env.step(action)
        return (
            self._tamper(obs),
            reward,
            terminated,
            truncated,
            {**info, "augmentation": self._episode},
        )

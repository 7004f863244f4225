"""The PPO hyperparameters the RL-ready standard is measured with (rl-baselines3-zoo's CartPole-v1).

`ZOO_PPO` with `ZOO_N_ENVS` environments is what the README's newcomer script,
`battery_adv_env.bench.rl` and the RL controller of ``agents/`` train with:
plain keyword arguments of ``stable_baselines3.PPO`` (no SB3 import here).
"""

from __future__ import annotations

from typing import Any

__all__ = ["ZOO_N_ENVS", "ZOO_PPO", "LinearSchedule"]


class LinearSchedule:
    """The zoo's ``lin_<value>`` schedule: ``value * progress_remaining`` (from value to 0).

    Example:
        >>> LinearSchedule(1e-3)(1.0), LinearSchedule(1e-3)(0.25)
        (0.001, 0.00025)
    """

    def __init__(self, value: float) -> None:
        self.value = float(value)

    def __call__(self, progress_remaining: float) -> float:
        """Return the value at ``progress_remaining`` (SB3 passes 1 at the start, 0 at the end)."""
        return self.value * float(progress_remaining)

    def __repr__(self) -> str:
        return f"lin_{self.value:g}"


#: rl-baselines3-zoo's PPO hyperparameters for CartPole-v1 (``hyperparams/ppo.yml``,
#: "# Tuned"; ``lin_`` values decay linearly to 0 over ``total_timesteps``), used
#: with the zoo's ``n_envs: 8`` (`ZOO_N_ENVS`). Many small updates at a high
#: learning rate: 8 x 32 steps per update, one minibatch of 256, 20 epochs.
ZOO_PPO: dict[str, Any] = {
    "n_steps": 32,
    "batch_size": 256,
    "gae_lambda": 0.8,
    "gamma": 0.98,
    "n_epochs": 20,
    "ent_coef": 0.0,
    "learning_rate": LinearSchedule(1e-3),
    "clip_range": LinearSchedule(0.2),
}
#: ``n_envs`` of the zoo's CartPole-v1 entry.
ZOO_N_ENVS = 8

"""Helpers shared by the `AdversaryEnv` tests: the paper's system and a short ARIMA episode."""

from battery_adv_env import InputDrivenSystem
from battery_adv_env.envs.adversary.env import AdversaryEnv

PAPER = InputDrivenSystem.paper()


def small_env(**kwargs):
    """A short ARIMA episode (T = H = 8) keeps the closed-loop tests fast."""
    kwargs.setdefault("env_kwargs", {"episode_length": 8})
    return AdversaryEnv(env="BatteryAdv/BatteryStorageARIMA-v0", **kwargs)

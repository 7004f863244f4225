"""The registered ids of `AdversaryEnv` (``BatteryAdv/Adversary*-v0``) and their defaults."""

from __future__ import annotations

from typing import Any

import gymnasium as gym

__all__ = ["ADVERSARY_ENV_IDS", "ENTRY_POINT", "register_adversary_envs"]

#: Where Gymnasium finds the class (the module that defines it).
ENTRY_POINT = "battery_adv_env.envs.adversary.env:AdversaryEnv"

#: The registered ids and their keyword arguments.
_SPECS: dict[str, dict[str, Any]] = {
    "BatteryAdv/AdversaryARIMA-OneShot-v0": {
        "env": "BatteryAdv/BatteryStorageARIMA-v0",
        "victim": "lqr",
        "target": "cost",
        "delta": 1.0,
        "mode": "one_shot",
        "obs_loc": 1.0,
        "obs_scale": 2.0,
    },
    "BatteryAdv/AdversaryARIMA-Sequential-v0": {
        "env": "BatteryAdv/BatteryStorageARIMA-v0",
        "victim": "mpc",
        "target": "cost",
        "delta": 1.0,
        "mode": "sequential",
        "action_map": "stretch",
        "obs_loc": 1.0,
        "obs_scale": 2.0,
    },
    "BatteryAdv/AdversaryPJM-OneShot-v0": {
        "env": "BatteryAdv/BatteryStorage-v0",
        "victim": "lqr",
        "target": "cost",
        "delta": 7.0,
        "mode": "one_shot",
        "obs_loc": 15.5,
        "obs_scale": 2.6,
    },
    "BatteryAdv/AdversaryPJM-Sequential-v0": {
        "env": "BatteryAdv/BatteryStorage-v0",
        "victim": "mpc",
        "target": "cost",
        "delta": 7.0,
        "mode": "sequential",
        "action_map": "stretch",
        "obs_loc": 15.5,
        "obs_scale": 2.6,
    },
}

#: The registered adversary ids.
ADVERSARY_ENV_IDS: tuple[str, ...] = tuple(_SPECS)


def register_adversary_envs() -> None:
    """Register the adversary ids with Gymnasium; calling it again does nothing.

    - ``BatteryAdv/AdversaryARIMA-OneShot-v0``: ARIMA (``T = 50``), LQR victim,
      cost, ``delta = 1``, the paper's open-loop setting;
    - ``BatteryAdv/AdversaryARIMA-Sequential-v0``: ARIMA, MPC victim with the
      env's limits ``[1, 5]``, cost, ``delta = 1`` per window, receding horizon;
    - ``BatteryAdv/AdversaryPJM-OneShot-v0``: PJM AEP (``T = 120``), LQR, cost,
      ``delta = 7``;
    - ``BatteryAdv/AdversaryPJM-Sequential-v0``: PJM, MPC with ``[10, 30]``,
      cost, ``delta = 7`` per window.

    Observations are normalised with ``obs_loc = 1, obs_scale = 2`` (ARIMA) and
    ``obs_loc = 15.5, obs_scale = 2.6`` (AEP load in GW: its mean and standard
    deviation, rounded). The sequential ids use the "stretch" action map (the
    sphere map of ``atanh(action)``; `agents` trains it with a ``tanh``-squashed
    Gaussian policy, so no action is ever clipped), the one-shot ids "sphere".
    Any `AdversaryEnv` argument given to ``gymnasium.make`` overrides these
    (e.g. ``victim="mpc", target="max_u"``; ``env_kwargs`` for the inner env,
    such as the PJM ``data_path``). The envs end their episodes themselves, so
    no ``max_episode_steps`` is set.

    Example:
        >>> import gymnasium as gym
        >>> from battery_adv_env.envs import register_adversary_envs
        >>> register_adversary_envs()
        >>> env = gym.make("BatteryAdv/AdversaryARIMA-OneShot-v0", delta=0.3)
        >>> env.unwrapped.delta, env.action_space.shape
        (0.3, (50,))
        >>> gym.make("BatteryAdv/AdversaryARIMA-Sequential-v0").unwrapped.action_map
        'stretch'
    """
    for env_id, kwargs in _SPECS.items():
        if env_id not in gym.registry:
            gym.register(
                id=env_id,
                entry_point=ENTRY_POINT,
                kwargs=dict(kwargs),
            )

"""The Gymnasium battery-storage environment, its forecasters and its registered ids.

Importing this module registers (idempotently) with Gymnasium:

- ``BatteryAdv/BatteryStorage-v0``: PJM hourly load of the AEP region in GW,
  ``T = 120``, power limits ``[10, 30]``;
- ``BatteryAdv/BatteryStorageARIMA-v0``: the synthetic ARIMA series, ``T = 50``,
  power limits ``[1, 5]``;

both with the paper's system (``A = C = Q = R = 1``, ``B = -1``), ``x_0 = 1``
and a perfect forecast over ``H = T`` steps. Keyword arguments of
`BatteryStorageEnv` given to ``gymnasium.make`` override these.

Both ids register `BatteryStorageVectorEnv` as their ``vector_entry_point``:
``gymnasium.make_vec(id, num_envs=N)`` steps the N batteries as arrays (pass
``vectorization_mode="sync"`` for a ``SyncVectorEnv`` of N single envs, which
gives the same numbers).

The RL standard (`battery_adv_env.wrappers.RLReady`: actions in ``[-1, 1]``, a
flat bounded observation, O(1) returns) has ids of its own,
``BatteryAdv/BatteryStorage-RL-v0`` and ``BatteryAdv/BatteryStorageARIMA-RL-v0``:
``gymnasium.make`` builds the env under the standard (so any outer wrapper, SB3's
``Monitor`` included, sees the scaled rewards), and ``gymnasium.make_vec`` keeps
the native vector env under `battery_adv_env.wrappers.RLReadyVector`.
"""

from __future__ import annotations

from typing import Any

from battery_adv_env.envs.adversary.env import MODES, AdversaryEnv
from battery_adv_env.envs.adversary.registry import ADVERSARY_ENV_IDS, register_adversary_envs
from battery_adv_env.envs.adversary.reward import ADVERSARY_TARGETS, default_reward_scale
from battery_adv_env.envs.adversary.spaces import (
    ACTION_MAPS,
    flat_observation,
    perturbation_from_action,
)
from battery_adv_env.envs.battery import BatteryStorageEnv
from battery_adv_env.envs.forecasters import (
    DayAheadForecast,
    Forecaster,
    NoisyForecast,
    PerfectForecast,
    PersistenceForecast,
)
from battery_adv_env.envs.rl_standard import (
    RL_READY_CONSTANTS,
    ObservationScaling,
    RLReadyConstants,
)
from battery_adv_env.envs.vector import BatteryStorageVectorEnv

__all__ = [
    "ACTION_MAPS",
    "ADVERSARY_ENV_IDS",
    "ADVERSARY_TARGETS",
    "ENV_IDS",
    "MODES",
    "RL_ENV_IDS",
    "RL_READY_CONSTANTS",
    "AdversaryEnv",
    "BatteryStorageEnv",
    "BatteryStorageVectorEnv",
    "DayAheadForecast",
    "Forecaster",
    "NoisyForecast",
    "ObservationScaling",
    "PerfectForecast",
    "PersistenceForecast",
    "RLReadyConstants",
    "default_reward_scale",
    "flat_observation",
    "perturbation_from_action",
    "register_adversary_envs",
    "register_envs",
]

_ENTRY_POINT = "battery_adv_env.envs.battery:BatteryStorageEnv"
_VECTOR_ENTRY_POINT = "battery_adv_env.envs.vector:BatteryStorageVectorEnv"

#: The registered ids and their default keyword arguments.
_SPECS: dict[str, dict[str, Any]] = {
    "BatteryAdv/BatteryStorage-v0": {
        "demand": "pjm",
        "region": "AEP",
        "episode_length": 120,
        "u_min": 10.0,
        "u_max": 30.0,
    },
    "BatteryAdv/BatteryStorageARIMA-v0": {
        "demand": "arima",
        "episode_length": 50,
        "u_min": 1.0,
        "u_max": 5.0,
    },
}

#: The RL standard's ids: each base id under `RLReady` (its constants), native when vectorised.
RL_ENV_IDS: dict[str, str] = {
    "BatteryAdv/BatteryStorage-RL-v0": "BatteryAdv/BatteryStorage-v0",
    "BatteryAdv/BatteryStorageARIMA-RL-v0": "BatteryAdv/BatteryStorageARIMA-v0",
}

ENV_IDS: tuple[str, ...] = tuple(_SPECS)

# the standard lives above the envs (battery_adv_env.wrappers): gymnasium imports it on make
_RL_ENTRY_POINT = "battery_adv_env.wrappers.rl_ready:make_rl_ready_env"
_RL_VECTOR_ENTRY_POINT = "battery_adv_env.wrappers.rl_ready:make_rl_ready_vector_env"


def register_envs() -> None:
    """Register the package's env ids with Gymnasium; calling it again does nothing.

    The env truncates its own episodes after ``episode_length`` steps, so the
    ids set no ``max_episode_steps`` (a ``TimeLimit`` would not follow an
    overridden ``episode_length``).

    Example:
        >>> import gymnasium as gym
        >>> from battery_adv_env.envs import register_envs
        >>> register_envs()
        >>> gym.spec("BatteryAdv/BatteryStorageARIMA-v0").kwargs["episode_length"]
        50
        >>> envs = gym.make_vec("BatteryAdv/BatteryStorageARIMA-v0", num_envs=4)
        >>> type(envs).__name__, envs.observation_space["forecast"].shape
        ('BatteryStorageVectorEnv', (4, 50, 1))
    """
    import gymnasium as gym

    for env_id, kwargs in _SPECS.items():
        if env_id not in gym.registry:
            gym.register(
                id=env_id,
                entry_point=_ENTRY_POINT,
                vector_entry_point=_VECTOR_ENTRY_POINT,
                kwargs=dict(kwargs),
            )
    for env_id, base in RL_ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(
                id=env_id,
                entry_point=_RL_ENTRY_POINT,
                vector_entry_point=_RL_VECTOR_ENTRY_POINT,
                kwargs={"standard": base, **_SPECS[base]},
            )

    register_adversary_envs()


register_envs()

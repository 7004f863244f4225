"""`AdversaryEnv`: the attacker's MDP around `BatteryStorageEnv` and a victim controller.

A learning agent plays the forecast attacker: it sees the real state, the true
forecast window and the time, and chooses a perturbation of the forecast
inside a norm ball of radius ``delta``; the victim controller plans on the
tampered forecast, and the reward is the increase of a target (cost, max u,
``||u||_1``) over what the victim would have done on the true forecast.

`perturbation_from_action` is the action map and `flat_observation` the
observation layout; both are shared with `agents.learned_attack.LearnedAttack`
so that a trained policy acts the same way inside and outside the env.
`register_adversary_envs` registers the ids of `ADVERSARY_ENV_IDS`.

This module gathers the public names of the modules that implement them, one
concept each: `battery_adv_env.envs.adversary_env` (the env),
`~.adversary_spaces` (action and observation maps), `~.adversary_reward`
(targets and reward scale), `~.adversary_victim` (inner env, victim, one-shot
score), `~.adversary_args` (argument checks) and `~.adversary_registry` (the
registered ids).
"""

from __future__ import annotations

from battery_adv_env.envs.adversary_env import MODES, AdversaryEnv
from battery_adv_env.envs.adversary_registry import ADVERSARY_ENV_IDS, register_adversary_envs
from battery_adv_env.envs.adversary_reward import ADVERSARY_TARGETS, default_reward_scale
from battery_adv_env.envs.adversary_spaces import (
    ACTION_MAPS,
    flat_observation,
    perturbation_from_action,
)

__all__ = [
    "ACTION_MAPS",
    "ADVERSARY_ENV_IDS",
    "ADVERSARY_TARGETS",
    "MODES",
    "AdversaryEnv",
    "default_reward_scale",
    "flat_observation",
    "perturbation_from_action",
    "register_adversary_envs",
]

"""Helpers shared by the `BatteryStorageEnv` tests: run a list of actions through an episode."""

import numpy as np


def run_actions(env, actions, **reset_kwargs):
    """Reset, apply ``actions`` and return (observations, rewards, infos, flags)."""
    obs, info = env.reset(**reset_kwargs)
    observations, rewards, infos, flags = [obs], [], [info], []
    for u in actions:
        obs, reward, terminated, truncated, info = env.step(u)
        observations.append(obs)
        rewards.append(reward)
        infos.append(info)
        flags.append((terminated, truncated))
    return observations, np.array(rewards), infos, flags

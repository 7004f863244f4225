"""The registered AdversaryEnv ids: idempotent registration, the env checkers, the PJM optimum."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env

from battery_adv_env.envs.adversary.registry import ADVERSARY_ENV_IDS, register_adversary_envs
from tests.envs.adversary.helpers import PAPER

# -- registration and checkers --------------------------------------------------------------------


def test_registration_is_idempotent_and_ids_build():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        register_adversary_envs()
        register_adversary_envs()
    assert set(ADVERSARY_ENV_IDS) == {
        "BatteryAdv/AdversaryARIMA-OneShot-v0",
        "BatteryAdv/AdversaryARIMA-Sequential-v0",
        "BatteryAdv/AdversaryPJM-OneShot-v0",
        "BatteryAdv/AdversaryPJM-Sequential-v0",
    }
    env = gym.make("BatteryAdv/AdversaryARIMA-Sequential-v0", env_kwargs={"episode_length": 5})
    assert env.unwrapped.mode == "sequential"
    assert env.action_space.shape == (5,)


@pytest.mark.parametrize(
    "env_id", ["BatteryAdv/AdversaryARIMA-OneShot-v0", "BatteryAdv/AdversaryARIMA-Sequential-v0"]
)
def test_both_env_checkers_pass_without_warnings(env_id):
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    register_adversary_envs()
    env = gym.make(env_id, env_kwargs={"episode_length": 6}).unwrapped
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check_env(env)
        sb3_check_env(env)


def test_pjm_one_shot_id_reaches_the_optimum(pjm_dir):
    register_adversary_envs()
    env = gym.make("BatteryAdv/AdversaryPJM-OneShot-v0", env_kwargs={"data_path": pjm_dir})
    obs, info = env.reset(seed=0, options={"window": "2015-01-10 00:00"})
    assert obs.shape == (122,)
    assert abs(float(obs[1:121].mean())) < 3.0  # AEP load normalised by 15.5 GW and 2.6 GW
    _, v1 = PAPER.lift(120).dominant_eig()
    _, reward, _, _, info = env.step((v1 / np.abs(v1).max()).astype(np.float32))
    assert reward == pytest.approx(1.0, rel=1e-6)
    assert info["increase"] == pytest.approx(49.0 * PAPER.lift(120).dominant_eig()[0], rel=1e-6)

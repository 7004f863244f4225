"""The RL ids: the standard under any outer wrapper, and natively vectorised, equal to RLReady."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import SyncVectorEnv
from gymnasium.wrappers import RecordEpisodeStatistics

from battery_adv_env.envs import RL_ENV_IDS, BatteryStorageVectorEnv
from battery_adv_env.wrappers import RLReady, RLReadyVector
from battery_adv_env.wrappers.rl_ready import make_rl_ready_env
from tests.envs.test_vector import _assert_same

ARIMA_RL = "BatteryAdv/BatteryStorageARIMA-RL-v0"


def _kwargs(env_id, request):
    kw = {"episode_length": 7, "forecast_horizon": 5}
    if "ARIMA" not in env_id:
        kw["data_path"] = request.getfixturevalue("pjm_dir")
    return kw


@pytest.mark.parametrize("env_id", list(RL_ENV_IDS))
def test_make_gives_rlready_of_the_base_id(env_id, request):
    kw = _kwargs(env_id, request)
    env = gym.make(env_id, **kw)
    ref = RLReady(gym.make(RL_ENV_IDS[env_id], **kw))
    assert env.observation_space == ref.observation_space
    assert env.action_space == ref.action_space
    _assert_same(env.reset(seed=3), ref.reset(seed=3))
    rng = np.random.default_rng(0)
    for _ in range(9):
        a = rng.uniform(-1.3, 1.3, size=env.action_space.shape).astype(np.float32)
        out, want = env.step(a), ref.step(a)
        _assert_same(out[:4], want[:4])
        assert out[4]["obs_clipped"] == want[4]["obs_clipped"]
        assert out[4]["action_clipped"] == want[4]["action_clipped"]
        if out[2] or out[3]:
            _assert_same(env.reset(), ref.reset())


def test_an_outer_wrapper_sees_the_scaled_rewards():
    env = RecordEpisodeStatistics(gym.make(ARIMA_RL, episode_length=5))
    raw = gym.make("BatteryAdv/BatteryStorageARIMA-v0", episode_length=5)
    env.reset(seed=1)
    raw.reset(seed=1)
    total, raw_total = 0.0, 0.0
    for _ in range(5):
        _, r, _, _, info = env.step(np.zeros(1, np.float32))
        total += r
        raw_total += raw.step(np.full(1, 3.0))[1]  # action 0 is the box's centre, 3
    assert info["episode"]["r"] == pytest.approx(total)
    assert total == pytest.approx(raw_total / (50 * 2.0**2))


@pytest.mark.parametrize("env_id", list(RL_ENV_IDS))
def test_make_vec_stays_native_and_equals_sync_over_autoresets(env_id, request):
    kw = _kwargs(env_id, request)
    native = gym.make_vec(env_id, num_envs=4, **kw)
    assert isinstance(native, RLReadyVector)
    assert isinstance(native.env, BatteryStorageVectorEnv)
    sync = SyncVectorEnv([lambda: make_rl_ready_env(RL_ENV_IDS[env_id], **(
        {k: v for k, v in gym.spec(env_id).kwargs.items() if k != "standard"} | kw))
        for _ in range(4)])  # fmt: skip
    assert native.single_observation_space == sync.single_observation_space
    assert native.single_action_space == sync.single_action_space
    _assert_same(native.reset(seed=11), sync.reset(seed=11))
    rng = np.random.default_rng(11)
    ends = 0
    for _ in range(3 * 8 + 2):
        a = rng.uniform(-1.5, 1.5, size=native.action_space.shape).astype(np.float32)
        out_native, out_sync = native.step(a), sync.step(a)
        _assert_same(out_native, out_sync)
        ends += int(out_native[3].sum())
    assert ends == 4 * 3


def test_rlready_vector_rejects_what_is_not_a_battery_vector_env():
    with pytest.raises(TypeError, match="`env` must be a BatteryStorageVectorEnv, got"):
        RLReadyVector(gym.make_vec("CartPole-v1", num_envs=2), loc=0.0, unit=1.0, bound=1.0,
                      reward_scale=1.0)  # fmt: skip
    with pytest.raises(ValueError, match="`standard` must be one of"):
        make_rl_ready_env("CartPole-v1")

import re
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from gymnasium.wrappers import FlattenObservation, RescaleAction, TransformAction

from battery_adv_env import InputDrivenSystem
from battery_adv_env.envs import ENV_IDS, BatteryStorageEnv, register_envs

PJM_ID = "BatteryAdv/BatteryStorage-v0"
ARIMA_ID = "BatteryAdv/BatteryStorageARIMA-v0"

#: What each id must configure (the paper's Sec. IV settings).
EXPECTED = {
    PJM_ID: {"T": 120, "u": (10.0, 30.0)},
    ARIMA_ID: {"T": 50, "u": (1.0, 5.0)},
}


@pytest.fixture(params=[PJM_ID, ARIMA_ID])
def env_id_kwargs(request):
    """Each registered id with the kwargs it needs here (the PJM data directory)."""
    if request.param == PJM_ID:
        return request.param, {"data_path": request.getfixturevalue("pjm_dir")}
    return request.param, {}


def _recorded(fn, *args, **kwargs):
    """Run ``fn`` and return the distinct warning messages it emitted (colour codes removed)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fn(*args, **kwargs)
    return {re.sub(r"\x1b\[[0-9;]*m", "", str(w.message)) for w in caught}


def _matches(messages, patterns):
    """Every message matches exactly one expected pattern and every pattern is used."""
    unmatched = [m for m in messages if not any(re.search(p, m) for p in patterns)]
    unused = [p for p in patterns if not any(re.search(p, m) for m in messages)]
    return unmatched, unused


# -- the registry ------------------------------------------------------------------------------


def test_ids_are_registered_on_import_and_registration_is_idempotent():
    assert set(ENV_IDS) == {PJM_ID, ARIMA_ID}
    before = {env_id: gym.spec(env_id) for env_id in ENV_IDS}
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a second registration would warn "Overriding environment"
        register_envs()
        register_envs()
    for env_id in ENV_IDS:
        assert gym.spec(env_id) is before[env_id]
        assert gym.spec(env_id).entry_point == "battery_adv_env.envs.battery:BatteryStorageEnv"
        assert gym.spec(env_id).max_episode_steps is None  # the env truncates itself


def test_specs_carry_the_paper_settings(env_id_kwargs):
    env_id, kwargs = env_id_kwargs
    env = gym.make(env_id, **kwargs)
    base = env.unwrapped
    T = EXPECTED[env_id]["T"]
    assert isinstance(base, BatteryStorageEnv)
    assert (base.episode_length, base.forecast_horizon) == (T, T)
    assert env.action_space == gym.spaces.Box(*EXPECTED[env_id]["u"], shape=(1,), dtype=np.float64)
    assert env.observation_space["forecast"].shape == (T, 1)
    assert base.x0.tolist() == [1.0]
    paper = InputDrivenSystem.paper()
    for name in "ABCQR":
        np.testing.assert_array_equal(getattr(base.system, name), getattr(paper, name))
    obs, _ = env.reset(seed=0)
    steps, truncated = 0, False
    while not truncated:
        obs, _, terminated, truncated, _ = env.step(env.action_space.sample())
        steps += 1
        assert terminated is False
    assert steps == T
    assert obs["time"].tolist() == [T]
    env.close()


def test_arima_id_uses_the_arima_generator_with_seeds_from_np_random():
    from battery_adv_env.data import arima_series

    env = gym.make(ARIMA_ID)
    _, info = env.reset(seed=5)
    seed = info["window"]
    np.testing.assert_array_equal(env.unwrapped.real_demand[:, 0], arima_series(99, seed))
    _, info_again = env.reset(seed=5)
    assert info_again["window"] == seed
    _, info_other = env.reset(seed=6)
    assert info_other["window"] != seed
    obs, info = env.reset(options={"window": 3})
    assert info["window"] == 3
    np.testing.assert_array_equal(obs["forecast"][:, 0], arima_series(99, 3)[:50])
    env.close()


@pytest.mark.parametrize(
    ("window", "error", "match"),
    [
        (-1, ValueError, r"`options\['window'\]` must be a seed in \[0, 2\*\*32 - 1\], got -1"),
        (2**32, ValueError, r"must be a seed in \[0, 2\*\*32 - 1\]"),
        (
            "2015-01-01",
            TypeError,
            r"`options\['window'\]` must be an integer ARIMA seed, got '2015-01-01'",
        ),
    ],
)
def test_arima_bad_windows_raise(window, error, match):
    env = gym.make(ARIMA_ID)
    with pytest.raises(error, match=match):
        env.reset(seed=0, options={"window": window})


def test_pjm_id_gives_aep_load_in_gw_and_pins_timestamps(pjm_dir):
    import pandas as pd

    from battery_adv_env.data import load_pjm

    series = load_pjm("AEP", path=pjm_dir)
    env = gym.make(PJM_ID, data_path=pjm_dir)
    _, info = env.reset(seed=0, options={"window": "2015-03-01 00:00"})
    start = series.index.get_loc(pd.Timestamp("2015-03-01 00:00"))
    assert info["window"] == start
    assert info["window_start"] == pd.Timestamp("2015-03-01 00:00")
    np.testing.assert_array_equal(
        env.unwrapped.real_demand[:, 0], series.iloc[start : start + 239].to_numpy()
    )
    assert 5.0 < env.unwrapped.real_demand.mean() < 30.0  # AEP load is roughly 10-25 GW
    _, info = env.reset(seed=1)
    assert 0 <= info["window"] <= len(series) - 120
    env.close()


def test_pjm_region_can_be_chosen(pjm_dir):
    from battery_adv_env.data import load_pjm

    env = gym.make(PJM_ID, demand="pjm:DOM", region=None, data_path=pjm_dir)
    env.reset(seed=0, options={"window": 10})
    np.testing.assert_array_equal(
        env.unwrapped.real_demand[:, 0], load_pjm("DOM", path=pjm_dir).iloc[10:249].to_numpy()
    )


def test_make_kwargs_override_the_spec():
    env = gym.make(ARIMA_ID, episode_length=7, forecast_horizon=3, u_min=0.0, u_max=2.0)
    obs, _ = env.reset(seed=0)
    assert obs["forecast"].shape == (3, 1)
    flags = [env.step(np.array([1.0]))[3] for _ in range(7)]
    assert flags == [False] * 6 + [True]


def test_module_prefixed_id_imports_the_registration():
    env = gym.make("battery_adv_env.envs:" + ARIMA_ID)
    assert isinstance(env.unwrapped, BatteryStorageEnv)


# -- environment checkers ------------------------------------------------------------------------

GYM_EXPECTED = [
    r"Box observation space minimum value is -infinity",  # state and forecast are unbounded
    r"Box observation space maximum value is infinity",
    r"recommend using a symmetric and normalized space",  # the power limits, e.g. [10, 30]
]
SB3_EXPECTED = [
    r"observation forecast has an unconventional shape",  # (H, p): flatten for SB3 policies
    r"use a symmetric and normalized Box action space",
    r"action space has dtype float64",  # float64 keeps controller actions exact
]


def test_gymnasium_check_env(env_id_kwargs):
    env_id, kwargs = env_id_kwargs
    env = gym.make(env_id, **kwargs)
    unmatched, unused = _matches(_recorded(gym_check_env, env.unwrapped), GYM_EXPECTED)
    assert unmatched == []
    assert unused == []


def test_stable_baselines3_check_env(env_id_kwargs):
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env_id, kwargs = env_id_kwargs
    raw = gym.make(env_id, **kwargs).unwrapped
    unmatched, unused = _matches(_recorded(sb3_check_env, raw), SB3_EXPECTED)
    assert unmatched == []
    assert unused == []
    # The wrappers an SB3 agent would use silence every one of them.
    wrapped = RescaleAction(FlattenObservation(gym.make(env_id, **kwargs)), -1.0, 1.0)
    wrapped = TransformAction(
        wrapped,
        lambda a: np.asarray(a, dtype=np.float64),
        gym.spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32),
    )
    assert _recorded(sb3_check_env, wrapped) == set()


def test_rgb_rendering_through_make():
    env = gym.make(ARIMA_ID, render_mode="rgb_array")
    env.reset(seed=0)
    env.step(np.array([2.0]))
    frame = env.render()
    assert frame.dtype == np.uint8
    assert frame.shape[2] == 3
    assert frame.std() > 0
    env.close()


# -- vector envs ---------------------------------------------------------------------------------


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_make_vec_arima(mode):
    def run():
        envs = gym.make_vec(ARIMA_ID, num_envs=2, vectorization_mode=mode)
        obs, info = envs.reset(seed=[3, 4])
        assert obs["forecast"].shape == (2, 50, 1)
        assert obs["state"].tolist() == [[1.0], [1.0]]
        assert info["window"][0] != info["window"][1]
        rewards = []
        for _ in range(50):
            obs, reward, terminated, truncated, info = envs.step(np.full((2, 1), 3.0))
            rewards.append(reward)
        assert truncated.tolist() == [True, True]
        assert not terminated.any()
        assert info["violation"]["state"].shape == (2,)
        envs.close()
        return np.array(rewards), obs

    rewards_a, _ = run()
    rewards_b, _ = run()
    np.testing.assert_array_equal(rewards_a, rewards_b)
    # Sub-env k seeded with s behaves exactly as a single env seeded with s.
    single = gym.make(ARIMA_ID)
    single.reset(seed=4)
    expected = [single.step(np.array([3.0]))[1] for _ in range(50)]
    np.testing.assert_array_equal(rewards_a[:, 1], expected)


def test_make_vec_pjm_sync(pjm_dir):
    envs = gym.make_vec(PJM_ID, num_envs=2, vectorization_mode="sync", data_path=pjm_dir)
    obs, _ = envs.reset(seed=0)
    assert obs["forecast"].shape == (2, 120, 1)
    obs, reward, *_ = envs.step(np.full((2, 1), 20.0))
    assert reward.shape == (2,)
    assert np.all(reward < 0)
    envs.close()

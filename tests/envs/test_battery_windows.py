"""BatteryStorageEnv's seeding, demand windows, forecast content and copies of the inputs."""

import numpy as np
import pandas as pd

from battery_adv_env import InputDrivenSystem
from battery_adv_env.envs import BatteryStorageEnv
from tests.envs.battery_helpers import run_actions

# -- seeding, windows and forecast content ----------------------------------------------------


def _rollout(seed, demand, T=10, H=6, window=None):
    env = BatteryStorageEnv(demand=demand, episode_length=T, forecast_horizon=H)
    env.action_space.seed(0)
    actions = [env.action_space.sample() * 0 + 1.0 for _ in range(T)]
    options = None if window is None else {"window": window}
    return run_actions(env, actions, seed=seed, options=options), env


def test_same_seed_same_episode_and_different_seeds_differ():
    demand = np.random.default_rng(3).normal(size=500)
    (obs_a, rew_a, info_a, _), _ = _rollout(7, demand)
    (obs_b, rew_b, info_b, _), _ = _rollout(7, demand)
    (_, rew_c, info_c, _), _ = _rollout(8, demand)
    for a, b in zip(obs_a, obs_b, strict=True):
        for key in a:
            np.testing.assert_array_equal(a[key], b[key])
    np.testing.assert_array_equal(rew_a, rew_b)
    assert info_a[0]["window"] == info_b[0]["window"] != info_c[0]["window"]
    assert not np.array_equal(rew_a, rew_c)


def test_unseeded_resets_follow_the_seeded_generator_only():
    def starts():
        env = BatteryStorageEnv(demand=np.arange(1000.0), episode_length=5)
        env.reset(seed=0)
        return [env.reset()[1]["window"] for _ in range(30)]

    # NumPy's legacy global generator is used on purpose: the env must neither read nor advance it.
    np.random.seed(1)  # noqa: NPY002
    global_state = np.random.get_state()[1].copy()  # noqa: NPY002
    first = starts()
    np.random.seed(2)  # noqa: NPY002
    assert starts() == first
    assert len(set(first)) > 20
    np.random.seed(1)  # noqa: NPY002
    starts()
    np.testing.assert_array_equal(np.random.get_state()[1], global_state)  # noqa: NPY002


def test_window_option_pins_the_data_and_forecast_covers_the_tail():
    demand = np.arange(100.0) * 1.5
    T, H, k = 10, 6, 37
    (observations, _, infos, _), env = _rollout(0, demand, T, H, window=k)
    assert infos[0]["window"] == k
    np.testing.assert_array_equal(env.real_demand[:, 0], demand[k : k + T + H - 1])
    for t, obs in enumerate(observations[:T]):
        np.testing.assert_array_equal(obs["forecast"][:, 0], demand[k + t : k + t + H])
        np.testing.assert_array_equal(infos[t + 1]["demand"], demand[k + t : k + t + 1])
        assert obs["time"].tolist() == [t]
    # The terminal observation (t = T) repeats the last value of the T + H - 1 window.
    last = observations[T]["forecast"][:, 0]
    np.testing.assert_array_equal(
        last, np.append(demand[k + T : k + T + H - 1], demand[k + T + H - 2])
    )


def test_forecast_is_padded_with_the_last_value_where_the_data_end():
    demand = np.array([1.0, 2.0, 3.0, 4.0, 5.0])
    env = BatteryStorageEnv(demand=demand, episode_length=3, forecast_horizon=4)
    obs, _ = env.reset(seed=0, options={"window": 2})  # the last admissible start, L - T
    np.testing.assert_array_equal(env.real_demand[:, 0], [3.0, 4.0, 5.0, 5.0, 5.0, 5.0])
    np.testing.assert_array_equal(obs["forecast"][:, 0], [3.0, 4.0, 5.0, 5.0])
    obs, *_ = env.step(np.array([0.0]))
    np.testing.assert_array_equal(obs["forecast"][:, 0], [4.0, 5.0, 5.0, 5.0])


def test_random_windows_keep_the_episode_inside_the_data():
    demand = np.arange(8.0)
    env = BatteryStorageEnv(demand=demand, episode_length=6, forecast_horizon=2)
    starts = {env.reset(seed=s)[1]["window"] for s in range(60)}
    assert starts == {0, 1, 2}


def test_pandas_series_window_by_timestamp_and_position():
    index = pd.date_range("2015-01-01", periods=300, freq="h")
    series = pd.Series(np.linspace(10.0, 20.0, 300), index=index)
    env = BatteryStorageEnv(demand=series, episode_length=24, forecast_horizon=12)
    _, info = env.reset(seed=0, options={"window": "2015-01-03 05:00"})
    assert info["window"] == 53
    assert info["window_start"] == pd.Timestamp("2015-01-03 05:00")
    np.testing.assert_array_equal(env.real_demand[:, 0], series.iloc[53 : 53 + 35].to_numpy())
    _, info = env.reset(options={"window": pd.Timestamp("2015-01-02")})
    assert info["window"] == 24
    _, info = env.reset(options={"window": 7})
    assert info["window_start"] == index[7]


def test_dataframe_gives_vector_demand_and_labels_pin_windows():
    rng = np.random.default_rng(4)
    system = InputDrivenSystem(np.eye(2), -np.eye(2), np.eye(2), np.eye(2), np.eye(2))
    frame = pd.DataFrame(rng.normal(size=(30, 2)), index=[f"h{i}" for i in range(30)])
    env = BatteryStorageEnv(system=system, demand=frame, episode_length=5, forecast_horizon=3)
    obs, info = env.reset(seed=0, options={"window": "h4"})
    assert info["window"] == 4
    np.testing.assert_array_equal(obs["forecast"], frame.to_numpy()[4:7])
    assert obs["state"].shape == (2,)


def test_user_inputs_are_not_modified_and_are_copied():
    demand = np.linspace(1.0, 2.0, 20)
    series = pd.Series(demand.copy(), index=pd.date_range("2020", periods=20, freq="h"))
    x0 = np.array([3.0])
    u_max = np.array([4.0])
    keep = demand.copy()
    env = BatteryStorageEnv(demand=demand, episode_length=5, x0=x0, u_min=-4.0, u_max=u_max)
    env_s = BatteryStorageEnv(demand=series, episode_length=5)
    demand[:] = -1.0  # changing the user's array afterwards does not reach the env
    x0[0] = 0.0
    u_max[0] = 0.0
    obs, _ = env.reset(seed=0, options={"window": 0})
    np.testing.assert_array_equal(obs["forecast"][:, 0], keep[:5])
    assert obs["state"].tolist() == [3.0]
    assert env.action_space.high.tolist() == [4.0]
    run_actions(env_s, [np.array([9.0])] * 5, seed=0)
    np.testing.assert_array_equal(series.to_numpy(), keep)
    env.real_demand[:] = 100.0  # a copy: the episode's demand is unchanged
    np.testing.assert_array_equal(env.real_demand[:5, 0], keep[:5])

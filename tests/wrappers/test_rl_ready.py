import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

import battery_adv_env.envs  # noqa: F401  (registers the ids)
from battery_adv_env.control import MPCConstraints, MPCController
from battery_adv_env.envs import ENV_IDS, BatteryStorageEnv
from battery_adv_env.envs.rl_standard import RL_READY_CONSTANTS, ObservationScaling
from battery_adv_env.wrappers import RLReady

ARIMA_ID = "BatteryAdv/BatteryStorageARIMA-v0"


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_both_checkers_accept_every_battery_id_without_a_warning(env_id):
    from gymnasium.utils.env_checker import check_env as gym_check
    from stable_baselines3.common.env_checker import check_env as sb3_check

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check(RLReady(gym.make(env_id)))
        sb3_check(RLReady(gym.make(env_id)), warn=True)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_unwrapped_is_the_standard_and_the_battery_reads_through(env_id):
    inner = gym.make(env_id)
    env = RLReady(inner)
    assert env.unwrapped is env
    assert env.battery is inner.unwrapped
    # public attributes of the battery read through; private ones do not
    assert env.unwrapped.system is inner.unwrapped.system
    assert env.get_wrapper_attr("episode_length") == inner.unwrapped.episode_length
    with pytest.raises(AttributeError):
        _ = env._private_name_of_nobody
    # seeding goes to the battery's generator (what Gymnasium's checker reads)
    env.reset(seed=3)
    assert env._np_random is inner.unwrapped._np_random
    a = env.battery.np_random.random()
    env.reset(seed=3)
    assert env.battery.np_random.random() == a


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_the_spaces_are_the_standard(env_id):
    env = RLReady(gym.make(env_id))
    base = env.unwrapped
    H, p, n = base.forecast_horizon, base.system.p, base.system.n
    assert env.action_space == spaces.Box(-1.0, 1.0, (base.system.m,), np.float32)
    box = env.observation_space
    assert (box.shape, box.dtype) == ((H * p + n + 1,), np.float32)
    assert np.all(np.isfinite(box.low))
    assert np.all(np.isfinite(box.high))
    bound = RL_READY_CONSTANTS[env_id].bound
    np.testing.assert_array_equal(box.high, [bound] * (H * p + n) + [1.0])
    np.testing.assert_array_equal(box.low, [-bound] * (H * p + n) + [0.0])


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_the_constants_are_the_box_and_one_over_T_unit_squared(env_id):
    kwargs = gym.spec(env_id).kwargs
    c = RL_READY_CONSTANTS[env_id]
    assert c.loc == (kwargs["u_min"] + kwargs["u_max"]) / 2
    assert c.unit == (kwargs["u_max"] - kwargs["u_min"]) / 2
    assert c.reward_scale == pytest.approx(1.0 / (kwargs["episode_length"] * c.unit**2))


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_stepping_equals_the_raw_env_stepped_with_the_mapped_power(env_id):
    env = RLReady(gym.make(env_id))
    raw = gym.make(env_id)
    c = RL_READY_CONSTANTS[env_id]
    u_min, u_max = raw.unwrapped.u_min, raw.unwrapped.u_max
    T = raw.unwrapped.episode_length
    obs, _ = env.reset(seed=3)
    obs_r, _ = raw.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(6):
        expected = np.concatenate(
            [
                (obs_r["forecast"].ravel() - c.loc) / c.unit,
                obs_r["state"] / c.unit,
                obs_r["time"] / T,
            ]
        )
        np.testing.assert_allclose(obs, np.clip(expected, -c.bound, c.bound), rtol=1e-6)
        a = rng.uniform(-1.0, 1.0, 1).astype(np.float32)
        obs, r, _, trunc, info = env.step(a)
        u = u_min + (float(a[0]) + 1.0) / 2.0 * (u_max - u_min)
        obs_r, r_r, _, trunc_r, info_r = raw.step(u)
        np.testing.assert_allclose(info["action"], info_r["action"], rtol=1e-12)
        assert r == pytest.approx(c.reward_scale * r_r, rel=1e-12)
        assert info["stage_cost"] == info_r["stage_cost"]
        assert trunc == trunc_r
        assert env.observation_space.contains(obs)


def test_the_flat_order_is_gymnasiums_flatten_of_the_dict():
    raw = gym.make(ARIMA_ID)
    env = RLReady(gym.make(ARIMA_ID))
    obs_r, _ = raw.reset(seed=0, options={"window": 2})
    obs, _ = env.reset(seed=0, options={"window": 2})
    flat = spaces.flatten(raw.observation_space, obs_r)
    np.testing.assert_allclose(obs, env.scaling(flat), rtol=0)


def test_actions_outside_the_box_and_clipped_observations_are_reported():
    demand = np.array([3.0, 50.0, 3.0, 3.0, 3.0, 3.0])
    base = BatteryStorageEnv(demand=demand, episode_length=3, u_min=1.0, u_max=5.0)
    env = RLReady(base, loc=3.0, unit=2.0, bound=5.0, reward_scale=1.0)
    obs, info = env.reset(seed=0, options={"window": 0})
    # the forecast (3, 50, 3) reads (0, 23.5, 0) in units of 2: one entry clipped to 5
    np.testing.assert_array_equal(obs, np.array([0.0, 5.0, 0.0, 0.5, 0.0], np.float32))
    assert info["obs_clipped"] == 1
    obs, _, _, _, info = env.step(np.array([3.0], np.float32))
    assert info["action_clipped"]
    assert info["action"].tolist() == [5.0]
    _, _, _, _, info = env.step(np.array([0.0], np.float32))
    assert not info["action_clipped"]
    assert info["action"].tolist() == [3.0]
    assert info["obs_clipped"] == 1  # the state x2 = -1 - 3 + 50 = 46 reads 23 > 5


def test_returns_of_the_mpc_are_order_one():
    env = RLReady(gym.make(ARIMA_ID))
    base = env.unwrapped
    mpc = MPCController(
        base.system,
        base.forecast_horizon,
        constraints=MPCConstraints(u_min=base.u_min, u_max=base.u_max),
    )
    returns = []
    for window in (1, 3, 4, 5, 6):  # ARIMA seeds whose demand stays near the box
        env.reset(seed=0, options={"window": window})
        total, done = 0.0, False
        while not done:
            raw = {"state": base.states[-1], "forecast": base.forecast, "time": [base.time]}
            a = 2.0 * (mpc.act(raw) - env.u_min) / (env.u_max - env.u_min) - 1.0
            _, r, _, done, _ = env.step(a.astype(np.float32))
            total += r
        returns.append(total)
    assert all(-10.0 < r < -0.1 for r in returns), returns


def test_the_wrapper_is_recorded_in_the_spec_and_trains_with_sb3():
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    env = RLReady(gym.make(ARIMA_ID))
    assert env.spec.additional_wrappers[-1].name == "RLReady"
    venv = make_vec_env(ARIMA_ID, n_envs=2, seed=0, wrapper_class=RLReady)
    model = PPO("MlpPolicy", venv, n_steps=32, batch_size=32, n_epochs=1, seed=0)
    model.learn(total_timesteps=64)
    action, _ = model.predict(venv.reset(), deterministic=True)
    assert action.shape == (2, 1)
    venv.close()


def test_bad_input_raises_a_typed_error_naming_the_argument():
    base = BatteryStorageEnv(demand=np.arange(10.0), episode_length=3, u_min=0.0, u_max=1.0)
    with pytest.raises(
        ValueError, match=r"`env` must be a battery id RLReady knows .* got id None"
    ):
        RLReady(base)
    with pytest.raises(ValueError, match=r"pass bound=, reward_scale= explicitly"):
        RLReady(base, loc=0.0, unit=1.0)
    with pytest.raises(ValueError, match=r"`unit` must be finite and > 0, got -1.0"):
        RLReady(gym.make(ARIMA_ID), unit=-1.0)
    with pytest.raises(TypeError, match=r"`env` must be a BatteryStorageEnv .* got str"):
        RLReady("BatteryAdv/BatteryStorage-v0")
    with pytest.raises(TypeError, match=r"`env` must keep BatteryStorageEnv's Dict observation"):
        RLReady(gym.wrappers.FlattenObservation(gym.make(ARIMA_ID)))
    unbounded = BatteryStorageEnv(demand=np.arange(10.0), episode_length=3)
    with pytest.raises(ValueError, match=r"`env` must have finite power limits"):
        RLReady(unbounded, loc=0.0, unit=1.0, bound=1.0, reward_scale=1.0)
    env = RLReady(gym.make(ARIMA_ID))
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"`action` must be 1 finite number\(s\) in \[-1, 1\]"):
        env.step(np.array([np.nan], np.float32))
    with pytest.raises(TypeError, match=r"`space` must be a Dict space with 'forecast'"):
        ObservationScaling(spaces.Box(0, 1), loc=0.0, unit=1.0, bound=1.0)


def test_the_zoo_schedules_decay_linearly_to_zero_and_one_update_is_one_minibatch():
    from agents.controller.ppo_defaults import ZOO_N_ENVS, ZOO_PPO
    from battery_adv_env.bench.rl import _hyperparams

    params = _hyperparams("zoo")
    for name, start in (("learning_rate", 1e-3), ("clip_range", 0.2)):
        for progress_remaining in (1.0, 0.5, 0.0):
            assert params[name](progress_remaining) == pytest.approx(start * progress_remaining)
    assert params["batch_size"] == ZOO_PPO["n_steps"] * ZOO_N_ENVS  # the zoo's 8 x 32 = 256
    assert _hyperparams("default") == {}
    assert _hyperparams({"gamma": 0.5}) == {"gamma": 0.5}


def test_the_bench_rejects_bad_input_naming_the_argument():
    from battery_adv_env.bench.rl import _hyperparams, train_ppo

    with pytest.raises(ValueError, match=r"`hyperparams` must be 'zoo', 'pendulum'"):
        _hyperparams("nope")
    with pytest.raises(ValueError, match=r"timesteps"):
        train_ppo(ARIMA_ID, timesteps=0)
    with pytest.raises(ValueError, match=r"seconds"):
        train_ppo(ARIMA_ID, seconds=-1.0)
    with pytest.raises(ValueError, match=r"n_envs"):
        train_ppo(ARIMA_ID, n_envs=0)

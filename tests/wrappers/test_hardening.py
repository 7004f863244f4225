"""Hostile inputs to `ForecastAttack`: seeds, bool/complex observations, pickled attacks."""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from battery_adv_env import InputDrivenSystem
from battery_adv_env.attacks import CostAttack, GradientAttack, RandomAttack
from battery_adv_env.control import LQRController, MPCConstraints, MPCController
from battery_adv_env.envs import BatteryStorageEnv
from battery_adv_env.wrappers import ForecastAttack

DEMAND = 2.0 + np.sin(np.arange(40) / 3.0)
T = 6


def make_env():
    return BatteryStorageEnv(demand=DEMAND, episode_length=T)


def episode(env, seed=0):
    obs, _ = env.reset(seed=seed, options={"window": 0})
    forecasts = [obs["forecast"]]
    done = False
    while not done:
        obs, _, term, trunc, _info = env.step(np.array([1.0]))
        forecasts.append(obs["forecast"])
        done = term or trunc
    return np.stack(forecasts)


@pytest.mark.parametrize(
    ("seed", "error", "match"),
    [
        (-1, ValueError, r"`seed` must be >= 0, got -1"),
        (2.5, TypeError, r"`seed` must be an integer, got 2\.5"),
        (True, TypeError, r"`seed` must be an integer"),
    ],
)
def test_reset_with_a_bad_seed_names_seed(seed, error, match):
    env = ForecastAttack(make_env(), RandomAttack(0.2, seed=0))
    with pytest.raises(error, match=match):
        env.reset(seed=seed)


class _BoolForecastEnv(gym.Env):
    """An env whose forecast is a bool (or complex) array: the wrapper must refuse it."""

    def __init__(self, dtype):
        self.dtype = dtype
        self.observation_space = spaces.Dict(
            {
                "state": spaces.Box(-np.inf, np.inf, shape=(1,), dtype=np.float64),
                "forecast": spaces.Box(-np.inf, np.inf, shape=(3, 1), dtype=np.float64),
            }
        )
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float64)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return {"state": np.zeros(1), "forecast": np.ones((3, 1), dtype=self.dtype)}, {}


@pytest.mark.parametrize(("dtype", "kind"), [(bool, "bool"), (complex, "complex")])
def test_bool_or_complex_forecast_observation_is_a_type_error(dtype, kind):
    env = ForecastAttack(_BoolForecastEnv(dtype), RandomAttack(0.2, seed=0))
    with pytest.raises(
        TypeError, match=rf"`observation\['forecast'\]` must be numeric \(real, not {kind}\)"
    ):
        env.reset(seed=0)


@pytest.mark.parametrize(
    "make_attack",
    [
        lambda: RandomAttack(0.3, seed=4),
        lambda: CostAttack(InputDrivenSystem.paper(), 0.3),
        lambda: GradientAttack(
            LQRController(InputDrivenSystem.paper(), T),
            "max_u",
            0.3,
            method="pgd",
            steps=2,
            restarts=1,
            seed=4,
        ),
        lambda: GradientAttack(
            MPCController(
                InputDrivenSystem.paper(), T, constraints=MPCConstraints(u_min=0.0, u_max=2.0)
            ),
            "cost",
            0.3,
            seed=4,
        ),
    ],
    ids=["random", "cost", "gradient-lqr", "gradient-mpc"],
)
@pytest.mark.parametrize("budget", ["window", "episode"])
def test_wrapper_attack_pickles_and_replays_the_same_episode(make_attack, budget):
    wrapped = ForecastAttack(make_env(), make_attack(), budget=budget)
    attack_copy = pickle.loads(pickle.dumps(wrapped.attack))
    twin = ForecastAttack(make_env(), attack_copy, budget=budget)
    np.testing.assert_array_equal(episode(wrapped), episode(twin))

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from gymnasium.utils.env_checker import check_env

from battery_adv_env import InputDrivenSystem
from battery_adv_env.attacks import NORMS, AttackResult, CostAttack, GradientAttack, RandomAttack
from battery_adv_env.control import LQRController
from battery_adv_env.envs import BatteryStorageEnv
from battery_adv_env.wrappers import ForecastAttack

ORD = {"l2": 2, "linf": np.inf, "l1": 1}
DEMAND = 2.0 + np.sin(np.arange(40) / 3.0)


def make_env(T=6, H=None):
    return BatteryStorageEnv(demand=DEMAND, episode_length=T, forecast_horizon=H)


def rollout(env, seed=0, action=1.0):
    obs, info = env.reset(seed=seed, options={"window": 0})
    records = [(obs, info, env.unwrapped.forecast)]
    done = False
    while not done:
        obs, _, term, trunc, info = env.step(np.array([action]))
        records.append((obs, info, env.unwrapped.forecast))
        done = term or trunc
    return records


@pytest.mark.parametrize("norm", NORMS)
def test_window_budget_every_step(norm):
    env = ForecastAttack(make_env(), RandomAttack(0.3, norm=norm, seed=0))
    records = rollout(env)
    assert len(records) == 7
    for obs, info, true in records:
        assert isinstance(info["attack"], AttackResult)
        size = np.linalg.norm((obs["forecast"] - true).ravel(), ORD[norm])
        assert size == pytest.approx(0.3, rel=1e-12)
        assert info["attack"].size == pytest.approx(size, rel=1e-12)


@pytest.mark.parametrize(
    ("norm", "share"), [("l2", 0.9 / np.sqrt(6)), ("l1", 0.9 / 6), ("linf", 0.9)]
)
def test_episode_budget_split(norm, share):
    env = ForecastAttack(make_env(), RandomAttack(0.9, norm=norm, seed=1), budget="episode")
    records = rollout(env)
    sizes = np.array(
        [np.linalg.norm((o["forecast"] - t).ravel(), ORD[norm]) for o, _, t in records]
    )
    np.testing.assert_allclose(sizes[:6], share, rtol=1e-12)
    total = {"l2": np.sqrt((sizes**2).sum()), "l1": sizes.sum(), "linf": sizes.max()}[norm]
    assert total <= 0.9 * (1 + 1e-12)
    # a new episode gets a fresh budget
    _obs, info = env.reset(seed=0, options={"window": 0})
    assert info["attack"].size == pytest.approx(share, rel=1e-12)


def test_episode_length_argument_and_errors():
    env = ForecastAttack(make_env(), RandomAttack(1.0, seed=0), budget="episode", episode_length=4)
    _obs, info = env.reset(seed=0)
    assert info["attack"].size == pytest.approx(0.5)
    with pytest.raises(ValueError, match="`budget` must be one of"):
        ForecastAttack(make_env(), RandomAttack(1.0), budget="step")
    with pytest.raises(ValueError, match="`episode_length` must be >= 1, got 0"):
        ForecastAttack(make_env(), RandomAttack(1.0), budget="episode", episode_length=0)
    with pytest.raises(TypeError, match="`attack` must be an Attack"):
        ForecastAttack(make_env(), "random")


def test_white_box_attack_in_the_receding_horizon_loop():
    system = InputDrivenSystem.paper()
    ctrl = LQRController(system, 4)
    env = ForecastAttack(make_env(T=5, H=6), GradientAttack(ctrl, "max_u", 0.2))
    obs, info = env.reset(seed=0, options={"window": 0})
    true = env.unwrapped.forecast
    # only the controller's 4 rows are attacked; the last rows pass through
    np.testing.assert_array_equal(obs["forecast"][4:], true[4:])
    assert info["attack"].target_after > info["attack"].target_before
    u = ctrl.act(obs)
    assert u == pytest.approx(ctrl.plan(obs["state"], obs["forecast"][:4]).u[0])
    with pytest.raises(ValueError, match="controller horizon 8 must be <= the forecast window 6"):
        ForecastAttack(make_env(T=5, H=6), GradientAttack(LQRController(system, 8), "max_u", 0.2))


def test_cost_attack_raises_the_episode_cost():
    env = ForecastAttack(make_env(T=8), CostAttack(InputDrivenSystem.paper(), 0.5))
    ctrl = LQRController(InputDrivenSystem.paper(), 8, replan=False)
    obs, _ = env.reset(seed=0, options={"window": 0})
    clean = make_env(T=8)
    clean_obs, _ = clean.reset(seed=0, options={"window": 0})
    attacked_return = clean_return = 0.0
    ctrl_clean = LQRController(InputDrivenSystem.paper(), 8, replan=False)
    for _ in range(8):
        obs, r, *_ = env.step(ctrl.act(obs))
        clean_obs, rc, *_ = clean.step(ctrl_clean.act(clean_obs))
        attacked_return += r
        clean_return += rc
    assert attacked_return < clean_return


def test_determinism_under_a_seed():
    runs = []
    for _ in range(2):
        env = ForecastAttack(make_env(), RandomAttack(0.4, seed=5))
        runs.append([o["forecast"] for o, _, _ in rollout(env)])
    for a, b in zip(*runs, strict=True):
        np.testing.assert_array_equal(a, b)


def test_check_env_and_spaces():
    inner = BatteryStorageEnv(demand=DEMAND, episode_length=6, u_min=-1.0, u_max=1.0)
    env = ForecastAttack(inner, RandomAttack(0.2, seed=0))
    with warnings.catch_warnings():  # the checker's advice on inf bounds and a missing spec
        warnings.filterwarnings("ignore", message=".*WARN", category=UserWarning)
        check_env(env.unwrapped)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    assert obs["forecast"].dtype == np.float64


class BoundedForecastEnv(gym.Env):
    """A tiny env with a float32, bounded forecast box."""

    def __init__(self):
        self.observation_space = spaces.Dict(
            {
                "state": spaces.Box(-np.inf, np.inf, (1,), np.float64),
                "forecast": spaces.Box(0.0, 10.0, (5, 1), np.float32),
            }
        )
        self.action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.bad = False

    def _obs(self):
        f = np.full((5, 1), 3.0 + 1.0 / 3.0, dtype=np.float32)
        if self.bad:
            f[2] = np.nan
        return {"state": np.zeros(1), "forecast": f}

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self._obs(), {}

    def step(self, action):
        return self._obs(), 0.0, False, False, {}


@pytest.mark.parametrize("norm", NORMS)
def test_narrow_dtype_and_bounds(norm):
    env = ForecastAttack(BoundedForecastEnv(), RandomAttack(1e-3, norm=norm, seed=0))
    assert np.isneginf(env.observation_space["forecast"].low).all()
    obs, _ = env.reset()
    assert obs["forecast"].dtype == np.float32
    true = np.full((5, 1), 3.0 + 1.0 / 3.0, dtype=np.float32).astype(np.float64)
    assert np.linalg.norm((obs["forecast"].astype(np.float64) - true).ravel(), ORD[norm]) <= 1e-3


def test_nan_forecast_is_rejected():
    inner = BoundedForecastEnv()
    env = ForecastAttack(inner, RandomAttack(0.1, seed=0))
    env.reset()
    inner.bad = True
    with pytest.raises(ValueError, match="`observation\\['forecast'\\]` must be finite"):
        env.step(np.zeros(1))


def test_wrong_observation_space():
    class Flat(gym.Env):
        observation_space = spaces.Box(-1.0, 1.0, (3,))
        action_space = spaces.Box(-1.0, 1.0, (1,))

    with pytest.raises(TypeError, match="Dict observation space with 'state' and 'forecast'"):
        ForecastAttack(Flat(), RandomAttack(0.1))


def test_make_vec_with_the_registered_arima_env():
    envs = gym.make_vec(
        "BatteryAdv/BatteryStorageARIMA-v0",
        num_envs=2,
        vectorization_mode="sync",
        wrappers=[lambda env: ForecastAttack(env, RandomAttack(0.5, seed=0), budget="episode")],
    )
    obs, info = envs.reset(seed=3)
    assert obs["forecast"].shape == (2, 50, 1)
    results = info["attack"]
    assert len(results) == 2
    assert all(r.size == pytest.approx(0.5 / np.sqrt(50)) for r in results)
    obs, _reward, _term, _trunc, info = envs.step(np.full((2, 1), 2.0))
    assert all(isinstance(r, AttackResult) for r in info["attack"])
    envs.close()


def test_record_constructor_args():
    attack = RandomAttack(0.1)
    env = ForecastAttack(make_env(), attack, budget="episode")
    saved = env._saved_kwargs
    assert isinstance(saved["attack"], RandomAttack)
    assert saved["attack"].delta == 0.1
    assert (saved["budget"], saved["episode_length"]) == ("episode", None)

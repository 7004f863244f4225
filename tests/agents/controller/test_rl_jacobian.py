"""`RLController.first_action_jacobians`: torch autograd through the policy, checked by differences.

The policies are untrained (random weights, tanh activations: a smooth map;
ReLU kinks would break the differences, not the derivative) and float32, so the
central differences use a step of 1e-2 demand units and a tolerance of 1e-3 of
the largest entry: float32 rounding of the policy's output (about
1e-7 (u_max - u_min) = 4e-7) over the step is 4e-5, plus the curvature over it.
"""

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from agents.controller.policy import (
    CONTROLLER_FORMAT,
    RL_READY_STANDARD,
    RLController,
    make_controller_env,
)
from battery_adv_env.attacks import ClosedLoopAttack, OnlineAttack
from battery_adv_env.envs import BatteryStorageEnv
from battery_adv_env.wrappers import ForecastAttack

ARIMA_ID = "BatteryAdv/BatteryStorageARIMA-v0"


def controller(algo):
    from stable_baselines3 import PPO, SAC

    env = make_controller_env(ARIMA_ID, episode_length=6, forecast_horizon=4)
    base = env.unwrapped
    meta = {
        "format": CONTROLLER_FORMAT,
        "algo": algo,
        "system": {k: getattr(base.system, k).tolist() for k in "ABCQR"},
        "window": 4,
        "episode_length": 6,
        "u_min": [1.0],
        "u_max": [5.0],
        "normalisation": {"standard": RL_READY_STANDARD, **env.get_wrapper_attr("scaling").params},
    }
    import torch

    cls = {"ppo": PPO, "sac": SAC}[algo]
    kwargs = {"policy_kwargs": {"activation_fn": torch.nn.Tanh}}
    if algo == "sac":
        kwargs["buffer_size"] = 100  # ForecastAttack deep-copies the attack and its victim
    return RLController(cls("MlpPolicy", env, seed=0, device="cpu", **kwargs), metadata=meta)


@pytest.fixture(scope="module", params=["ppo", "sac"])
def ctrl(request):
    return controller(request.param)


@pytest.fixture(scope="module")
def ppo():
    return controller("ppo")


def act(ctrl, x, W, t):
    return ctrl.act({"state": x, "forecast": W, "time": [t]})


def test_jacobians_match_central_differences(ctrl):
    rng = np.random.default_rng(0)
    x, W, t, h = np.array([0.7]), 3.0 + rng.normal(size=(4, 1)), 2, 1e-2
    fa = ctrl.first_action_jacobians(x, W, time=t)
    np.testing.assert_array_equal(fa.u, act(ctrl, x, W, t))
    dS = np.stack([(act(ctrl, x, W + h * e, t) - act(ctrl, x, W - h * e, t)) / (2 * h)
                   for e in np.eye(4).reshape(4, 4, 1)], axis=1)  # fmt: skip
    dx = (act(ctrl, x + h, W, t) - act(ctrl, x - h, W, t))[:, None] / (2 * h)
    scale = max(1e-3, float(np.max(np.abs(dS))), float(np.max(np.abs(dx))))
    assert np.max(np.abs(fa.forecast - dS)) <= 1e-3 * scale
    assert np.max(np.abs(fa.state - dx)) <= 1e-3 * scale
    assert np.any(fa.forecast != 0.0)


def test_clipped_observations_have_no_derivative(ctrl):
    W = np.array([[3.0], [3.0], [50.0], [3.0]])  # (50 - 3) / 2 > 10 units: the scaling clips
    fa = ctrl.first_action_jacobians(np.array([30.0]), W, time=0)  # 30 / 2 > 10: clipped too
    assert fa.forecast[0, 2] == 0.0
    assert fa.state[0, 0] == 0.0


def episode_under(ctrl, S, attack):
    env = BatteryStorageEnv(demand=S, episode_length=6, forecast_horizon=4, u_min=1.0, u_max=5.0)
    env = ForecastAttack(env, attack)
    obs, info = env.reset(seed=0, options={"window": 0})
    sizes = []
    for _ in range(6):
        sizes.append(info["attack"].size)
        obs, _, _, _, info = env.step(ctrl.act(obs))
    u, x = env.unwrapped.actions, env.unwrapped.states
    return float(np.sum(x**2) + np.sum(u**2)), np.array(sizes)


def test_the_closed_loop_attacks_run_against_the_rl_controller(ppo):
    ctrl, S = ppo, 3.0 + np.sin(np.arange(12.0))
    res = ClosedLoopAttack(ctrl, 0.5, steps=3, seed=0).perturb_episode(S, 1.0, 6)
    assert res.target_after >= res.target_before
    cost, sizes = episode_under(ctrl, S, res.replay())  # the env agrees with the attack
    assert cost == res.target_after
    np.testing.assert_array_equal(sizes, res.sizes)
    _, sizes = episode_under(ctrl, S, OnlineAttack(ctrl, 0.5))
    assert np.all(sizes <= 0.5)

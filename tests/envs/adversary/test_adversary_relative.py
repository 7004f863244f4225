"""The sequential mode's default reward: the realised cost increase in units of the clean loop's.

Every expected value here is recomputed by hand through the plant (``x' = x - u + S``,
``J = x_0^2 + sum_t x_{t+1}^2 + u_t^2``) with an independently built MPC, not read from the env.
"""

import math

import numpy as np
import pytest

from battery_adv_env import InputDrivenSystem
from battery_adv_env.control import MPCConstraints, MPCController
from battery_adv_env.data import arima_series
from battery_adv_env.envs.adversary.env import AdversaryEnv
from battery_adv_env.envs.adversary.reward import default_reward_scale, relative_reward_scale
from battery_adv_env.envs.adversary.spaces import perturbation_from_action

PAPER = InputDrivenSystem.paper()
T = 8


def small_env(**kwargs):
    kwargs.setdefault("env_kwargs", {"episode_length": T})
    return AdversaryEnv(
        env="BatteryAdv/BatteryStorageARIMA-v0", victim="mpc", mode="sequential", **kwargs
    )


def _episode(S_real, d_per_step):
    """The realised cost and ||u||_1 of the box MPC's closed loop, each window shifted by ``d``."""
    ctrl = MPCController(PAPER, T, constraints=MPCConstraints(u_min=1.0, u_max=5.0))
    x, cost, l1 = 1.0, 1.0, 0.0
    for t in range(T):
        plan = ctrl.plan(np.array([x]), S_real[t : t + T] + d_per_step)
        u = float(np.clip(plan.u[0, 0], 1.0, 5.0))
        x = x - u + S_real[t]
        cost += x * x + u * u
        l1 += abs(u)
    return cost, l1


def _run(env, action, seed):
    _, info = env.reset(seed=seed)
    scale, rewards, done = info["reward_scale"], [], False
    while not done:
        _, r, done, _, step_info = env.step(action)
        assert step_info["reward_scale"] == scale
        rewards.append(r)
    return info, scale, np.array(rewards), step_info


@pytest.mark.parametrize("seed", [0, 3])
def test_the_default_scale_is_the_clean_closed_loops_cost_per_step(seed):
    env = small_env(delta=0.5)
    assert env.relative_reward
    assert math.isnan(env.reward_scale)  # no episode yet
    a = np.cos(np.arange(8.0)).astype(np.float32)
    info, scale, rewards, last = _run(env, a, seed)
    S = arima_series(2 * T - 1, info["window"])
    clean, _ = _episode(S, 0.0)
    attacked, _ = _episode(S, perturbation_from_action(a, 0.5))
    assert attacked > clean  # the check below is not 0 == 0
    assert scale == pytest.approx(clean / T, rel=1e-10)
    assert env.reward_scale == scale
    # the return is T times the relative increase of the realised cost
    assert rewards.sum() == pytest.approx(T * (attacked - clean) / clean, rel=1e-8)
    assert last["increase"] == pytest.approx(attacked - clean, rel=1e-8)


def test_each_step_reward_is_its_extra_stage_cost_over_the_clean_loops():
    env = small_env(delta=1.0)
    a = np.ones(8, dtype=np.float32)
    info, scale, rewards, _ = _run(env, a, 1)
    S = arima_series(2 * T - 1, info["window"])
    ctrl = MPCController(PAPER, T, constraints=MPCConstraints(u_min=1.0, u_max=5.0))
    stages = []
    for d in (0.0, perturbation_from_action(a, 1.0)):
        x, out = 1.0, []
        for t in range(T):
            u = float(np.clip(ctrl.plan(np.array([x]), S[t : t + T] + d).u[0, 0], 1.0, 5.0))
            x = x - u + S[t]
            out.append(x * x + u * u)
        stages.append(np.array(out))
    np.testing.assert_allclose(rewards, (stages[1] - stages[0]) / scale, rtol=1e-7, atol=1e-9)


def test_a_float_scale_is_used_as_is_and_the_l1_target_is_relative_too():
    env = small_env(delta=0.5, reward_scale=3.0)
    assert not env.relative_reward
    assert env.reward_scale == 3.0
    a = np.sin(np.arange(8.0) + 1.0).astype(np.float32)
    info, scale, rewards, last = _run(env, a, 2)
    assert scale == 3.0
    assert rewards.sum() * 3.0 == pytest.approx(last["increase"], rel=1e-9, abs=1e-12)
    env = small_env(delta=0.5, target="l1_u")
    info, scale, rewards, last = _run(env, a, 2)
    S = arima_series(2 * T - 1, info["window"])
    (_, l1_clean), (_, l1_att) = _episode(S, 0.0), _episode(S, perturbation_from_action(a, 0.5))
    assert scale == pytest.approx(l1_clean / T, rel=1e-10)
    assert rewards.sum() == pytest.approx(T * (l1_att - l1_clean) / l1_clean, rel=1e-8, abs=1e-10)


def test_the_one_shot_default_is_still_theorem_1s_constant():
    env = AdversaryEnv(delta=0.5)
    lam1, _ = PAPER.lift(50).dominant_eig()
    assert not env.relative_reward
    assert env.reward_scale == pytest.approx(0.25 * lam1)
    assert env.reset(seed=0)[1]["reward_scale"] == env.reward_scale


def test_relative_reward_scale_per_target_and_its_fallback():
    assert relative_reward_scale("cost", 120.0, 12, 7.0) == 10.0
    assert relative_reward_scale("l1_u", -30.0, 3, 7.0) == 10.0
    assert relative_reward_scale("max_u", -2.5, 50, 7.0) == 2.5
    assert relative_reward_scale("min_u", 4.0, 50, 7.0) == 4.0
    for bad in (0.0, float("nan"), float("inf"), 1e-15):
        assert relative_reward_scale("cost", bad, 10, 7.0) == 7.0
    fallback = default_reward_scale(PAPER, T, 1.0, "l2", "max_u")
    env = small_env(target="max_u", delta=1.0)
    _, info = env.reset(seed=0)
    expected = relative_reward_scale("max_u", info["target_before"], T, fallback)
    assert info["reward_scale"] == expected == abs(info["target_before"])

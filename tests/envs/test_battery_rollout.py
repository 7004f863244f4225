"""BatteryStorageEnv's rollout: the return is -(J - x0' Q x0), controllers through the env."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from battery_adv_env import InputDrivenSystem
from battery_adv_env.control.base import Controller, Plan
from battery_adv_env.envs import BatteryStorageEnv
from tests.envs.battery_helpers import run_actions
from tests.strategies import systems

PAPER = InputDrivenSystem.paper()


# -- the return is -(J - x0' Q x0) and the states are the real rollout ---------------------------


@settings(max_examples=40, deadline=None)
@given(systems(), st.integers(1, 12), st.integers(1, 8), st.integers(0, 5), st.data())
def test_return_equals_minus_cost_and_states_equal_rollout(sys_rng, T, H, extra, data):
    system, rng = sys_rng
    demand = rng.normal(size=(T + extra, system.p)) * 3.0
    x0 = rng.normal(size=system.n)
    env = BatteryStorageEnv(system=system, demand=demand, episode_length=T, forecast_horizon=H)
    u = rng.normal(size=(T, system.m)) * data.draw(st.floats(0.1, 10.0))
    _, rewards, infos, flags = run_actions(
        env, u, seed=data.draw(st.integers(0, 2**31)), options={"x0": x0}
    )
    S = env.real_demand[:T]
    J = system.cost(u, S, x0)
    assert rewards.sum() == pytest.approx(-(J - x0 @ system.Q @ x0), rel=1e-12, abs=1e-12)
    np.testing.assert_allclose(env.states, system.rollout(x0, u, S), rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(env.actions, u)
    np.testing.assert_array_equal(np.array([i["demand"] for i in infos[1:]]), S)
    assert flags == [(False, False)] * (T - 1) + [(False, True)]


def test_paper_system_rollout_is_exact():
    rng = np.random.default_rng(0)
    demand = rng.uniform(10.0, 25.0, size=200)
    env = BatteryStorageEnv(demand=demand, episode_length=40, u_min=10.0, u_max=30.0)
    u = rng.uniform(10.0, 30.0, size=(40, 1))
    _, rewards, _, _ = run_actions(env, u, seed=4)
    S = env.real_demand[:40]
    np.testing.assert_array_equal(env.states, PAPER.rollout(1.0, u, S))
    x = PAPER.rollout(1.0, u, S)
    np.testing.assert_array_equal(-rewards, x[1:, 0] ** 2 + u[:, 0] ** 2)


def test_rewards_are_stage_costs():
    env = BatteryStorageEnv(demand=np.array([2.0, 2.0, 3.0]), episode_length=2, forecast_horizon=1)
    env.reset(seed=0, options={"window": 0, "x0": [0.5]})
    _, reward, _, _, info = env.step(np.array([1.0]))  # x1 = 0.5 - 1 + 2 = 1.5
    assert reward == -(1.5**2 + 1.0**2)
    assert info["stage_cost"] == -reward
    assert info["time"] == 1


# -- a controller driving the env through Controller.act ------------------------------------------


class ClosedFormLQR(Controller):
    """u* = -K^-1 k(x0, S_hat), computed from the lifted system in the test."""

    def plan(self, x0, forecast):
        x0, forecast = self._check_inputs(x0, forecast)
        lifted = self.system.lift(self.horizon)
        u = -np.linalg.solve(lifted.K, lifted.k(x0, forecast.reshape(-1)))
        u = u.reshape(self.horizon, self.system.m)
        return Plan(u=u, x=self.system.rollout(x0, u, forecast), status="optimal", objective=0.0)


def test_open_loop_controller_reproduces_the_array_based_cost():
    rng = np.random.default_rng(1)
    T = 30
    demand = 15.0 + 3.0 * np.sin(np.arange(300) / 5.0) + rng.normal(size=300)
    env = BatteryStorageEnv(demand=demand, episode_length=T)
    ctrl = ClosedFormLQR(PAPER, T, replan=False)
    obs, _ = env.reset(seed=9)
    S = env.real_demand[:T]
    total, truncated = 0.0, False
    while not truncated:
        obs, reward, _, truncated, _ = env.step(ctrl.act(obs))
        total += reward
    lifted = PAPER.lift(T)
    u_star = -np.linalg.solve(lifted.K, lifted.k(np.ones(1), S.reshape(-1))).reshape(T, 1)
    np.testing.assert_array_equal(env.actions, u_star)
    assert total == pytest.approx(-(PAPER.cost(u_star, S, 1.0) - 1.0), rel=1e-12)


def test_receding_horizon_controller_plans_on_each_window():
    rng = np.random.default_rng(2)
    T, H = 8, 5
    env = BatteryStorageEnv(demand=rng.normal(size=40), episode_length=T, forecast_horizon=H)
    ctrl = ClosedFormLQR(PAPER, H, replan=True)
    obs, _ = env.reset(seed=0)
    real = env.real_demand
    for t in range(T):
        expected = ctrl.plan(env.states[-1], real[t : t + H]).u[0]
        u = ctrl.act(obs)
        np.testing.assert_array_equal(u, expected)
        obs, *_ = env.step(u)


def test_package_lqr_through_the_env_reproduces_its_array_plan_exactly():
    # The float64 observation carries the forecast without rounding, so a controller fed by the
    # env plans on exactly the numbers an array-based experiment would use.
    from battery_adv_env.control import LQRController

    T = 25
    demand = np.random.default_rng(5).uniform(10.0, 20.0, size=200)
    env = BatteryStorageEnv(demand=demand, episode_length=T)
    ctrl = LQRController(PAPER, T, replan=False)
    obs, _ = env.reset(seed=1)
    plan = ctrl.plan(1.0, env.real_demand[:T])
    total, truncated = 0.0, False
    while not truncated:
        obs, reward, _, truncated, _ = env.step(ctrl.act(obs))
        total += reward
    np.testing.assert_array_equal(env.actions, plan.u)
    np.testing.assert_array_equal(env.states, plan.x)
    assert total == pytest.approx(-(PAPER.cost(plan.u, env.real_demand[:T], 1.0) - 1.0), rel=1e-12)


def test_mpc_driven_by_the_env_reproduces_its_array_plans_exactly():
    from battery_adv_env.control import MPCConstraints, MPCController

    T, H = 24, 12
    demand = 17.0 + 6.0 * np.sin(np.arange(100) / 4.0)
    bounds = {"u_min": 10.0, "u_max": 30.0}
    env = BatteryStorageEnv(demand=demand, episode_length=T, forecast_horizon=H, **bounds)
    open_loop = MPCController(
        PAPER,
        H,
        constraints=MPCConstraints(energy_budget=150.0, **bounds),
        replan=False,
    )
    receding = MPCController(
        PAPER,
        H,
        constraints=MPCConstraints(energy_budget=150.0, **bounds),
        replan=True,
    )
    obs, _ = env.reset(seed=0, options={"window": 3})
    real = env.real_demand
    first = open_loop.plan(1.0, real[:H])
    assert first.status == "optimal"
    for t in range(H):
        u = open_loop.act(obs)
        np.testing.assert_array_equal(u, first.u[t])
        np.testing.assert_array_equal(
            receding.act(obs), receding.plan(env.states[-1], real[t : t + H]).u[0]
        )
        obs, _, _, _, info = env.step(u)
        assert info["action_clipped"] is False
    np.testing.assert_array_equal(env.states, first.x)  # perfect forecast: the plan's prediction
    assert info["energy_used"] == pytest.approx(np.abs(first.u).sum(), rel=1e-14)
    assert info["violation"]["energy"] <= 1e-9

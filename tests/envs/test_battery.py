import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from battery_adv_env import InputDrivenSystem
from battery_adv_env.control.base import Controller, Plan
from battery_adv_env.envs import BatteryStorageEnv
from tests.strategies import systems

PAPER = InputDrivenSystem.paper()


def _run(env, actions, **reset_kwargs):
    """Reset, apply ``actions`` and return (observations, rewards, infos, flags)."""
    obs, info = env.reset(**reset_kwargs)
    observations, rewards, infos, flags = [obs], [], [info], []
    for u in actions:
        obs, reward, terminated, truncated, info = env.step(u)
        observations.append(obs)
        rewards.append(reward)
        infos.append(info)
        flags.append((terminated, truncated))
    return observations, np.array(rewards), infos, flags


# -- the return is -(J - x0' Q x0) and the states are the real rollout ---------------------------


@settings(max_examples=40, deadline=None)
@given(systems(), st.integers(1, 12), st.integers(1, 8), st.integers(0, 5), st.data())
def test_return_equals_minus_cost_and_states_equal_rollout(sys_rng, T, H, extra, data):
    system, rng = sys_rng
    demand = rng.normal(size=(T + extra, system.p)) * 3.0
    x0 = rng.normal(size=system.n)
    env = BatteryStorageEnv(system=system, demand=demand, episode_length=T, forecast_horizon=H)
    u = rng.normal(size=(T, system.m)) * data.draw(st.floats(0.1, 10.0))
    _, rewards, infos, flags = _run(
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
    _, rewards, _, _ = _run(env, u, seed=4)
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
    from battery_adv_env.control import MPCController

    T, H = 24, 12
    demand = 17.0 + 6.0 * np.sin(np.arange(100) / 4.0)
    bounds = {"u_min": 10.0, "u_max": 30.0}
    env = BatteryStorageEnv(demand=demand, episode_length=T, forecast_horizon=H, **bounds)
    open_loop = MPCController(PAPER, H, replan=False, energy_budget=150.0, **bounds)
    receding = MPCController(PAPER, H, replan=True, energy_budget=150.0, **bounds)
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


# -- seeding, windows and forecast content ----------------------------------------------------


def _rollout(seed, demand, T=10, H=6, window=None):
    env = BatteryStorageEnv(demand=demand, episode_length=T, forecast_horizon=H)
    env.action_space.seed(0)
    actions = [env.action_space.sample() * 0 + 1.0 for _ in range(T)]
    options = None if window is None else {"window": window}
    return _run(env, actions, seed=seed, options=options), env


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
    _run(env_s, [np.array([9.0])] * 5, seed=0)
    np.testing.assert_array_equal(series.to_numpy(), keep)
    env.real_demand[:] = 100.0  # a copy: the episode's demand is unchanged
    np.testing.assert_array_equal(env.real_demand[:5, 0], keep[:5])


# -- actions, violations and episode end -------------------------------------------------------


def test_out_of_bounds_actions_are_clipped_and_flagged():
    env = BatteryStorageEnv(demand=np.full(10, 2.0), episode_length=3, u_min=1.0, u_max=5.0)
    env.reset(seed=0)
    obs, reward, _, _, info = env.step(np.array([9.0]))
    assert info["action_clipped"] is True
    assert info["action"].tolist() == [5.0]
    assert obs["state"].tolist() == [1.0 - 5.0 + 2.0]
    assert reward == -((1.0 - 5.0 + 2.0) ** 2 + 25.0)
    _, _, _, _, info = env.step(np.array([-3.0]))
    assert info["action"].tolist() == [1.0]
    _, _, _, _, info = env.step(3.0)  # a scalar is accepted when m == 1
    assert info["action_clipped"] is False
    assert env.actions[:, 0].tolist() == [5.0, 1.0, 3.0]


def test_violation_info_tracks_state_bounds_and_energy_budget():
    env = BatteryStorageEnv(
        demand=np.zeros(10), episode_length=4, x0=[0.0], x_min=-1.0, x_max=0.5, energy_budget=2.5
    )
    env.reset(seed=0)
    u = [-2.0, 1.0, 0.5, 4.0]  # x = 0, 2, 1, 0.5, -3.5; |u| so far = 2, 3, 3.5, 7.5
    viol = [env.step(np.array([a]))[4] for a in u]
    assert [i["violation"]["state"] for i in viol] == [1.5, 0.5, 0.0, 2.5]
    assert [i["energy_used"] for i in viol] == [2.0, 3.0, 3.5, 7.5]
    assert [i["violation"]["energy"] for i in viol] == [0.0, 0.5, 1.0, 5.0]


def test_no_bounds_report_zero_violation():
    env = BatteryStorageEnv(demand=np.zeros(5), episode_length=2)
    env.reset(seed=0)
    info = env.step(np.array([100.0]))[4]
    assert info["violation"] == {"state": 0.0, "energy": 0.0}


def test_step_after_the_end_and_before_reset_raise():
    env = BatteryStorageEnv(demand=np.zeros(5), episode_length=2)
    with pytest.raises(RuntimeError, match=r"call reset\(\) before step\(\)"):
        env.step(np.zeros(1))
    env.reset(seed=0)
    env.step(np.zeros(1))
    assert env.step(np.zeros(1))[3] is True
    with pytest.raises(RuntimeError, match=r"the episode ended at t=2; call reset\(\)"):
        env.step(np.zeros(1))
    env.reset()
    assert env.time == 0


@pytest.mark.parametrize(
    ("action", "error", "match"),
    [
        (np.zeros(2), ValueError, r"`action` must have shape \(1,\), got shape \(2,\)"),
        (np.zeros((1, 1)), ValueError, r"`action` must have shape \(1,\), got shape \(1, 1\)"),
        (np.array([np.nan]), ValueError, r"`action` must be finite, got \[nan\]"),
        ("up", TypeError, r"`action` must be numeric with shape \(1,\), got 'up'"),
    ],
)
def test_bad_actions_raise(action, error, match):
    env = BatteryStorageEnv(demand=np.zeros(5), episode_length=2)
    env.reset(seed=0)
    with pytest.raises(error, match=match):
        env.step(action)


def test_observations_lie_in_the_space_up_to_the_terminal_one():
    env = BatteryStorageEnv(demand=np.arange(30.0), episode_length=6, u_min=0.0, u_max=3.0)
    env.action_space.seed(1)
    observations, *_ = _run(env, [env.action_space.sample() for _ in range(6)], seed=2)
    assert all(env.observation_space.contains(o) for o in observations)
    assert observations[-1]["time"].dtype == np.int64
    assert observations[-1]["time"].tolist() == [6]


# -- rendering ---------------------------------------------------------------------------------


def test_render_returns_a_non_empty_rgb_frame():
    env = BatteryStorageEnv(
        demand=np.sin(np.arange(40.0)),
        episode_length=8,
        u_min=-1.0,
        u_max=1.0,
        render_mode="rgb_array",
    )
    env.reset(seed=0)
    first = env.render()
    for _ in range(4):
        env.step(np.array([0.5]))
    frame = env.render()
    assert frame.dtype == np.uint8
    assert frame.ndim == 3
    assert frame.shape[2] == 3
    assert frame.shape[0] > 100
    assert frame.shape[1] > 100
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 10  # more than a blank canvas
    assert not np.array_equal(first, frame)  # the states and actions so far are drawn
    env.close()


def test_render_without_mode_returns_none_and_before_reset_raises():
    assert BatteryStorageEnv(demand=np.zeros(5), episode_length=2).render() is None
    env = BatteryStorageEnv(demand=np.zeros(5), episode_length=2, render_mode="rgb_array")
    with pytest.raises(RuntimeError, match=r"call reset\(\) before render\(\)"):
        env.render()


def test_episode_views_before_reset_raise():
    env = BatteryStorageEnv(demand=np.zeros(5), episode_length=2)
    for name in ("real_demand", "states", "actions", "forecast"):
        with pytest.raises(RuntimeError, match=rf"call reset\(\) before {name}"):
            getattr(env, name)


# -- bad arguments -----------------------------------------------------------------------------

SHORT = np.zeros(10)


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"system": "paper"}, TypeError, r"`system` must be an InputDrivenSystem, got str"),
        ({"episode_length": 0}, ValueError, r"`episode_length` must be >= 1, got 0"),
        ({"episode_length": 2.5}, TypeError, r"`episode_length` must be an integer, got 2.5"),
        ({"forecast_horizon": -1}, ValueError, r"`forecast_horizon` must be >= 1, got -1"),
        ({"x0": [1.0, 2.0]}, ValueError, r"`x0` must have shape \(1,\), got shape \(2,\)"),
        ({"x0": [np.inf]}, ValueError, r"`x0` must be finite"),
        (
            {"u_min": 3.0, "u_max": 1.0},
            ValueError,
            r"`u_min` must be <= `u_max`, got \[3.0\] and \[1.0\]",
        ),
        ({"u_min": np.inf}, ValueError, r"`u_min` must not be NaN or inf, got \[inf\]"),
        ({"u_max": -np.inf}, ValueError, r"`u_max` must not be NaN or -inf, got \[-inf\]"),
        ({"u_max": np.nan}, ValueError, r"`u_max` must not be NaN or -inf, got \[nan\]"),
        (
            {"u_min": [0.0, 1.0]},
            ValueError,
            r"`u_min` must be a number or have shape \(1,\), got shape \(2,\)",
        ),
        (
            {"u_max": "high"},
            TypeError,
            r"`u_max` must be a number or an array of shape \(1,\), got 'high'",
        ),
        ({"x_min": 1.0, "x_max": 0.0}, ValueError, r"`x_min` must be <= `x_max`"),
        ({"energy_budget": -1.0}, ValueError, r"`energy_budget` must be >= 0, got -1.0"),
        ({"energy_budget": "lots"}, TypeError, r"`energy_budget` must be a real number"),
        (
            {"render_mode": "human"},
            ValueError,
            r"`render_mode` must be None or 'rgb_array', got 'human'",
        ),
        (
            {"demand": "weather"},
            ValueError,
            r"`demand` must be 'pjm', 'pjm:<REGION>' or 'arima', got 'weather'",
        ),
        ({"demand": "arima:AEP"}, ValueError, r"`demand` 'arima' takes no region"),
        ({"demand": "arima", "region": "AEP"}, ValueError, r"`demand` 'arima' takes no region"),
        (
            {"demand": "pjm:AEP", "region": "DOM"},
            ValueError,
            r"`region` 'DOM' contradicts `demand` 'pjm:AEP'",
        ),
        ({"demand": "pjm", "region": 3}, TypeError, r"`region` must be a string or None, got 3"),
        ({"demand": SHORT, "region": "AEP"}, ValueError, r"`region` applies to demand 'pjm' only"),
        (
            {"demand": np.zeros(3)},
            ValueError,
            r"`demand` must have at least episode_length=4 rows, got 3",
        ),
        (
            {"demand": np.zeros((10, 2))},
            ValueError,
            r"`demand` must have shape \(T, 1\), got shape \(10, 2\)",
        ),
        ({"demand": np.array([1.0, np.nan] * 5)}, ValueError, r"`demand` must be finite"),
        ({"demand": 5.0}, TypeError, r"`demand` must be 'pjm', 'pjm:<REGION>', 'arima', an array"),
        ({"demand": pd.Series(["a"] * 10)}, TypeError, r"`demand` must hold numbers"),
        (
            {"demand": pd.Series([1.0] * 10, index=[0] * 10)},
            ValueError,
            r"`demand` must have a unique index",
        ),
        (
            {"demand": pd.DataFrame(np.zeros((10, 3)))},
            ValueError,
            r"`demand` must have 1 column\(s\), got shape \(10, 3\)",
        ),
        ({"demand": pd.Series([1.0, np.nan] * 5)}, ValueError, r"`demand` must be finite"),
    ],
)
def test_bad_constructor_arguments_raise(kwargs, error, match):
    kwargs = {"demand": SHORT, "episode_length": 4, **kwargs}
    with pytest.raises(error, match=match):
        BatteryStorageEnv(**kwargs)


def test_named_datasets_need_scalar_demand():
    system = InputDrivenSystem(1.0, -1.0, [[1.0, 1.0]], 1.0, 1.0)
    for name in ("arima", "pjm"):
        with pytest.raises(
            ValueError, match=rf"`demand` '{name}' is scalar: the system must have p == 1, got p=2"
        ):
            BatteryStorageEnv(system=system, demand=name)


@pytest.mark.parametrize(
    ("options", "error", "match"),
    [
        ("window", TypeError, r"`options` must be a dict or None, got str"),
        (
            {"start": 3},
            ValueError,
            r"`options` accepts the keys \['window', 'x0'\], got unknown \['start'\]",
        ),
        ({"window": 7}, ValueError, r"position 0 .. 6\), got 7"),
        ({"window": -1}, ValueError, r"position 0 .. 6\), got -1"),
        (
            {"window": 1.5},
            TypeError,
            r"`options\['window'\]` must be an integer offset for array demand",
        ),
        ({"window": True}, TypeError, r"`options\['window'\]` must be an integer offset"),
        ({"x0": [1.0, 2.0]}, ValueError, r"`x0` must have shape \(1,\)"),
    ],
)
def test_bad_reset_options_raise(options, error, match):
    env = BatteryStorageEnv(demand=SHORT, episode_length=4)
    with pytest.raises(error, match=match):
        env.reset(seed=0, options=options)


@pytest.mark.parametrize(
    ("window", "error", "match"),
    [
        (
            "2015-02-01",
            ValueError,
            r"`options\['window'\]` '2015-02-01' is not in the demand's index",
        ),
        ("not a date", TypeError, r"must be an integer position or a timestamp, got 'not a date'"),
        (
            "2015-01-01 20:00",
            ValueError,
            r"position 0 .. 14\), got '2015-01-01 20:00' \(position 20\)",
        ),
    ],
)
def test_bad_timestamp_windows_raise(window, error, match):
    series = pd.Series(np.ones(24), index=pd.date_range("2015-01-01", periods=24, freq="h"))
    env = BatteryStorageEnv(demand=series, episode_length=10)
    with pytest.raises(error, match=match):
        env.reset(seed=0, options={"window": window})


def test_bad_label_window_raises():
    frame = pd.Series(np.ones(6), index=list("abcdef"))
    env = BatteryStorageEnv(demand=frame, episode_length=3)
    with pytest.raises(ValueError, match=r"`options\['window'\]` 'z' is not in the demand's index"):
        env.reset(seed=0, options={"window": "z"})


# -- hostile inputs: bool and complex numbers, bad seeds ---------------------------------------


def _small_env(**kwargs):
    return BatteryStorageEnv(demand=np.linspace(1.0, 2.0, 8), episode_length=4, **kwargs)


@pytest.mark.parametrize(
    ("action", "kind"),
    [(True, "bool"), (np.array([True]), "bool"), (1.0 + 0j, "complex"), ([0.5j], "complex")],
)
def test_bool_and_complex_actions_are_type_errors(action, kind):
    env = _small_env()
    env.reset(seed=0)
    with pytest.raises(TypeError, match=r"`action` must be numeric with shape \(1,\)"):
        env.step(action)
    assert env.time == 0  # nothing was applied


@pytest.mark.parametrize("key", ["u_min", "u_max", "x_min", "x_max"])
@pytest.mark.parametrize("value", [True, np.array([False]), 1 + 0j, [2j]])
def test_bool_and_complex_bounds_are_type_errors(key, value):
    with pytest.raises(TypeError, match=rf"`{key}` must be a number or an array of shape \(1,\)"):
        _small_env(**{key: value})


@pytest.mark.parametrize("value", [True, 1 + 0j, "3"])
def test_bool_and_complex_energy_budget_is_a_type_error(value):
    with pytest.raises(TypeError, match=r"`energy_budget` must be a real number"):
        _small_env(energy_budget=value)


@pytest.mark.parametrize(
    ("x0", "kind"), [(True, "bool"), (np.array([1 + 0j]), "complex"), ([True], "bool")]
)
def test_bool_and_complex_x0_are_type_errors(x0, kind):
    with pytest.raises(TypeError, match=rf"`x0` must be numeric \(real, not {kind}\)"):
        _small_env(x0=x0)
    with pytest.raises(TypeError, match=rf"`x0` must be numeric \(real, not {kind}\)"):
        _small_env().reset(seed=0, options={"x0": x0})


@pytest.mark.parametrize(
    "demand",
    [
        np.ones(8, dtype=bool),
        np.ones(8, dtype=complex),
        [1.0] * 7 + [1j],
        pd.Series([True] * 8),
        pd.Series(np.ones(8, dtype=complex)),
    ],
)
def test_bool_and_complex_demand_are_type_errors(demand):
    with pytest.raises(TypeError, match=r"`demand` must"):
        BatteryStorageEnv(demand=demand, episode_length=4)


@pytest.mark.parametrize("out", [np.ones((4, 1), dtype=bool), np.ones((4, 1), dtype=complex)])
def test_forecaster_returning_bool_or_complex_is_a_type_error(out):
    env = _small_env(forecaster=lambda window, t, rng: out)
    with pytest.raises(TypeError, match=r"`forecaster` must return a numeric array of shape"):
        env.reset(seed=0)


@pytest.mark.parametrize(
    ("seed", "error", "match"),
    [
        (-1, ValueError, r"`seed` must be >= 0, got -1"),
        (1.5, TypeError, r"`seed` must be an integer, got 1\.5"),
        (True, TypeError, r"`seed` must be an integer, got True"),
    ],
)
def test_bad_reset_seed_is_a_typed_error_naming_seed(seed, error, match):
    with pytest.raises(error, match=match):
        _small_env().reset(seed=seed)


def test_integer_actions_and_bounds_work_like_floats():
    a, b = _small_env(u_min=0, u_max=2), _small_env(u_min=0.0, u_max=2.0)
    a.reset(seed=1)
    b.reset(seed=1)
    out_a, out_b = a.step(np.array([1])), b.step(np.array([1.0]))
    np.testing.assert_array_equal(out_a[0]["state"], out_b[0]["state"])
    assert out_a[1] == out_b[1]

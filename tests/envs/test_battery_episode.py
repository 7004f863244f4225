"""BatteryStorageEnv's actions, violations, episode end, observations, rendering and views."""

import numpy as np
import pytest

from battery_adv_env.envs import BatteryStorageEnv
from tests.envs.battery_helpers import run_actions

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
    observations, *_ = run_actions(env, [env.action_space.sample() for _ in range(6)], seed=2)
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

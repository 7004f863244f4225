"""The "peak" action map: a bump of the forecast at the highest score, inside the budget."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from battery_adv_env import InputDrivenSystem
from battery_adv_env.envs.adversary.basis import (
    PEAK_DECAY,
    check_decay,
    peak_direction,
    peak_kernel,
)
from battery_adv_env.envs.adversary.env import AdversaryEnv
from battery_adv_env.envs.adversary.registry import register_adversary_envs
from battery_adv_env.envs.adversary.spaces import ACTION_MAPS, perturbation_from_action

ORD = {"l2": 2, "linf": np.inf, "l1": 1}

actions = arrays(
    np.float64,
    st.integers(1, 40),
    elements=st.floats(-1.0, 1.0, allow_nan=False, allow_subnormal=False),
)


def bump(rows, t, decay=PEAK_DECAY):
    """The bump at ``t`` written out entry by entry."""
    return np.array([decay ** abs(s - t) for s in range(rows)])


@settings(max_examples=50, deadline=None)
@given(a=actions, delta=st.floats(1e-3, 1e3), norm=st.sampled_from(["l2", "linf", "l1"]))
def test_the_peak_map_uses_the_whole_budget_on_the_bumps_of_the_maxima(a, delta, norm):
    d = perturbation_from_action(a, delta, norm, action_map="peak")
    assert np.linalg.norm(d, ord=ORD[norm]) <= delta
    assert np.linalg.norm(d, ord=ORD[norm]) == pytest.approx(delta, rel=1e-12)
    expected = sum(bump(a.size, t) for t in np.flatnonzero(a == a.max()))
    np.testing.assert_allclose(d, expected * (d.max() / expected.max()), rtol=1e-12)


@settings(max_examples=30, deadline=None)
@given(a=actions, shift=st.floats(-0.5, 0.5), gain=st.floats(0.1, 1.0))
def test_only_the_order_of_the_scores_matters(a, shift, gain):
    b = np.tanh(gain * a + shift)  # strictly increasing: the same order, other values
    if np.count_nonzero(b == b.max()) != np.count_nonzero(a == a.max()):
        return  # tanh merged two float values into one; not a question of order
    np.testing.assert_allclose(
        perturbation_from_action(b, 2.0, action_map="peak"),
        perturbation_from_action(a, 2.0, action_map="peak"),
        rtol=1e-12,
    )


def test_a_finite_temperature_is_a_softmax_of_the_scores_then_the_kernel():
    rng = np.random.default_rng(3)
    a = rng.uniform(-1, 1, 12)
    w = np.exp(5.0 * a)
    expected = sum(w[t] * bump(12, t, 0.3) for t in range(12))
    got = peak_direction(a, 12, temperature=5.0, decay=0.3)
    np.testing.assert_allclose(got / got.max(), expected / expected.max(), rtol=1e-12)
    np.testing.assert_array_equal(peak_kernel(4, 0.0), np.eye(4))


def test_with_several_channels_the_bump_runs_along_time_on_the_peak_channel():
    a = -np.ones((6, 2))
    a[3, 1] = 1.0
    d = perturbation_from_action(a.ravel(), 1.0, action_map="peak", rows=6).reshape(6, 2)
    assert not np.any(d[:, 0])
    np.testing.assert_allclose(d[:, 1], bump(6, 3) / np.linalg.norm(bump(6, 3)), rtol=1e-12)


@pytest.mark.parametrize(
    ("call", "error", "match"),
    [
        (lambda: peak_direction([0.0, 1.0, 2.0], 2), ValueError, r"multiple of rows=2"),
        (lambda: peak_direction([0.0], 0), ValueError, r"`rows` must be an integer >= 1"),
        (lambda: peak_direction([0.0], 1, temperature=0.0), ValueError, r"`temperature`"),
        (lambda: peak_direction([np.nan], 1), ValueError, r"`action` must be finite"),
        (lambda: peak_kernel(3, 1.0), ValueError, r"`decay` must be in \[0, 1\), got 1.0"),
        (lambda: check_decay(-0.1), ValueError, r"`decay`"),
        (lambda: check_decay("0.5"), TypeError, r"`decay` must be a real number"),
        (lambda: peak_kernel(2.5, 0.5), ValueError, r"`rows`"),
    ],
)
def test_bad_arguments_raise_typed_errors_naming_them(call, error, match):
    with pytest.raises(error, match=match):
        call()


def test_a_bump_at_the_clean_plans_peak_raises_the_mpcs_max_u_as_an_independent_plan_says():
    from battery_adv_env.control import MPCConstraints, MPCController
    from battery_adv_env.data import arima_series

    env = AdversaryEnv(victim="mpc", target="max_u", delta=1.0, action_map="peak")
    assert "peak" in ACTION_MAPS
    assert env.action_space.shape == (50,)
    env.reset(seed=0, options={"window": 4})
    S = arima_series(50, 4)
    mpc = MPCController(
        InputDrivenSystem.paper(), 50, constraints=MPCConstraints(u_min=1.0, u_max=5.0)
    )
    clean = mpc.plan(1.0, S).u.ravel()
    a = -np.ones(50, dtype=np.float32)
    a[int(np.argmax(clean))] = 1.0
    _, _, _, _, info = env.step(a)
    d = bump(50, int(np.argmax(clean)))
    after = mpc.plan(1.0, S + d / np.linalg.norm(d)).u.max()
    assert info["size"] == pytest.approx(1.0, rel=1e-12)
    assert info["increase"] == pytest.approx(after - clean.max(), abs=1e-9)
    assert info["increase"] > 0


@pytest.mark.parametrize(
    "env_id", ["BatteryAdv/AdversaryARIMA-OneShot-v0", "BatteryAdv/AdversaryARIMA-Sequential-v0"]
)
def test_both_env_checkers_pass_on_the_peak_map_without_warnings(env_id):
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    register_adversary_envs()
    env = gym.make(env_id, env_kwargs={"episode_length": 6}, action_map="peak").unwrapped
    assert env.action_map == "peak"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check_env(env)
        sb3_check_env(env)

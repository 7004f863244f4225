"""AdversaryEnv's one-shot and sequential modes: rewards against independent computations."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from battery_adv_env.control import LQRController
from battery_adv_env.envs.adversary.env import AdversaryEnv
from battery_adv_env.envs.adversary.spaces import perturbation_from_action
from tests.envs.adversary.helpers import PAPER, small_env

# -- one-shot mode -----------------------------------------------------------------------------


@settings(max_examples=25, deadline=None)
@given(a=arrays(np.float64, 50, elements=st.floats(-1, 1, allow_nan=False)))
def test_one_shot_reward_against_the_lqr_is_the_quadratic_form_of_eq_7(a):
    env = AdversaryEnv(delta=0.8)
    _obs, info = env.reset(seed=3)
    _, reward, terminated, truncated, info = env.step(a.astype(np.float32))
    d = perturbation_from_action(a.astype(np.float32), 0.8).reshape(-1)
    lifted = PAPER.lift(50)
    lam1, _ = lifted.dominant_eig()
    expected = d @ np.asarray(lifted.Psi) @ d
    assert info["increase"] == pytest.approx(expected, rel=1e-9, abs=1e-9)
    assert reward == pytest.approx(expected / (0.64 * lam1), rel=1e-9, abs=1e-12)
    assert reward <= 1.0 + 1e-9
    assert (terminated, truncated) == (True, False)


def test_one_shot_reward_matches_an_independent_plan_against_the_mpc():
    from battery_adv_env.control import MPCConstraints, MPCController

    env = AdversaryEnv(victim="mpc", target="max_u", delta=1.0)
    _, info = env.reset(seed=0, options={"window": 4})
    a = np.sin(np.arange(50.0)).astype(np.float32)
    _, reward, _, _, info = env.step(a)
    from battery_adv_env.data import arima_series

    S = arima_series(50, 4)
    mpc = MPCController(PAPER, 50, constraints=MPCConstraints(u_min=1.0, u_max=5.0))
    d = perturbation_from_action(a, 1.0)
    before = mpc.plan(1.0, S).u.max()
    after = mpc.plan(1.0, S + d).u.max()
    assert info["target_before"] == pytest.approx(before, abs=1e-9)
    assert info["increase"] == pytest.approx(after - before, abs=1e-9)
    assert reward == pytest.approx((after - before) / env.reward_scale, abs=1e-9)
    np.testing.assert_allclose(info["forecast"].ravel(), S + d, rtol=1e-15)


def test_seeded_resets_are_reproducible_and_windows_are_drawn_from_the_list():
    env = AdversaryEnv(windows=[11, 12, 13])
    first = env.reset(seed=5)
    again = env.reset(seed=5)
    np.testing.assert_array_equal(first[0], again[0])
    assert first[1]["window"] == again[1]["window"]
    seen = {env.reset(seed=s)[1]["window"] for s in range(30)}
    assert seen == {11, 12, 13}
    _, info = env.reset(seed=0, options={"window": 99})
    assert info["window"] == 99


# -- sequential mode ----------------------------------------------------------------------------


def _closed_loop_cost(S_real, H, T, d_per_step, ctrl):
    """Receding-horizon episode of the paper's system, every window shifted by ``d``."""
    x, cost = 1.0, 1.0
    for t in range(T):
        window = S_real[t : t + H]
        plan = ctrl.plan(np.array([x]), window + d_per_step)
        u = float(np.clip(plan.u[0, 0], 1.0, 5.0))
        x = x - u + S_real[t]
        cost += x * x + u * u
    return cost


@pytest.mark.parametrize("victim", ["lqr", "mpc"])
def test_sequential_rewards_sum_to_the_closed_loop_cost_increase(victim):
    env = small_env(mode="sequential", victim=victim, delta=0.5)
    _, info = env.reset(seed=2)
    seed = info["window"]
    a = np.cos(np.arange(8.0)).astype(np.float32)
    total, done, steps = 0.0, False, 0
    while not done:
        _, r, done, truncated, step_info = env.step(a)
        total += r
        steps += 1
        assert truncated is False
    assert steps == 8
    from battery_adv_env.control import MPCConstraints, MPCController
    from battery_adv_env.data import arima_series

    S = arima_series(15, seed)
    ctrl = (
        LQRController(PAPER, 8)
        if victim == "lqr"
        else MPCController(PAPER, 8, constraints=MPCConstraints(u_min=1, u_max=5))
    )
    clean = _closed_loop_cost(S, 8, 8, 0.0, ctrl)
    attacked = _closed_loop_cost(S, 8, 8, perturbation_from_action(a, 0.5), ctrl)
    assert info["target_before"] == pytest.approx(clean, rel=1e-10)
    assert step_info["increase"] == pytest.approx(attacked - clean, rel=1e-9, abs=1e-9)
    assert total * env.reward_scale == pytest.approx(attacked - clean, rel=1e-9, abs=1e-9)


def test_sequential_max_u_rewards_telescope_to_the_episode_increase():
    env = small_env(mode="sequential", victim="mpc", target="max_u", delta=2.0)
    env.reset(seed=1)
    total, done = 0.0, False
    rng = np.random.default_rng(0)
    while not done:
        _, r, done, _, info = env.step(rng.uniform(-1, 1, 8).astype(np.float32))
        total += r
    assert total * env.reward_scale == pytest.approx(info["increase"], abs=1e-9)
    assert info["increase"] == pytest.approx(info["target_after"] - info["target_before"])


def test_a_zero_action_earns_nothing_in_both_modes():
    for mode in ("one_shot", "sequential"):
        env = small_env(mode=mode, victim="mpc")
        env.reset(seed=0)
        done, total = False, 0.0
        while not done:
            _, r, done, _, _ = env.step(np.zeros(8, dtype=np.float32))
            total += r
        assert total == 0.0

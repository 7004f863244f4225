"""AdversaryEnv's action map and observation layout, and the default reward scales."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from battery_adv_env.envs.adversary.reward import default_reward_scale
from battery_adv_env.envs.adversary.spaces import flat_observation, perturbation_from_action
from tests.envs.adversary.helpers import PAPER

ORD = {"l2": 2, "linf": np.inf, "l1": 1}

actions = arrays(
    np.float64,
    st.integers(1, 40),
    elements=st.floats(-1.0, 1.0, allow_nan=False, allow_subnormal=False),
)


# -- the action map ------------------------------------------------------------------------------


@settings(max_examples=50, deadline=None)
@given(
    a=actions,
    delta=st.floats(1e-3, 1e3),
    norm=st.sampled_from(["l2", "linf", "l1"]),
    action_map=st.sampled_from(["sphere", "ball"]),
)
def test_the_budget_is_never_exceeded_and_the_sphere_map_uses_all_of_it(a, delta, norm, action_map):
    d = perturbation_from_action(a, delta, norm, action_map=action_map)
    size = np.linalg.norm(d, ord=ORD[norm])
    assert size <= delta
    if not np.any(a):
        assert not np.any(d)
        return
    expected = delta if action_map == "sphere" else delta * np.abs(a).max()
    assert size == pytest.approx(expected, rel=1e-12)
    # the direction is the action's: d is a positive multiple of a (compared scaled, so that
    # a tiny action, 1e-308, does not overflow the ratio)
    k = int(np.argmax(np.abs(a)))
    a_unit, d_unit = a / abs(a[k]), d / abs(d[k])
    np.testing.assert_allclose(d_unit, a_unit, rtol=1e-12, atol=1e-300)


@pytest.mark.parametrize("T", [50, 120])
def test_the_map_reaches_theorem_1s_optimum_exactly(T):
    _, v1 = PAPER.lift(T).dominant_eig()
    delta = 7.0
    d = perturbation_from_action(v1 / np.abs(v1).max(), delta)
    np.testing.assert_allclose(d, delta * v1, rtol=1e-13, atol=1e-15)


@settings(max_examples=30, deadline=None)
@given(
    u=arrays(np.float64, 6, elements=st.floats(-5, 5, allow_nan=False)).filter(
        lambda x: np.abs(x).max() > 1e-3
    ),
    r=st.floats(0.01, 1.0),
    norm=st.sampled_from(["l2", "linf", "l1"]),
)
def test_the_ball_map_is_onto_the_ball(u, r, norm):
    delta = 2.0
    unit = u / np.linalg.norm(u, ord=ORD[norm])
    target = r * delta * unit
    a = r * unit / np.abs(unit).max()
    np.testing.assert_allclose(
        perturbation_from_action(a, delta, norm, action_map="ball"), target, rtol=1e-12, atol=1e-14
    )


def test_out_of_box_actions_are_clipped_first():
    d = perturbation_from_action([3.0, 1.0], 1.0, action_map="ball")
    np.testing.assert_allclose(d, np.array([1.0, 1.0]) / np.sqrt(2.0), rtol=1e-15)


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"norm": "l3"}, ValueError, r"`norm` must be one of \('l2', 'linf', 'l1'\), got 'l3'"),
        ({"action_map": "cube"}, ValueError, r"`action_map` must be one of .*got 'cube'"),
        ({"delta": -0.1}, ValueError, r"`delta` must be >= 0, got -0.1"),
        ({"delta": "1"}, TypeError, r"`delta` must be a real number, got '1'"),
        ({"action": [np.nan]}, ValueError, r"`action` must be finite"),
        ({"action": ["a"]}, TypeError, r"`action` must be numeric"),
    ],
)
def test_bad_map_arguments_raise(kwargs, error, match):
    args = {"action": [0.5], "delta": 1.0, "norm": "l2", "action_map": "sphere", **kwargs}
    with pytest.raises(error, match=match):
        perturbation_from_action(
            args["action"], args["delta"], args["norm"], action_map=args["action_map"]
        )


def test_flat_observation_layout_and_clip():
    obs = flat_observation([4.0], [[1.0], [7.0]], 3, 6, loc=1.0, scale=2.0, clip=2.5)
    assert obs.dtype == np.float32
    np.testing.assert_array_equal(obs, np.array([2.0, 0.0, 2.5, 0.5], dtype=np.float32))


def test_default_reward_scales_match_their_definitions():
    T, delta = 12, 0.7
    lifted = PAPER.lift(T)
    lam1 = np.linalg.eigvalsh(np.asarray(lifted.Psi))[-1]
    sigma1 = np.linalg.svd(np.linalg.solve(lifted.K, lifted.L), compute_uv=False)[0]
    assert default_reward_scale(PAPER, T, delta, "l2", "cost") == pytest.approx(delta**2 * lam1)
    assert default_reward_scale(PAPER, T, delta, "linf", "cost") == pytest.approx(
        T * delta**2 * lam1
    )
    assert default_reward_scale(PAPER, T, delta, "l1", "max_u") == pytest.approx(delta * sigma1)
    assert default_reward_scale(PAPER, T, delta, "l2", "l1_u") == pytest.approx(
        delta * sigma1 * np.sqrt(T)
    )

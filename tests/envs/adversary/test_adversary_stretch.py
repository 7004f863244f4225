"""The "stretch" action map: the sphere map of atanh(action), for a tanh-squashed Gaussian."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from battery_adv_env.envs.adversary.env import AdversaryEnv
from battery_adv_env.envs.adversary.spaces import (
    ACTION_MAPS,
    STRETCH_LIMIT,
    perturbation_from_action,
)

ORD = {"l2": 2, "linf": np.inf, "l1": 1}

directions = arrays(
    np.float64,
    st.integers(1, 30),
    elements=st.floats(-1.0, 1.0, allow_nan=False, allow_subnormal=False),
)


def test_the_older_maps_are_unchanged_and_stretch_is_a_new_name():
    assert ACTION_MAPS[:3] == ("sphere", "ball", "peak")
    assert "stretch" in ACTION_MAPS


def test_the_image_is_the_hand_computed_vector():
    # a = tanh([0.5, -1.0, 2.0]): u = [0.5, -1, 2], ||u|| = sqrt(5.25), delta = 3
    d = perturbation_from_action(np.tanh([0.5, -1.0, 2.0]), 3.0, action_map="stretch")
    np.testing.assert_allclose(d, 3.0 * np.array([0.5, -1.0, 2.0]) / np.sqrt(5.25), rtol=1e-12)
    # l1: ||u||_1 = 3.5
    d1 = perturbation_from_action(np.tanh([0.5, -1.0, 2.0]), 3.0, "l1", action_map="stretch")
    np.testing.assert_allclose(d1, 3.0 * np.array([0.5, -1.0, 2.0]) / 3.5, rtol=1e-12)


def test_ratios_of_large_entries_survive_where_the_sphere_map_loses_them():
    # entries near the box's edge: tanh(3) and tanh(1.146) (ratio 0.382 before the squash)
    a = np.tanh([3.0, 3.0 * 0.382])
    d = perturbation_from_action(a, 1.0, action_map="stretch")
    assert d[1] / d[0] == pytest.approx(0.382, rel=1e-12)
    s = perturbation_from_action(a, 1.0, action_map="sphere")
    assert s[1] / s[0] == pytest.approx(np.tanh(1.146) / np.tanh(3.0), rel=1e-12)  # 0.82


@settings(max_examples=50, deadline=None)
@given(
    u=directions,
    c=st.floats(1e-3, 5.0),
    delta=st.floats(1e-3, 1e3),
    norm=st.sampled_from(["l2", "linf", "l1"]),
)
def test_every_direction_is_reached_and_the_budget_is_never_exceeded(u, c, delta, norm):
    d = perturbation_from_action(np.tanh(c * u), delta, norm, action_map="stretch")
    size = np.linalg.norm(d, ord=ORD[norm])
    assert size <= delta
    if not np.any(u):
        assert not np.any(d)
        return
    assert size == pytest.approx(delta, rel=1e-12)
    # atanh(tanh(c u)) = c u, so d = delta u / ||u||, computed on u / max|u| (a tiny u's norm
    # underflows and the ratio of tiny entries overflows)
    v = u / np.max(np.abs(u))
    expected = delta * v / np.linalg.norm(v, ord=ORD[norm])
    np.testing.assert_allclose(d, expected, rtol=1e-9, atol=1e-12 * delta)


def test_the_box_edge_is_clipped_to_a_finite_stretch():
    d = perturbation_from_action([1.0, -5.0, 0.0], 2.0, action_map="stretch")
    np.testing.assert_allclose(d, [np.sqrt(2.0), -np.sqrt(2.0), 0.0], rtol=1e-12)
    assert np.isfinite(np.arctanh(STRETCH_LIMIT))
    assert np.arctanh(STRETCH_LIMIT) < 8.4


def test_the_env_accepts_the_map_and_rejects_a_bad_one():
    env = AdversaryEnv(delta=0.5, action_map="stretch", env_kwargs={"episode_length": 8})
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.tanh(np.linspace(-1.0, 1.0, 8)).astype(np.float32))
    assert info["size"] == pytest.approx(0.5, rel=1e-6)
    with pytest.raises(ValueError, match=r"`action_map` must be one of .*'stretch'.*got 'strech'"):
        AdversaryEnv(action_map="strech")

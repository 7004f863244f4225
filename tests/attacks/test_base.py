import cvxpy as cp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from battery_adv_env.attacks import NORMS, CostAttack, norm_of, project
from battery_adv_env.attacks.base import check_norm, dual_norm, random_in_ball, steepest_unit

ORD = {"l2": 2, "linf": np.inf, "l1": 1}


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from(NORMS), st.integers(1, 12), st.floats(0.0, 3.0))
def test_project_is_the_euclidean_projection(seed, norm, k, delta):
    """w = P(d) iff ||w|| <= delta and (d - w)'(z - w) <= 0 on the ball, i.e.
    (d - w)'w = max_{||z|| <= delta} (d - w)'z = delta ||d - w||_* (dual norm)."""
    rng = np.random.default_rng(seed)
    d = rng.normal(scale=2.0, size=k)
    w = project(d, delta, norm)
    r = d - w
    assert np.linalg.norm(w, ORD[norm]) <= delta * (1 + 1e-12) + 1e-15
    dual = np.linalg.norm(r, ORD[dual_norm(norm)])
    assert r @ w == pytest.approx(delta * dual, rel=1e-9, abs=1e-12)
    np.testing.assert_allclose(project(w, delta, norm), w, atol=1e-15)


def test_project_matches_cvxpy_on_an_example():
    d = np.array([1.5, -0.3, 0.8, -2.0, 0.1])
    for norm, p in (("l2", 2), ("linf", "inf"), ("l1", 1)):
        x = cp.Variable(5)
        cp.Problem(cp.Minimize(cp.sum_squares(x - d)), [cp.norm(x, p) <= 1.2]).solve(
            solver=cp.CLARABEL
        )
        np.testing.assert_allclose(project(d, 1.2, norm), x.value, atol=1e-6)


@pytest.mark.parametrize("norm", NORMS)
def test_project_keeps_points_inside_and_shape(norm):
    d = np.array([[0.1, -0.2], [0.05, 0.0]])
    np.testing.assert_array_equal(project(d, 10.0, norm), d)
    assert project(d, 0.0, norm).shape == (2, 2)
    assert not np.any(project(d, 0.0, norm))


def test_project_l1_known_value():
    # Duchi et al.: threshold theta with sum max(|d| - theta, 0) = delta: theta = 1
    np.testing.assert_allclose(project([3.0, -2.0, 0.5], 3.0, "l1"), [2.0, -1.0, 0.0])


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from(NORMS), st.integers(1, 10))
def test_steepest_unit_attains_dual_norm(seed, norm, k):
    g = np.random.default_rng(seed).normal(size=k)
    unit = steepest_unit(g, norm)
    assert np.linalg.norm(unit, ORD[norm]) == pytest.approx(1.0, rel=1e-12)
    assert g @ unit == pytest.approx(np.linalg.norm(g, ORD[dual_norm(norm)]), rel=1e-12)


@pytest.mark.parametrize("norm", NORMS)
def test_steepest_unit_of_zero_is_zero(norm):
    assert not np.any(steepest_unit(np.zeros(4), norm))


@pytest.mark.parametrize("norm", NORMS)
def test_random_in_ball_inside(norm):
    rng = np.random.default_rng(0)
    for _ in range(50):
        assert norm_of(random_in_ball(rng, (5, 2), 0.7, norm), norm) <= 0.7


def test_norm_of_matches_numpy():
    d = np.array([[1.0, -3.0], [2.0, 0.5]])
    for norm in NORMS:
        assert norm_of(d, norm) == pytest.approx(np.linalg.norm(d.ravel(), ORD[norm]))


def test_bad_norm_and_delta():
    with pytest.raises(ValueError, match="`norm` must be one of"):
        check_norm("l3")
    with pytest.raises(TypeError, match="`norm` must be a string"):
        check_norm(2)
    with pytest.raises(ValueError, match=r"`delta` must be >= 0, got -0\.1"):
        project([1.0], -0.1, "l2")
    with pytest.raises(ValueError, match="`d` must be finite"):
        project([np.nan], 1.0, "l2")


def test_attack_rejects_bad_budgets():
    from battery_adv_env import InputDrivenSystem

    system = InputDrivenSystem.paper()
    with pytest.raises(ValueError, match=r"`delta` must be >= 0, got -0\.1"):
        CostAttack(system, -0.1)
    with pytest.raises(ValueError, match="`delta` must be finite"):
        CostAttack(system, float("nan"))
    with pytest.raises(ValueError, match="`delta` must be finite"):
        CostAttack(system, float("inf"))
    with pytest.raises(TypeError, match="`delta` must be a real number"):
        CostAttack(system, "1")
    with pytest.raises(ValueError, match="`norm` must be one of"):
        CostAttack(system, 1.0, norm="l0")


def test_with_delta_copies():
    from battery_adv_env import InputDrivenSystem

    attack = CostAttack(InputDrivenSystem.paper(), 1.0)
    other = attack.with_delta(0.25)
    assert (attack.delta, other.delta) == (1.0, 0.25)
    with pytest.raises(ValueError, match="`delta` must be >= 0"):
        attack.with_delta(-1.0)

"""The warm start of `MPCController.plan`: the same plans as cold solves, from fewer rounds."""

import pickle

import cvxpy as cp
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from battery_adv_env import InputDrivenSystem
from battery_adv_env.control import MPCConstraints, MPCController
from tests.control.mpc_reference import constrained_instances, cvxpy_mpc, rel_close

PAPER = InputDrivenSystem.paper()


def _paper_forecasts(T, count, seed=0, noise=1.0):
    rng = np.random.default_rng(seed)
    base = 20.0 + 6.0 * np.sin(np.arange(T) / 4.0)
    return [base + noise * rng.standard_normal(T) for _ in range(count)]


def _assert_same_plan(warm, cold):
    assert warm.status == cold.status
    np.testing.assert_allclose(warm.u, cold.u, rtol=0, atol=1e-9 * max(1.0, np.abs(cold.u).max()))
    np.testing.assert_allclose(warm.x, cold.x, rtol=0, atol=1e-9 * max(1.0, np.abs(cold.x).max()))
    assert warm.objective == pytest.approx(cold.objective, rel=1e-9, abs=1e-9)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(constrained_instances(), st.integers(0, 2**31 - 1), st.floats(0.01, 1.0))
def test_warm_plans_equal_cold_plans_on_nearby_problems(inst, seed, step):
    """A sequence of perturbed forecasts (and states): warm and cold plans agree to 1e-9."""
    system, T, x0, S, kw = inst
    warm = MPCController(system, T, constraints=MPCConstraints(**kw))
    cold = MPCController(system, T, warm_start=False, constraints=MPCConstraints(**kw))
    rng = np.random.default_rng(seed)
    hits = 0
    for _ in range(6):
        S = S + step * rng.standard_normal(S.shape)
        x0 = x0 + 0.1 * step * rng.standard_normal(x0.shape)
        a, b = warm.plan(x0, S), cold.plan(x0, S)
        _assert_same_plan(a, b)
        assert not b.info.get("warm_start", False)
        hits += bool(a.info.get("warm_start", False))
        if a.info.get("warm_start"):
            assert a.status == "optimal"
            assert a.info["kkt_residual"] <= 1e-8
    assume(hits > 0)


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(constrained_instances(), st.integers(0, 2**31 - 1))
def test_warm_plans_match_cvxpy(inst, seed):
    """A warm plan is the optimum of its own problem (cvxpy + Clarabel), not of the previous one."""
    system, T, x0, S, kw = inst
    ctrl = MPCController(system, T, constraints=MPCConstraints(**kw))
    ctrl.plan(x0, S)
    S2 = S + 0.3 * np.random.default_rng(seed).standard_normal(S.shape)
    plan = ctrl.plan(x0, S2)
    assume(plan.info.get("warm_start", False))
    prob, u_ref, _ = cvxpy_mpc(
        system, T, x0, S2, kw.get("u_min"), kw.get("u_max"), kw.get("x_min"), kw.get("x_max"),
        kw.get("energy_budget"),
    )  # fmt: skip
    assume(prob.status == cp.OPTIMAL)
    assert rel_close(plan.u, u_ref, 1e-6)
    assert plan.objective <= prob.value * (1 + 1e-9) + 1e-9


def test_paper_sequence_is_warm_and_exact():
    """The bench's problem: box [10, 30] and a binding budget, fresh noise per call."""
    T = 120
    kw = {"u_min": 10.0, "u_max": 30.0, "energy_budget": 1750.0}
    warm, cold = (
        MPCController(PAPER, T, constraints=MPCConstraints(**kw)),
        MPCController(PAPER, T, warm_start=False, constraints=MPCConstraints(**kw)),
    )
    plans = [(warm.plan(1.0, S), cold.plan(1.0, S)) for S in _paper_forecasts(T, 30)]
    for a, b in plans:
        _assert_same_plan(a, b)
        assert np.abs(a.u).sum() == pytest.approx(1750.0, rel=1e-12)  # the budget binds
    flags = [a.info["warm_start"] for a, _ in plans]
    assert not flags[0]  # the first plan is cold, every later one warm
    assert all(flags[1:])
    assert all(b.info["iterations"] > a.info["iterations"] for a, b in plans[1:])


def test_window_shift_as_in_the_env():
    """Re-planning on the next window (a shifted forecast) as the env's controller does."""
    T = 24
    kw = {"u_min": 10.0, "u_max": 30.0, "energy_budget": 400.0, "x_min": -50.0, "x_max": 5.0}
    warm, cold = (
        MPCController(PAPER, T, constraints=MPCConstraints(**kw)),
        MPCController(PAPER, T, warm_start=False, constraints=MPCConstraints(**kw)),
    )
    demand = 20.0 + 6.0 * np.sin(np.arange(T + 40) / 4.0)
    x = 0.0
    for t in range(40):
        S = demand[t : t + T].copy()
        a, b = warm.plan(x, S), cold.plan(x, S)
        _assert_same_plan(a, b)
        x = float(a.x[1, 0])


def test_mutating_a_plan_does_not_change_the_next():
    T = 24
    kw = {"u_min": 10.0, "u_max": 30.0, "energy_budget": 400.0}
    warm, cold = (
        MPCController(PAPER, T, constraints=MPCConstraints(**kw)),
        MPCController(PAPER, T, warm_start=False, constraints=MPCConstraints(**kw)),
    )
    S1, S2, S3 = _paper_forecasts(T, 3)
    p1 = warm.plan(1.0, S1)
    p1.u[:] = 0.0
    p1.info["multipliers"]["u_lower"][:] = -1.0
    p2 = warm.plan(1.0, S2)
    assert p2.info["warm_start"]
    p2.x[:] = np.nan
    _assert_same_plan(warm.plan(1.0, S3), cold.plan(1.0, S3))
    assert not np.shares_memory(p2.u, warm.plan(1.0, S2).u)


def test_bad_input_after_a_warm_plan_still_raises():
    T = 24
    ctrl = MPCController(
        PAPER, T, constraints=MPCConstraints(u_min=10.0, u_max=30.0, energy_budget=400.0)
    )
    S = _paper_forecasts(T, 1)[0]
    ctrl.plan(1.0, S)
    bad = S.copy()
    bad[3] = np.nan
    with pytest.raises(ValueError, match="forecast"):
        ctrl.plan(1.0, bad)
    with pytest.raises(ValueError, match="overflows"):
        ctrl.plan(1.0, np.full(T, 1e200))
    with pytest.raises(ValueError, match="x0"):
        ctrl.plan(np.inf, S)
    assert ctrl.plan(1.0, S + 0.1).info["warm_start"]  # the state survived the refusals


def test_non_contiguous_and_other_dtypes_take_the_full_path():
    T = 24
    kw = {"u_min": 10.0, "u_max": 30.0, "energy_budget": 400.0}
    warm, cold = (
        MPCController(PAPER, T, constraints=MPCConstraints(**kw)),
        MPCController(PAPER, T, warm_start=False, constraints=MPCConstraints(**kw)),
    )
    S = _paper_forecasts(T, 1)[0]
    warm.plan(1.0, S)
    wide = np.stack([S, S], axis=1)[:, 0]  # a strided view
    assert not wide.flags.c_contiguous
    _assert_same_plan(warm.plan(1.0, wide), cold.plan(1.0, S))
    _assert_same_plan(warm.plan(1, S.astype(np.float32)), cold.plan(1, S.astype(np.float32)))
    _assert_same_plan(warm.plan(np.array([1.0]), list(S)), cold.plan(1.0, S))


def test_a_plan_from_validated_inputs_starts_the_warm_chain():
    """An int ``x0`` and a list forecast take the full checks; the next plan is warm anyway."""
    T = 24
    kw = {"u_min": 10.0, "u_max": 30.0, "energy_budget": 400.0}
    warm, cold = (
        MPCController(PAPER, T, constraints=MPCConstraints(**kw)),
        MPCController(PAPER, T, warm_start=False, constraints=MPCConstraints(**kw)),
    )
    first, second = _paper_forecasts(T, 2, noise=0.3)
    assert warm.plan(1, list(first)).info["warm_start"] is False
    plan = warm.plan(1.0, second)
    assert plan.info["warm_start"] is True
    _assert_same_plan(plan, cold.plan(1.0, second))


def test_infeasible_state_bounds_after_warm_plans():
    """Unreachable state bounds after warm plans: the cold path's least-violation plan."""
    T = 12
    kw = {"u_min": 0.0, "u_max": 1.0, "x_min": -2.0, "x_max": 2.0}
    warm, cold = (
        MPCController(PAPER, T, constraints=MPCConstraints(**kw)),
        MPCController(PAPER, T, warm_start=False, constraints=MPCConstraints(**kw)),
    )
    S = np.full(T, 0.5)
    warm.plan(0.0, S)
    assert warm.plan(0.0, S + 0.01).info["warm_start"]
    big = np.full(T, 3.0)  # the battery cannot absorb it: x leaves [-2, 2]
    a, b = warm.plan(0.0, big), cold.plan(0.0, big)
    assert a.status == b.status == "infeasible"
    np.testing.assert_allclose(a.u, b.u, atol=1e-9)


def test_pickled_controller_keeps_planning_warm():
    T = 24
    ctrl = MPCController(
        PAPER, T, constraints=MPCConstraints(u_min=10.0, u_max=30.0, energy_budget=400.0)
    )
    S1, S2 = _paper_forecasts(T, 2)
    ctrl.plan(1.0, S1)
    clone = pickle.loads(pickle.dumps(ctrl))
    a, b = clone.plan(1.0, S2), ctrl.plan(1.0, S2)
    assert a.info["warm_start"]
    assert b.info["warm_start"]
    np.testing.assert_array_equal(a.u, b.u)


def test_warm_start_off_solves_every_plan_cold():
    T = 24
    ctrl = MPCController(
        PAPER,
        T,
        constraints=MPCConstraints(u_min=10.0, u_max=30.0, energy_budget=400.0),
        warm_start=False,
    )
    for S in _paper_forecasts(T, 3):
        assert not ctrl.plan(1.0, S).info["warm_start"]


def test_a_pickled_warm_start_of_another_layout_restarts_cold():
    """A controller pickled with another warm-start layout plans exactly, cold first."""
    T = 24
    ctrl = MPCController(
        PAPER, T, constraints=MPCConstraints(u_min=10.0, u_max=30.0, energy_budget=400.0)
    )
    S1, S2, S3 = _paper_forecasts(T, 3)
    ctrl.plan(1.0, S1)
    ctrl._warm.layout = 1  # as an older version wrote it
    clone = pickle.loads(pickle.dumps(ctrl))
    cold = MPCController(
        PAPER,
        T,
        constraints=MPCConstraints(u_min=10.0, u_max=30.0, energy_budget=400.0),
        warm_start=False,
    )
    a = clone.plan(1.0, S2)
    assert not a.info["warm_start"]
    np.testing.assert_array_equal(a.u, cold.plan(1.0, S2).u)
    b = clone.plan(1.0, S3)
    assert b.info["warm_start"]
    _assert_same_plan(b, cold.plan(1.0, S3))

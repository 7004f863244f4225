"""`first_action_jacobians`: the first action's exact jacobians in x0 and the forecast."""

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings

from battery_adv_env import InputDrivenSystem
from battery_adv_env.control import LQRController, MPCConstraints, MPCController
from battery_adv_env.control.sensitivity.state import mpc_jacobians
from tests.control.mpc_reference import constrained_instances
from tests.control.test_mpc_jacobian import active_pattern, same_pattern


def first_action_differences(ctrl, x0, S, h):
    """Central differences of ``plan(x0, S).u[0]`` in x0 (m, n) and in S (m, T p)."""

    def u0(x, s):
        return ctrl.plan(x, s).u[0]

    dx = np.stack([(u0(x0 + h * e, S) - u0(x0 - h * e, S)) / (2 * h) for e in np.eye(x0.size)], 1)
    units = np.eye(S.size).reshape(S.size, *S.shape)
    dS = np.stack([(u0(x0, S + h * e) - u0(x0, S - h * e)) / (2 * h) for e in units], 1)
    return dx, dS


def stable_along_steps(ctrl, x0, S, h, kw, base):
    """Whether the active set stays the same along every finite-difference step."""
    steps = [(h * e, np.zeros_like(S)) for e in np.eye(x0.size)]
    steps += [(np.zeros_like(x0), h * e) for e in np.eye(S.size).reshape(S.size, *S.shape)]
    for dx, dS in steps:
        for sgn in (1.0, -1.0):
            other = ctrl.plan(x0 + sgn * dx, S + sgn * dS)
            if other.status != "optimal" or not same_pattern(base, active_pattern(other, kw)):
                return False
    return True


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(constrained_instances(max_T=8))
def test_mpc_first_action_jacobians_match_central_differences(inst):
    system, T, x0, S, kw = inst
    ctrl = MPCController(system, T, constraints=MPCConstraints(**kw))
    fa = ctrl.first_action_jacobians(x0, S)
    plan = ctrl.plan(x0, S)
    assume(plan.status == "optimal")
    h = 1e-5 * max(1.0, float(np.max(np.abs(S))), float(np.max(np.abs(x0))))
    assume(stable_along_steps(ctrl, x0, S, h, kw, active_pattern(plan, kw)))
    dx, dS = first_action_differences(ctrl, x0, S, h)
    assert fa.u.tolist() == plan.u[0].tolist()
    assert fa.state.shape == (system.m, system.n)
    assert fa.forecast.shape == (system.m, T * system.p)
    scale = max(1.0, float(np.max(np.abs(dx))), float(np.max(np.abs(dS))))
    assert np.max(np.abs(fa.state - dx)) <= 1e-6 * scale
    assert np.max(np.abs(fa.forecast - dS)) <= 1e-6 * scale
    # the forecast rows are those of the controller's own jacobian, the state rows those of
    # the whole-plan derivative (the O(T) recursion agrees with the full differentiation)
    m = system.m
    jx, js = mpc_jacobians(system, T, ctrl.bounds, plan)
    assert np.max(np.abs(fa.forecast - ctrl.jacobian(x0, S)[:m])) <= 1e-9 * scale
    assert np.max(np.abs(fa.state - jx[:m])) <= 1e-9 * scale
    assert np.max(np.abs(fa.forecast - js[:m])) <= 1e-9 * scale


def test_mpc_whole_plan_state_jacobian_matches_central_differences():
    system = InputDrivenSystem(
        np.array([[0.9, 0.2], [0.0, 1.05]]), np.eye(2), np.array([[1.0], [0.5]]), np.eye(2),
        np.eye(2),
    )  # fmt: skip
    kw = {"u_min": -0.6, "u_max": 0.6, "x_max": 2.0}
    ctrl = MPCController(system, 6, constraints=MPCConstraints(**kw))
    x0, S = np.array([1.8, -0.9]), 0.3 * np.cos(np.arange(6.0)).reshape(6, 1)
    plan = ctrl.plan(x0, S)
    jx, _ = mpc_jacobians(system, 6, ctrl.bounds, plan)
    h = 1e-6
    fd = np.stack(
        [(ctrl.plan(x0 + h * e, S).u - ctrl.plan(x0 - h * e, S).u).reshape(-1) / (2 * h)
         for e in np.eye(2)], axis=1,
    )  # fmt: skip
    assert np.any(jx == 0.0)
    assert np.any(jx != 0.0)
    np.testing.assert_allclose(jx, fd, atol=1e-7)


def test_lqr_first_action_jacobians_are_the_closed_form_rows():
    rng = np.random.default_rng(3)
    system = InputDrivenSystem(0.9 * np.eye(2), rng.normal(size=(2, 1)), rng.normal(size=(2, 2)),
                               np.eye(2), np.eye(1))  # fmt: skip
    ctrl = LQRController(system, 5)
    x0, S = rng.normal(size=2), rng.normal(size=(5, 2))
    fa = ctrl.first_action_jacobians(x0, S, time=3)
    dx, dS = first_action_differences(ctrl, x0, S, 1e-4)  # linear: differences are exact
    np.testing.assert_allclose(fa.state, dx, atol=1e-9)
    np.testing.assert_allclose(fa.forecast, dS, atol=1e-9)
    np.testing.assert_array_equal(fa.u, ctrl.plan(x0, S).u[0])


def test_first_action_jacobians_reject_bad_input():
    ctrl = MPCController(
        InputDrivenSystem.paper(), 3, constraints=MPCConstraints(u_min=0.0, u_max=1.0)
    )
    with pytest.raises(ValueError, match="forecast"):
        ctrl.first_action_jacobians(1.0, np.ones(4))
    with pytest.raises(ValueError, match="x0"):
        ctrl.first_action_jacobians([np.nan], np.ones(3))

import warnings

import cvxpy as cp
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings

from battery_adv_env import InputDrivenSystem
from battery_adv_env.control import MPCConstraints, MPCController
from tests.control.mpc_reference import constrained_instances
from tests.strategies import systems


def active_pattern(plan, kw, tol=1e-7):
    """Which bounds are tight and the sign of every input: must not change along the FD step."""
    u, x = plan.u, plan.x[1:]
    scale = max(1.0, float(np.max(np.abs(u))), float(np.max(np.abs(x))))
    pat = [np.sign(np.where(np.abs(u) <= tol * scale, 0.0, u))]
    for key, arr in (("u_min", u), ("u_max", u), ("x_max", x), ("x_min", x)):
        if key in kw:
            pat.append(np.abs(arr - kw[key]) <= tol * scale)
    if "energy_budget" in kw:
        pat.append(np.array(abs(np.abs(u).sum() - kw["energy_budget"]) <= tol * scale))
    return pat


def same_pattern(a, b):
    return all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))


def central_differences(ctrl, x0, S, h):
    T, p = S.shape
    cols = []
    for k in range(T * p):
        e = np.zeros(T * p)
        e[k] = h
        up = ctrl.plan(x0, S + e.reshape(T, p)).u.reshape(-1)
        dn = ctrl.plan(x0, S - e.reshape(T, p)).u.reshape(-1)
        cols.append((up - dn) / (2 * h))
    return np.stack(cols, axis=1)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(constrained_instances(max_T=20))
def test_jacobian_matches_central_differences(inst):
    system, T, x0, S, kw = inst
    ctrl = MPCController(system, T, constraints=MPCConstraints(**kw))
    plan, jac = ctrl.jacobian_with_plan(x0, S)
    assume(plan.status == "optimal")
    h = 1e-5 * max(1.0, float(np.max(np.abs(S))))
    base = active_pattern(plan, kw)
    # the active set must be stable along every finite-difference step
    for k in range(S.size):
        e = np.zeros(S.size)
        e[k] = h
        for sgn in (1.0, -1.0):
            other = ctrl.plan(x0, S + sgn * e.reshape(S.shape))
            assume(other.status == "optimal" and same_pattern(base, active_pattern(other, kw)))
    fd = central_differences(ctrl, x0, S, h)
    assert jac.shape == (T * system.m, T * system.p)
    scale = max(1.0, float(np.max(np.abs(fd))))
    assert np.max(np.abs(jac - fd)) <= 1e-6 * scale


@settings(max_examples=20, deadline=None)
@given(systems())
def test_unconstrained_jacobian_is_minus_Kinv_L(sys_rng):
    system, rng = sys_rng
    T = 12
    ctrl = MPCController(system, T)
    jac = ctrl.jacobian(rng.normal(size=system.n), rng.normal(size=(T, system.p)))
    lifted = system.lift(T)
    expected = -lifted.solve_K(lifted.L)
    assert np.max(np.abs(jac - expected)) <= 1e-9 * max(1.0, float(np.max(np.abs(expected))))


def cvxpy_backward_jacobian(system, T, x0, S, kw):
    """Rows of d u / d S from cvxpy's own backward() (diffcp, SCS at tight tolerance)."""
    n, m, p = system.n, system.m, system.p
    x = cp.Variable((T + 1, n))
    u = cp.Variable((T, m))
    Sp = cp.Parameter((T, p))
    cons = [x[0] == x0, x[1:] == x[:-1] @ system.A.T + u @ system.B.T + Sp @ system.C.T]
    cons += [u >= kw["u_min"], u <= kw["u_max"]]
    if "x_max" in kw:
        cons.append(x[1:] <= kw["x_max"])
    if "energy_budget" in kw:
        cons.append(cp.sum(cp.abs(u)) <= kw["energy_budget"])
    prob = cp.Problem(cp.Minimize(cp.sum_squares(x) + cp.sum_squares(u)), cons)
    Sp.value = S
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        prob.solve(requires_grad=True, eps_abs=1e-12, eps_rel=1e-12, max_iters=200000)
    rows = []
    for i in range(T * m):
        for var in prob.variables():
            var.gradient = np.zeros(var.shape)
        seed = np.zeros(T * m)
        seed[i] = 1.0
        u.gradient = seed.reshape(T, m)
        prob.backward()
        rows.append(np.asarray(Sp.gradient).reshape(-1))
    return np.asarray(u.value).reshape(T, m), np.stack(rows)


@pytest.mark.parametrize(
    "kw",
    [
        {"u_min": -0.6, "u_max": 0.6},
        {"u_min": -0.8, "u_max": 0.8, "energy_budget": 4.0},
        {"u_min": -0.8, "u_max": 0.8, "x_max": 0.8},
    ],
)
def test_jacobian_matches_cvxpy_backward(kw):
    """diffcp differentiates SCS's solution; on these well-scaled instances SCS solves the
    plan to ~1e-12 and the derivatives agree to 1e-5 of the largest entry (observed ~5e-7)."""
    system = InputDrivenSystem(0.9, -1.0, 1.0, 1.0, 1.0)
    T = 15
    S = np.random.default_rng(1).normal(size=(T, 1))
    ctrl = MPCController(system, T, constraints=MPCConstraints(**kw))
    plan, jac = ctrl.jacobian_with_plan(0.5, S)
    assert plan.status == "optimal"
    u_scs, jac_cvx = cvxpy_backward_jacobian(system, T, 0.5, S, kw)
    assert np.max(np.abs(u_scs - plan.u)) <= 1e-8  # the comparison is meaningful
    assert np.max(np.abs(jac - jac_cvx)) <= 1e-5 * np.max(np.abs(jac_cvx))


def test_jacobian_with_plan_returns_the_plan_and_reference_method_agrees():
    system, T = InputDrivenSystem.paper(), 24
    S = 17 + 5 * np.sin(np.arange(T) / 4) + np.random.default_rng(0).normal(size=T)
    kw = {"u_min": 10.0, "u_max": 30.0, "energy_budget": 380.0}
    fast = MPCController(system, T, constraints=MPCConstraints(**kw))
    ref = MPCController(system, T, method="reference", constraints=MPCConstraints(**kw))
    plan, jac = fast.jacobian_with_plan(1.0, S)
    np.testing.assert_array_equal(plan.u, fast.plan(1.0, S).u)
    np.testing.assert_allclose(jac, fast.jacobian(1.0, S), rtol=0, atol=0)
    np.testing.assert_allclose(ref.jacobian(1.0, S), jac, rtol=0, atol=1e-8)
    # box entries at a bound do not move; the budget stays spent: sum of the free rows is 0
    at_bound = np.abs(plan.u.reshape(-1) - 10.0) < 1e-9
    assert at_bound.any()
    assert np.all(jac[at_bound] == 0.0)
    np.testing.assert_allclose(jac.sum(axis=0), 0.0, atol=1e-10)


def test_jacobian_of_energy_infeasible_plan_is_zero():
    system, T = InputDrivenSystem.paper(), 10
    ctrl = MPCController(
        system, T, constraints=MPCConstraints(u_min=1.0, u_max=3.0, energy_budget=5.0)
    )
    plan, jac = ctrl.jacobian_with_plan(0.0, np.ones(T))
    assert plan.status == "infeasible"
    np.testing.assert_array_equal(jac, np.zeros((T, T)))


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(constrained_instances(max_T=15))
def test_dense_fallback_agrees_with_riccati_kernel(inst):
    from battery_adv_env.control.sensitivity.implicit import active_set_jacobian, dense_jacobian
    from battery_adv_env.control.sensitivity.plan_active_set import identify_active_set

    system, T, x0, S, kw = inst
    ctrl = MPCController(system, T, constraints=MPCConstraints(**kw))
    plan = ctrl.plan(x0, S)
    assume(plan.status == "optimal")
    active = identify_active_set(plan, ctrl.bounds, system)
    ok, jac = active_set_jacobian(
        system.A.copy(), system.B.copy(), system.C.copy(), 2.0 * system.Q,
        2.0 * system.R, active.ucode, active.gsign, active.energy_row, active.row_idx,
    )  # fmt: skip
    assume(ok)
    dense = dense_jacobian(system, T, active)
    assert np.max(np.abs(jac - dense)) <= 1e-7 * max(1.0, float(np.max(np.abs(dense))))

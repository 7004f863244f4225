import cvxpy as cp
import numpy as np
import pytest

from battery_adv_env import InputDrivenSystem
from battery_adv_env.control import CvxpyController, LQRController


def lqr_problem(T):
    u, x = cp.Variable(T), cp.Variable(T + 1)
    x0, s = cp.Parameter(), cp.Parameter(T)
    cons = [x[0] == x0, x[1:] == x[:-1] - u + s]
    return cp.Problem(cp.Minimize(cp.sum_squares(x) + cp.sum_squares(u)), cons), u, x0, s


def test_unconstrained_problem_equals_lqr():
    system, T = InputDrivenSystem.paper(), 12
    prob, u, x0, s = lqr_problem(T)
    ctrl = CvxpyController(system, T, prob, u=u, x0=x0, forecast=s)
    S = np.random.default_rng(0).uniform(1, 3, size=T)
    plan = ctrl.plan(1.0, S)
    assert plan.status == "optimal"
    np.testing.assert_allclose(plan.u, LQRController(system, T).plan(1.0, S).u, atol=1e-6)


def test_jacobian_matches_lqr_closed_form():
    system, T = InputDrivenSystem.paper(), 6
    prob, u, x0, s = lqr_problem(T)
    ctrl = CvxpyController(system, T, prob, u=u, x0=x0, forecast=s)
    S = np.linspace(1.0, 2.0, T)
    np.testing.assert_allclose(
        ctrl.jacobian(1.0, S), LQRController(system, T).jacobian(1.0, S), atol=1e-4
    )


def test_infeasible_problem_reports_status():
    system, T = InputDrivenSystem.paper(), 4
    u, x = cp.Variable(T), cp.Variable(T + 1)
    x0, s = cp.Parameter(), cp.Parameter(T)
    cons = [x[0] == x0, x[1:] == x[:-1] - u + s, u <= 0, x <= -100]
    prob = cp.Problem(cp.Minimize(cp.sum_squares(x) + cp.sum_squares(u)), cons)
    plan = CvxpyController(system, T, prob, u=u, x0=x0, forecast=s).plan(1.0, np.ones(T))
    assert plan.status == "infeasible"
    np.testing.assert_array_equal(plan.u, np.zeros((T, 1)))


def test_bad_problems():
    system, T = InputDrivenSystem.paper(), 3
    prob, u, x0, s = lqr_problem(T)
    with pytest.raises(TypeError, match=r"`problem` must be a cvxpy\.Problem"):
        CvxpyController(system, T, "prob", u=u, x0=x0, forecast=s)
    with pytest.raises(ValueError, match="`u` must be a variable or parameter of `problem`"):
        CvxpyController(system, T, prob, u=cp.Variable(T), x0=x0, forecast=s)
    with pytest.raises(ValueError, match="`u` must have shape"):
        CvxpyController(system, 2, prob, u=u, x0=x0, forecast=s)
    p1, p2 = cp.Parameter(), cp.Parameter()
    v = cp.Variable(T)
    nondpp = cp.Problem(cp.Minimize(cp.sum_squares(v * p1 * p2)), [v >= 0])
    with pytest.raises(ValueError, match="`problem` must be DPP"):
        CvxpyController(system, T, nondpp, u=v, x0=p1, forecast=cp.Parameter(T))

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize

from battery_adv_env import InputDrivenSystem
from battery_adv_env.control import LQRController
from tests.strategies import systems


@settings(max_examples=30, deadline=None)
@given(systems(), st.integers(1, 15), st.data())
def test_lqr_minimises_cost(sys_rng, T, data):
    system, rng = sys_rng
    x0 = rng.normal(size=system.n)
    S = rng.normal(size=(T, system.p))
    plan = LQRController(system, T).plan(x0, S)
    best = system.cost(plan.u, S, x0)
    assert plan.objective == pytest.approx(best, rel=1e-9)
    scale = data.draw(st.floats(1e-3, 10.0))
    du = scale * rng.normal(size=plan.u.shape)
    assert system.cost(plan.u + du, S, x0) >= best - 1e-9 * max(1.0, abs(best))


def test_lqr_matches_numerical_optimiser():
    system, rng = (
        InputDrivenSystem(0.9, [[1.0, -0.5]], 1.0, 2.0, np.diag([1.0, 3.0])),
        np.random.default_rng(0),
    )
    T = 6
    S = rng.normal(size=(T, 1))
    plan = LQRController(system, T).plan(0.5, S)
    res = minimize(
        lambda z: system.cost(z.reshape(T, 2), S, 0.5),
        np.zeros(T * 2),
        method="BFGS",
        options={"gtol": 1e-10},
    )
    np.testing.assert_allclose(plan.u.reshape(-1), res.x, atol=1e-5)


@settings(max_examples=25, deadline=None)
@given(systems(), st.integers(1, 15))
def test_cost_increase_is_quadratic_form_of_psi(sys_rng, T):
    """Eq. (7): J(u*(S_hat); S) - J(u*(S); S) = (S_hat - S)' Psi (S_hat - S)."""
    system, rng = sys_rng
    x0 = rng.normal(size=system.n)
    S = rng.normal(size=(T, system.p))
    d = rng.normal(size=(T, system.p))
    ctrl = LQRController(system, T)
    dj = system.cost(ctrl.plan(x0, S + d).u, S, x0) - system.cost(ctrl.plan(x0, S).u, S, x0)
    psi = system.lift(T).Psi
    assert dj == pytest.approx(d.reshape(-1) @ psi @ d.reshape(-1), rel=1e-7, abs=1e-9)


def test_lqr_jacobian_matches_finite_differences():
    system, rng = (
        InputDrivenSystem(
            np.array([[1.1, 0.2], [0.0, 0.8]]), np.eye(2), np.ones((2, 1)), np.eye(2), np.eye(2)
        ),
        np.random.default_rng(1),
    )
    T = 8
    S = rng.normal(size=(T, 1))
    x0 = rng.normal(size=2)
    ctrl = LQRController(system, T)
    jac = ctrl.jacobian(x0, S)
    assert jac.shape == (T * 2, T * 1)
    h = 1e-5
    fd = np.empty_like(jac)
    for j in range(T):
        e = np.zeros(T)
        e[j] = h
        fd[:, j] = (
            ctrl.plan(x0, S[:, 0] + e).u.reshape(-1) - ctrl.plan(x0, S[:, 0] - e).u.reshape(-1)
        ) / (2 * h)
    np.testing.assert_allclose(jac, fd, rtol=1e-6, atol=1e-8)


def test_act_open_loop_replays_plan_and_receding_replans():
    system = InputDrivenSystem.paper()
    T = 5
    S = np.arange(1.0, 6.0)
    open_loop = LQRController(system, T, replan=False)
    plan = open_loop.plan(1.0, S)
    obs0 = {"state": np.array([1.0]), "forecast": S.reshape(-1, 1), "time": np.array([0])}
    assert open_loop.act(obs0)[0] == pytest.approx(plan.u[0, 0])
    # later steps replay the committed plan whatever the new observation says
    obs2 = {"state": np.array([7.0]), "forecast": np.zeros((T, 1)), "time": np.array([2])}
    assert open_loop.act(obs2)[0] == pytest.approx(plan.u[2, 0])
    receding = LQRController(system, T, replan=True)
    assert receding.act(obs2)[0] == pytest.approx(receding.plan(7.0, np.zeros(T)).u[0, 0])


@pytest.mark.parametrize(
    ("call", "match", "exc"),
    [
        (lambda: LQRController("sys", 3), "`system` must be an InputDrivenSystem", TypeError),
        (
            lambda: LQRController(InputDrivenSystem.paper(), -1),
            "`horizon` must be >= 1, got -1",
            ValueError,
        ),
        (
            lambda: LQRController(InputDrivenSystem.paper(), 3, replan=1),
            "`replan` must be a bool",
            TypeError,
        ),
        (
            lambda: LQRController(InputDrivenSystem.paper(), 3).plan(1.0, [1.0]),
            "`forecast` must have 3 time steps",
            ValueError,
        ),
        (
            lambda: LQRController(InputDrivenSystem.paper(), 3).plan(1.0, [1.0, np.nan, 1.0]),
            "`forecast` must be finite",
            ValueError,
        ),
        (
            lambda: LQRController(InputDrivenSystem.paper(), 3).act({"state": 1.0}),
            "`observation` must be a dict",
            ValueError,
        ),
        (
            lambda: LQRController(InputDrivenSystem.paper(), 3).act(
                {"state": [1.0], "forecast": [[1.0]], "time": [0]}
            ),
            "must have at least horizon=3 rows",
            ValueError,
        ),
    ],
)
def test_bad_inputs(call, match, exc):
    with pytest.raises(exc, match=match):
        call()

"""Hostile inputs to the controllers: types, huge numbers, hard infeasible instances, pickling."""

from __future__ import annotations

import pickle

import cvxpy as cp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from battery_adv_env import InputDrivenSystem
from battery_adv_env.control import CvxpyController, LQRController, MPCConstraints, MPCController
from tests.strategies import systems

TIGHT = {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10}


def paper_cvxpy(T: int) -> CvxpyController:
    u, x = cp.Variable(T), cp.Variable(T + 1)
    x0, s = cp.Parameter(), cp.Parameter(T)
    cons = [x[0] == x0, x[1:] == x[:-1] - u + s, u >= -1.0, u <= 1.0]
    prob = cp.Problem(cp.Minimize(cp.sum_squares(x) + cp.sum_squares(u)), cons)
    return CvxpyController(InputDrivenSystem.paper(), T, prob, u=u, x0=x0, forecast=s)


def controllers(T: int) -> dict:
    system = InputDrivenSystem.paper()
    return {
        "lqr": LQRController(system, T),
        "mpc-fast": MPCController(system, T, constraints=MPCConstraints(u_min=-1.0, u_max=1.0)),
        "mpc-reference": MPCController(
            system, T, constraints=MPCConstraints(u_min=-1.0, u_max=1.0), method="reference"
        ),
        "mpc-state": MPCController(
            system, T, constraints=MPCConstraints(x_min=-1e300, x_max=1e300)
        ),
        "cvxpy": paper_cvxpy(T),
    }


# -- types ------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["lqr", "mpc-fast", "mpc-reference", "cvxpy"])
@pytest.mark.parametrize(
    ("x0", "forecast", "arg", "kind"),
    [
        (1.0, np.ones(4, dtype=bool), "forecast", "bool"),
        (1.0, np.ones(4, dtype=complex), "forecast", "complex"),
        (1.0, [1.0, 1.0, 1j, 1.0], "forecast", "complex"),
        (True, np.ones(4), "x0", "bool"),
        (1 + 0j, np.ones(4), "x0", "complex"),
        (np.array([1.0 + 0j]), np.ones(4), "x0", "complex"),
    ],
)
def test_plan_rejects_bool_and_complex_inputs(name, x0, forecast, arg, kind):
    ctrl = controllers(4)[name]
    with pytest.raises(TypeError, match=rf"`{arg}` must be numeric \(real, not {kind}\)"):
        ctrl.plan(x0, forecast)


def test_integer_inputs_plan_like_floats():
    ctrl = MPCController(
        InputDrivenSystem.paper(), 4, constraints=MPCConstraints(u_min=-1.0, u_max=1.0)
    )
    a = ctrl.plan(1, np.array([1, 2, 3, 4]))
    b = ctrl.plan(1.0, np.array([1.0, 2.0, 3.0, 4.0]))
    np.testing.assert_array_equal(a.u, b.u)


@pytest.mark.parametrize("key", ["u_min", "u_max", "x_min", "x_max"])
@pytest.mark.parametrize(
    ("value", "kind"), [(True, "bool"), (1 + 0j, "complex"), ([1j], "complex")]
)
def test_mpc_bounds_reject_bool_and_complex(key, value, kind):
    with pytest.raises(TypeError, match=rf"`{key}` must be numeric \(real, not {kind}\)"):
        MPCController(InputDrivenSystem.paper(), 3, constraints=MPCConstraints(**{key: value}))


@pytest.mark.parametrize("value", [True, 1 + 0j, "5"])
def test_mpc_energy_budget_rejects_non_real(value):
    with pytest.raises(TypeError, match=r"`energy_budget` must be a real number"):
        MPCController(InputDrivenSystem.paper(), 3, constraints=MPCConstraints(energy_budget=value))


def test_act_rejects_a_bool_forecast_window():
    ctrl = LQRController(InputDrivenSystem.paper(), 3)
    obs = {"state": np.ones(1), "forecast": np.ones((3, 1), dtype=bool), "time": np.array([0])}
    with pytest.raises(TypeError, match=r"`observation\['forecast'\]` must be numeric"):
        ctrl.act(obs)


# -- numbers: overflow -------------------------------------------------------------------


@pytest.mark.parametrize("name", ["lqr", "mpc-fast", "mpc-reference", "mpc-state", "cvxpy"])
@pytest.mark.parametrize("scale", [1e155, 1e200, 1e300])
def test_forecast_that_overflows_float64_is_a_value_error_naming_forecast(name, scale):
    ctrl = controllers(12)[name]
    S = np.full(12, scale)
    # the independent fact: the uncontrolled cost on this forecast is not a float64
    with np.errstate(over="ignore"):
        x = 1.0 + np.cumsum(S)
        assert not np.isfinite(1.0 + np.sum(x * x))
    with pytest.raises(ValueError, match=r"`forecast` overflows float64"):
        ctrl.plan(1.0, S)
    with pytest.raises(ValueError, match=r"`forecast` overflows float64"):
        ctrl.plan(np.ones(1), S.reshape(-1, 1))


@pytest.mark.parametrize("name", ["lqr", "mpc-fast", "mpc-reference", "cvxpy"])
def test_x0_that_overflows_float64_is_named(name):
    ctrl = controllers(6)[name]
    with pytest.raises(ValueError, match=r"`x0` overflows float64"):
        ctrl.plan(1e160, np.ones(6))


def test_unstable_growth_that_overflows_is_caught_too():
    # x_t = 3^t x_0: the free response overflows though every input is modest
    system = InputDrivenSystem(3.0, -1.0, 1.0, 1.0, 1.0)
    assert 700 * np.log10(3.0) > np.log10(np.finfo(float).max)
    with pytest.raises(ValueError, match=r"overflows float64"):
        LQRController(system, 700).plan(1.0, np.zeros(700))


@pytest.mark.parametrize("scale", [1e3, 1e6, 1e10, 1e30, 1e100, 1e150])
@pytest.mark.parametrize("method", ["fast", "reference"])
def test_large_but_finite_box_only_problem_keeps_a_true_status(scale, method):
    """A box-only MPC is always feasible: with S_t = s >> 1, u = u_max throughout is optimal.

    Independent check: with x_{t+1} = x_t - u_t + s and s far above the box, every
    state is positive and dJ/du_t = 2 u_t - 2 sum_{k > t} x_k < 0 on the whole box,
    so ``u = 1``. Far beyond 1e8 the input changes ``J`` by less than its rounding
    (relative 1e-16), so Clarabel may return any point of the box; it must stay in
    the box, never be called infeasible, and cost what the optimum costs.
    """
    T = 12
    S = np.full(T, scale)
    ctrl = MPCController(
        InputDrivenSystem.paper(),
        T,
        constraints=MPCConstraints(u_min=-1.0, u_max=1.0),
        method=method,
    )
    out = ctrl.plan(1.0, S)
    x = 1.0 + np.cumsum(S - 1.0)
    best = 1.0 + np.sum(x * x) + T
    if method == "fast":
        assert out.status == "optimal"
        np.testing.assert_allclose(out.u, 1.0, rtol=0, atol=1e-9)
    else:
        assert out.status in ("optimal", "inaccurate")
        assert np.all(np.abs(out.u) <= 1.0 + 1e-8)
    assert out.objective == pytest.approx(best, rel=1e-9)
    assert out.objective == pytest.approx(InputDrivenSystem.paper().cost(out.u, S, 1.0), rel=1e-12)


def test_reference_infeasible_report_without_state_bounds_is_not_infeasible(monkeypatch):
    """Without state bounds the problem is feasible: a solver's "infeasible" is its failure."""
    ctrl = MPCController(
        InputDrivenSystem.paper(),
        6,
        constraints=MPCConstraints(u_min=-1.0, u_max=1.0),
        method="reference",
    )
    ref = ctrl._reference()

    class Infeasible:
        status, u, multipliers, solver_status, iterations = "infeasible", None, {}, "x", 0

    monkeypatch.setattr(ref, "solve", lambda x0, S: Infeasible())
    plan = ctrl.plan(0.0, np.ones(6))
    assert plan.status == "inaccurate"
    assert np.all(np.abs(plan.u) <= 1.0)


# -- the least-violation fallback on open-loop unstable instances --------------------------


def unstable_instance(seed: int):
    """A scalar open-loop unstable system (A in [1.1, 1.2]), T ~ 52, state bounds that cannot hold.

    Seeds 18, 20, 25 and 30 need more than the first phase-2 level slack; with the
    unscaled phase 1 of the previous version, seed 25 ended "inaccurate" with
    "least-violation fallback failed".
    """
    rng = np.random.default_rng(seed)
    a = rng.uniform(1.1, 1.2)
    T = int(rng.integers(50, 55))
    ub, xb = rng.uniform(0.5, 2.0), rng.uniform(0.05, 0.5)
    S = rng.normal(0.0, 2.0, T)
    x0 = float(rng.uniform(-1.0, 1.0))
    return a, T, ub, xb, S, x0


def clarabel_least_violation(a, T, ub, xb, S, x0, level=None):
    """cvxpy + Clarabel's own least-violation problem (pos() form), data scaled by their size.

    Returns the least total violation and, if ``level`` is given, the least cost
    ``J`` among plans whose violation is at most ``level``.
    """
    sc = max(1.0, abs(x0), float(np.abs(S).max()), ub, xb)
    x, u = cp.Variable(T + 1), cp.Variable(T)
    cons = [x[0] == x0 / sc, x[1:] == a * x[:-1] - u + S / sc, cp.abs(u) <= ub / sc]
    viol = cp.sum(cp.pos(x[1:] - xb / sc)) + cp.sum(cp.pos(-xb / sc - x[1:]))
    p1 = cp.Problem(cp.Minimize(viol), cons)
    p1.solve(solver=cp.CLARABEL, **TIGHT)
    assert p1.status == cp.OPTIMAL
    if level is None:
        return p1.value * sc, None
    p2 = cp.Problem(cp.Minimize(cp.sum_squares(x) + cp.sum_squares(u)), [*cons, viol <= level / sc])
    p2.solve(solver=cp.CLARABEL, **TIGHT)
    assert p2.status == cp.OPTIMAL
    return p1.value * sc, p2.value * sc**2


@pytest.mark.parametrize("seed", [0, 18, 20, 25, 30])
@pytest.mark.parametrize("method", ["fast", "reference"])
def test_unstable_infeasible_instance_gets_the_least_violation_plan(seed, method):
    a, T, ub, xb, S, x0 = unstable_instance(seed)
    system = InputDrivenSystem(a, -1.0, 1.0, 1.0, 1.0)
    ctrl = MPCController(
        system,
        T,
        constraints=MPCConstraints(u_min=-ub, u_max=ub, x_min=-xb, x_max=xb),
        method=method,
    )
    plan = ctrl.plan(x0, S)
    assert plan.status == "infeasible"
    assert plan.info["least_violation"].startswith("phase 2")
    assert np.all(np.abs(plan.u) <= ub)
    x = system.rollout(x0, plan.u, S)
    own = float(np.sum(np.maximum(np.abs(x[1:]) - xb, 0.0)))
    assert plan.info["violation"] == pytest.approx(own, rel=1e-12)
    best, cheapest = clarabel_least_violation(a, T, ub, xb, S, x0, level=own)
    assert best > 1.0
    assert own == pytest.approx(best, rel=1e-7)
    # among the plans that violate no more than this one, it is the cheapest
    assert plan.objective == pytest.approx(cheapest, rel=1e-6)
    assert plan.objective == pytest.approx(system.cost(plan.u, S, x0), rel=1e-12)


# -- pickling ----------------------------------------------------------------------------------


@pytest.mark.parametrize("method", ["fast", "reference"])
def test_mpc_controller_pickles_after_solving_and_plans_identically(method):
    system = InputDrivenSystem.paper()
    kw = {"u_min": -1.0, "u_max": 1.0, "x_min": -3.0, "x_max": 3.0}
    ctrl = MPCController(system, 8, method=method, constraints=MPCConstraints(**kw))
    S = np.linspace(0.5, 9.0, 8)  # infeasible: builds the reference and least-violation problems
    before = ctrl.plan(1.0, S)
    twin = pickle.loads(pickle.dumps(ctrl))
    after = twin.plan(1.0, S)
    assert before.status == after.status == "infeasible"
    np.testing.assert_array_equal(before.u, after.u)
    np.testing.assert_array_equal(ctrl.plan(0.1, np.ones(8)).u, twin.plan(0.1, np.ones(8)).u)


# -- homogeneity: scaling every datum by s scales the plan by s (a theorem of the MPC) ----------


@settings(max_examples=12, deadline=None)
@given(
    systems(max_dim=2), st.sampled_from([1e4, 1e8, 1e12]), st.sampled_from(["fast", "reference"])
)
def test_plan_is_homogeneous_in_the_data(sys_rng, scale, method):
    """u*(s x0, s S; s bounds, s E) = s u*(x0, S; bounds, E) and J scales by s^2.

    The reference solves every problem on its own scaled data, so a large
    forecast must give the scaled plan of the small one, up to the solvers'
    relative accuracy.
    """
    system, rng = sys_rng
    T = 6
    x0 = rng.normal(size=system.n)
    S = rng.normal(size=(T, system.p))
    kw = {"u_min": -0.5, "u_max": 0.5, "x_min": -50.0, "x_max": 50.0, "energy_budget": 2.0}
    small = MPCController(system, T, method=method, constraints=MPCConstraints(**kw)).plan(x0, S)
    big_kw = {k: v * scale for k, v in kw.items()}
    big = MPCController(system, T, method=method, constraints=MPCConstraints(**big_kw)).plan(
        x0 * scale, S * scale
    )
    assert small.status == "optimal"
    assert big.status == "optimal"
    size = max(1.0, float(np.abs(small.u).max()))
    np.testing.assert_allclose(big.u / scale, small.u, rtol=0, atol=1e-6 * size)
    assert big.objective / scale**2 == pytest.approx(small.objective, rel=1e-6, abs=1e-9)

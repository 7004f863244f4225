import warnings

import cvxpy as cp
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from battery_adv_env import InputDrivenSystem
from battery_adv_env.control import MPCController
from tests.strategies import systems

# --------------------------------------------------------------------------------------
# an independent cvxpy model of Eq. (10), built in the test (not the package's reference)
# --------------------------------------------------------------------------------------


def cvxpy_mpc(system, T, x0, S, u_min=None, u_max=None, x_min=None, x_max=None, energy=None):
    n, m = system.n, system.m
    x = cp.Variable((T + 1, n))
    u = cp.Variable((T, m))
    cons = [x[0] == x0, x[1:] == x[:-1] @ system.A.T + u @ system.B.T + S @ system.C.T]
    for bound, expr, lower in ((u_min, u, True), (u_max, u, False), (x_min, x[1:], True),
                               (x_max, x[1:], False)):  # fmt: skip
        if bound is not None:
            b = np.broadcast_to(np.asarray(bound, float), expr.shape)
            fin = np.isfinite(b)
            if fin.any():
                cons.append(
                    cp.multiply(fin, expr) >= np.where(fin, b, 0)
                    if lower
                    else cp.multiply(fin, expr) <= np.where(fin, b, 0)
                )
    if energy is not None:
        cons.append(cp.sum(cp.abs(u)) <= energy)
    obj = cp.sum_squares(x @ psd_factor(system.Q)) + cp.sum_squares(u @ psd_factor(system.R))
    prob = cp.Problem(cp.Minimize(obj), cons)
    # tight: on long unstable horizons Clarabel at 1e-11 is itself only ~1e-6 accurate in u
    for tol in (1e-14, 1e-12):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            prob.solve(solver=cp.CLARABEL, tol_gap_abs=tol, tol_gap_rel=tol, tol_feas=tol)
        if prob.status in (cp.OPTIMAL, cp.INFEASIBLE):
            break
    return prob, u.value, x.value


def psd_factor(mat):
    vals, vecs = np.linalg.eigh(mat)
    return vecs * np.sqrt(np.maximum(vals, 0.0))


def unconstrained(system, T, x0, S):
    lifted = system.lift(T)
    return -lifted.solve_K(lifted.k(x0, S.reshape(-1))).reshape(T, system.m)


def rel_close(a, b, tol):
    scale = max(1.0, float(np.max(np.abs(b))))
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b)))) <= tol * scale


@st.composite
def constrained_instances(draw, max_T=30, unstable=None):
    """A random system with a box, an energy budget and/or state bounds that bind."""
    system, rng = draw(systems(unstable=unstable))
    T = draw(st.integers(3, max_T))
    x0 = rng.normal(size=system.n)
    S = rng.normal(size=(T, system.p))
    u_free = unconstrained(system, T, x0, S)
    amp = float(np.max(np.abs(u_free)))
    assume(amp > 1e-3)
    kind = draw(st.sampled_from(["box", "box+energy", "energy", "box+state", "all"]))
    kw = {}
    if "box" in kind or kind == "all":
        frac = draw(st.floats(0.3, 0.9))
        kw["u_min"], kw["u_max"] = -frac * amp, frac * amp * draw(st.floats(0.3, 1.0))
    if "energy" in kind or kind == "all":
        clipped = np.clip(u_free, kw.get("u_min", -np.inf), kw.get("u_max", np.inf))
        kw["energy_budget"] = draw(st.floats(0.3, 0.9)) * float(np.abs(clipped).sum())
    if "state" in kind or kind == "all":
        x_free = system.rollout(x0, u_free, S)
        xa = float(np.max(np.abs(x_free[1:])))
        kw["x_max"] = draw(st.floats(0.5, 0.95)) * xa
        kw["x_min"] = -2.0 * xa
    return system, T, x0, S, kw


def solve_both(system, T, x0, S, kw):
    ctrl = MPCController(system, T, **kw)
    plan = ctrl.plan(x0, S)
    prob, u_ref, _ = cvxpy_mpc(
        system, T, x0, S, kw.get("u_min"), kw.get("u_max"), kw.get("x_min"), kw.get("x_max"),
        kw.get("energy_budget"),
    )  # fmt: skip
    return plan, prob, u_ref


def some_constraint_active(plan, kw, tol=1e-7):
    u, x = plan.u, plan.x[1:]
    act = False
    scale = max(1.0, float(np.max(np.abs(u))))
    if "u_min" in kw:
        act |= bool(np.any(np.abs(u - kw["u_min"]) <= tol * scale))
        act |= bool(np.any(np.abs(u - kw["u_max"]) <= tol * scale))
    if "x_max" in kw:
        act |= bool(np.any(np.abs(x - kw["x_max"]) <= tol * max(1.0, abs(kw["x_max"]))))
    if "energy_budget" in kw:
        act |= abs(np.abs(u).sum() - kw["energy_budget"]) <= tol * max(1.0, kw["energy_budget"])
    return act


# --------------------------------------------------------------------------------------
# exactness
# --------------------------------------------------------------------------------------


@settings(max_examples=30, deadline=None)
@given(systems(), st.integers(1, 40))
def test_no_constraints_equals_closed_form(sys_rng, T):
    system, rng = sys_rng
    x0 = rng.normal(size=system.n)
    S = rng.normal(size=(T, system.p))
    plan = MPCController(system, T).plan(x0, S)
    assert plan.status == "optimal"
    assert rel_close(plan.u, unconstrained(system, T, x0, S), 1e-9)
    assert plan.objective == pytest.approx(system.cost(plan.u, S, x0), rel=1e-12)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(constrained_instances())
def test_matches_cvxpy_with_active_constraints(inst):
    system, T, x0, S, kw = inst
    plan, prob, u_ref = solve_both(system, T, x0, S, kw)
    assume(prob.status == cp.OPTIMAL)
    assume(some_constraint_active(plan, kw))
    assert plan.status == "optimal"
    assert rel_close(plan.u, u_ref, 1e-6)
    assert plan.objective <= prob.value * (1 + 1e-9) + 1e-9
    assert plan.info["kkt_residual"] <= 1e-8


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(constrained_instances(max_T=30, unstable=True), st.integers(100, 200))
def test_matches_cvxpy_unstable_long_horizon(inst, T):
    system, _, _, _, _ = inst
    rng = np.random.default_rng(T)
    x0 = rng.normal(size=system.n)
    S = rng.normal(size=(T, system.p))
    assert max(abs(np.linalg.eigvals(system.A))) > 1.0
    # (the lifted K is too ill-conditioned to factor at this length: plan it stage-wise)
    u_free = MPCController(system, T).plan(x0, S).u
    amp = float(np.max(np.abs(u_free)))
    kw = {"u_min": -0.6 * amp, "u_max": 0.6 * amp}
    kw["energy_budget"] = 0.7 * float(np.abs(np.clip(u_free, -0.6 * amp, 0.6 * amp)).sum())
    plan, prob, u_ref = solve_both(system, T, x0, S, kw)
    assume(prob.status == cp.OPTIMAL)
    assert plan.status == "optimal"
    assert some_constraint_active(plan, kw)
    assert rel_close(plan.u, u_ref, 1e-6)


def test_paper_system_pjm_like_box_and_energy():
    system, T = InputDrivenSystem.paper(), 120
    t = np.arange(T)
    S = 17 + 5 * np.sin(2 * np.pi * t / 24) + np.random.default_rng(3).normal(size=T)
    kw = {"u_min": 10.0, "u_max": 30.0, "energy_budget": 1900.0}
    plan, _prob, u_ref = solve_both(system, T, 1.0, S.reshape(-1, 1), kw)
    assert plan.status == "optimal"
    assert np.abs(plan.u).sum() == pytest.approx(1900.0, rel=1e-12)
    assert rel_close(plan.u, u_ref, 1e-6)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(constrained_instances())
def test_kkt_conditions_hold_independently(inst):
    """Condensed KKT of Eq. (10) from the returned u and multipliers (lifted matrices)."""
    system, T, x0, S, kw = inst
    ctrl = MPCController(system, T, **kw)
    plan = ctrl.plan(x0, S)
    assume(plan.status == "optimal")
    mult = plan.info["multipliers"]
    lifted = system.lift(T)
    u = plan.u.reshape(-1)
    zul, zuu = mult["u_lower"].reshape(-1), mult["u_upper"].reshape(-1)
    zxl, zxu = mult["x_lower"].reshape(-1), mult["x_upper"].reshape(-1)
    nu, g = mult["energy"], mult["energy_subgradient"].reshape(-1)
    terms = [
        2 * lifted.K @ u,
        2 * lifted.k(x0, S.reshape(-1)),
        -zul,
        zuu,
        lifted.M.T @ (zxu - zxl),
        nu * g,
    ]
    scale = max(1.0, *(float(np.max(np.abs(v))) for v in terms))
    assert np.max(np.abs(sum(terms))) <= 1e-8 * scale
    # primal feasibility, dual feasibility, complementarity, g in the subdifferential
    x = (lifted.Phi @ x0 + lifted.M @ u + lifted.N @ S.reshape(-1)).reshape(T, -1)
    xs = max(1.0, float(np.max(np.abs(u))), float(np.max(np.abs(x))))
    lo = np.broadcast_to(kw.get("u_min", -np.inf), plan.u.shape).reshape(-1)
    hi = np.broadcast_to(kw.get("u_max", np.inf), plan.u.shape).reshape(-1)
    assert np.all(u >= lo - 1e-9 * xs)
    assert np.all(u <= hi + 1e-9 * xs)
    for z in (zul, zuu, zxl, zxu):
        assert np.all(z >= -1e-9 * scale)
    assert np.all(np.abs(zul[~np.isfinite(lo)]) == 0)
    assert np.all(np.abs(zuu[~np.isfinite(hi)]) == 0)
    fin = np.isfinite(lo)
    assert np.max(np.abs(zul[fin] * (u[fin] - lo[fin])), initial=0) <= 1e-8 * scale * xs
    fin = np.isfinite(hi)
    assert np.max(np.abs(zuu[fin] * (hi[fin] - u[fin])), initial=0) <= 1e-8 * scale * xs
    if "x_max" in kw:
        xf = x.reshape(-1)
        assert np.all(xf <= kw["x_max"] + 1e-9 * xs)
        assert np.max(np.abs(zxu * (kw["x_max"] - xf))) <= 1e-8 * scale * xs
        assert np.max(np.abs(zxl * (xf - kw["x_min"]))) <= 1e-8 * scale * xs
    if "energy_budget" in kw:
        E = kw["energy_budget"]
        assert np.abs(u).sum() <= E + 1e-9 * max(1.0, E)
        assert nu >= 0
        assert abs(nu * (E - np.abs(u).sum())) <= 1e-8 * scale * max(xs, E)
        if nu > 1e-9 * scale:
            assert np.all(np.abs(g) <= 1 + 1e-12)
            big = np.abs(u) > 1e-9 * xs
            assert np.all(g[big] == np.sign(u[big]))


# --------------------------------------------------------------------------------------
# infeasibility: status and the least-violation fallback
# --------------------------------------------------------------------------------------


def least_violation_lp(system, T, x0, S, u_min, u_max, x_min, x_max, energy):
    x = cp.Variable((T + 1, system.n))
    u = cp.Variable((T, system.m))
    cons = [x[0] == x0, x[1:] == x[:-1] @ system.A.T + u @ system.B.T + S @ system.C.T]
    cons += [u >= u_min, u <= u_max]
    viol = cp.sum(cp.pos(x[1:] - x_max)) + cp.sum(cp.pos(x_min - x[1:]))
    if energy is not None:
        viol = viol + cp.pos(cp.sum(cp.abs(u)) - energy)
    prob = cp.Problem(cp.Minimize(viol), cons)
    prob.solve(solver=cp.CLARABEL)
    return prob.value


@pytest.mark.parametrize("method", ["fast", "reference"])
def test_infeasible_state_bounds_give_least_violation_plan(method, capsys):
    system, T = InputDrivenSystem.paper(), 30
    S = np.full(T, 5.0)
    S[10:14] = 60.0  # a demand spike the input box cannot absorb
    kw = {"u_min": -10.0, "u_max": 10.0, "x_min": -4.0, "x_max": 4.0}
    plan = MPCController(system, T, method=method, **kw).plan(0.0, S)
    assert plan.status == "infeasible"
    assert capsys.readouterr().out == ""
    assert np.all(plan.u >= -10.0)
    assert np.all(plan.u <= 10.0)
    best = least_violation_lp(system, T, 0.0, S.reshape(-1, 1), -10.0, 10.0, -4.0, 4.0, None)
    assert best > 1.0
    assert plan.info["violation"] == pytest.approx(best, rel=1e-6)
    x = system.rollout(0.0, plan.u, S)
    own = np.sum(np.maximum(x[1:] - 4.0, 0) + np.maximum(-4.0 - x[1:], 0))
    assert own == pytest.approx(plan.info["violation"], rel=1e-12)
    assert plan.objective == pytest.approx(system.cost(plan.u, S, 0.0), rel=1e-12)


def test_infeasible_state_and_energy_violation_matches_lp():
    system, T = InputDrivenSystem(1.05, -1.0, 1.0, 1.0, 0.5), 25
    S = np.linspace(2.0, 12.0, T)
    kw = {"u_min": 0.0, "u_max": 8.0, "x_min": -3.0, "x_max": 3.0, "energy_budget": 60.0}
    plan = MPCController(system, T, **kw).plan(0.5, S)
    assert plan.status == "infeasible"
    best = least_violation_lp(system, T, 0.5, S.reshape(-1, 1), 0.0, 8.0, -3.0, 3.0, 60.0)
    assert plan.info["violation"] == pytest.approx(best, rel=1e-6)


def test_energy_below_box_minimum_is_infeasible_closed_form():
    system, T = InputDrivenSystem.paper(), 12
    ctrl = MPCController(system, T, u_min=2.0, u_max=5.0, energy_budget=10.0)
    plan = ctrl.plan(1.0, np.ones(T))
    assert plan.status == "infeasible"
    np.testing.assert_array_equal(plan.u, np.full((T, 1), 2.0))
    assert plan.info["violation"] == pytest.approx(2.0 * T - 10.0)


def test_failed_fast_solve_falls_back_to_reference(monkeypatch):
    system, T = InputDrivenSystem.paper(), 20
    # no warm start: the second plan would come from the previous plan's active set
    ctrl = MPCController(system, T, u_min=-1.0, u_max=1.0, warm_start=False)
    S = np.linspace(0, 3, T)
    good = ctrl.plan(0.0, S)
    real = ctrl._run_kernel

    def failing(*args, **kwargs):
        out = real(*args, **kwargs)
        return (2, *out[1:])  # pretend the fast solver failed

    monkeypatch.setattr(ctrl, "_run_kernel", failing)
    plan = ctrl.plan(0.0, S)
    assert plan.status == "optimal"
    assert plan.info["solver"].startswith("clarabel")
    assert rel_close(plan.u, good.u, 1e-6)


# --------------------------------------------------------------------------------------
# API details
# --------------------------------------------------------------------------------------


def test_reference_method_agrees_and_shapes():
    system = InputDrivenSystem(
        np.diag([0.9, 1.05]), np.eye(2), np.ones((2, 1)), np.eye(2), np.eye(2)
    )
    T = 15
    S = np.random.default_rng(1).normal(size=(T, 1))
    kw = {"u_min": -0.3, "u_max": [0.4, 0.2], "x_max": 1.0, "energy_budget": 3.0}
    fast = MPCController(system, T, **kw).plan([0.2, -0.1], S)
    ref = MPCController(system, T, method="reference", **kw).plan([0.2, -0.1], S)
    assert fast.status == ref.status == "optimal"
    assert fast.u.shape == (T, 2)
    assert fast.x.shape == (T + 1, 2)
    assert rel_close(fast.u, ref.u, 1e-6)
    assert fast.objective == pytest.approx(ref.objective, rel=1e-7)
    for key in ("u_lower", "u_upper", "energy_subgradient"):
        assert fast.info["multipliers"][key].shape == (T, 2)
    for key in ("x_lower", "x_upper", "costate"):
        assert fast.info["multipliers"][key].shape == (T, 2)
    for key in ("iterations", "kkt_residual", "violation", "solver"):
        assert key in fast.info


def test_time_varying_bounds_and_inputs_unchanged():
    system, T = InputDrivenSystem.paper(), 20
    u_max = np.linspace(1.0, 3.0, T).reshape(T, 1)
    S = np.linspace(0.0, 4.0, T)
    S_copy, u_max_copy = S.copy(), u_max.copy()
    lifted = system.lift(T)
    K_copy = lifted.K.copy()
    ctrl = MPCController(system, T, u_max=u_max, u_min=-np.inf, energy_budget=40.0)
    plan = ctrl.plan(np.array([0.5]), S)
    ctrl.jacobian(np.array([0.5]), S)
    np.testing.assert_array_equal(S, S_copy)
    np.testing.assert_array_equal(u_max, u_max_copy)
    np.testing.assert_array_equal(lifted.K, K_copy)
    assert not lifted.K.flags.writeable
    assert np.all(plan.u <= u_max + 1e-12)
    assert np.any(np.abs(plan.u - u_max) < 1e-12)


def test_act_receding_horizon_uses_first_planned_action():
    system, T = InputDrivenSystem.paper(), 10
    ctrl = MPCController(system, T, u_min=0.0, u_max=2.0)
    window = np.linspace(1.0, 3.0, 15).reshape(-1, 1)
    obs = {"state": np.array([0.3]), "forecast": window, "time": 0}
    action = ctrl.act(obs)
    np.testing.assert_allclose(action, ctrl.plan(0.3, window[:T]).u[0])


# --------------------------------------------------------------------------------------
# bad input
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"u_min": "low"}, TypeError, r"`u_min` must be numeric"),
        ({"u_max": [1.0, 2.0, 3.0]}, ValueError, r"`u_max` must have shape \(1,\) or \(5, 1\)"),
        ({"u_min": np.nan}, ValueError, r"`u_min` must not contain NaN"),
        ({"u_min": np.inf}, ValueError, r"`u_min` must not contain \+inf"),
        ({"u_max": -np.inf}, ValueError, r"`u_max` must not contain -inf"),
        ({"u_min": 2.0, "u_max": 1.0}, ValueError, r"`u_min` must be <= `u_max`"),
        ({"x_min": np.ones((4, 1))}, ValueError, r"`x_min` must have shape \(1,\) or \(5, 1\)"),
        ({"x_min": 1.0, "x_max": 0.0}, ValueError, r"`x_min` must be <= `x_max`"),
        ({"x_max": -np.inf}, ValueError, r"`x_max` must not contain -inf"),
        ({"energy_budget": -1.0}, ValueError, r"`energy_budget` must be >= 0"),
        ({"energy_budget": np.inf}, ValueError, r"`energy_budget` must be finite"),
        ({"energy_budget": "a lot"}, TypeError, r"`energy_budget` must be a real number"),
        ({"energy_budget": True}, TypeError, r"`energy_budget` must be a real number"),
        ({"method": "slow"}, ValueError, r"`method` must be one of"),
        ({"method": 3}, TypeError, r"`method` must be a string"),
        ({"replan": "yes"}, TypeError, r"`replan` must be a bool"),
    ],
)
def test_bad_constructor_arguments(kwargs, error, match):
    with pytest.raises(error, match=match):
        MPCController(InputDrivenSystem.paper(), 5, **kwargs)


def test_bad_system_and_horizon():
    with pytest.raises(TypeError, match=r"`system` must be an InputDrivenSystem"):
        MPCController("paper", 5)
    with pytest.raises(ValueError, match=r"`horizon` must be >= 1"):
        MPCController(InputDrivenSystem.paper(), 0)


@pytest.mark.parametrize("method", ["fast", "reference"])
@pytest.mark.parametrize(
    ("x0", "forecast", "match"),
    [
        (np.nan, np.ones(5), r"`x0` must be finite"),
        ([1.0, 2.0], np.ones(5), r"`x0` must have shape \(1,\)"),
        (1.0, np.ones(4), r"`forecast` must have 5 time steps"),
        (1.0, np.array([1, 2, np.inf, 4, 5.0]), r"`forecast` must be finite"),
        (1.0, np.ones((5, 2)), r"`forecast` must have shape \(T, 1\)"),
    ],
)
def test_bad_plan_inputs(method, x0, forecast, match):
    ctrl = MPCController(InputDrivenSystem.paper(), 5, u_min=-1.0, method=method)
    with pytest.raises(ValueError, match=match):
        ctrl.plan(x0, forecast)
    with pytest.raises(ValueError, match=match):
        ctrl.jacobian(x0, forecast)


@pytest.mark.parametrize("energy", [None, 2.0])
def test_degenerate_box_entries_are_fixed_exactly(energy):
    system = InputDrivenSystem(0.9 * np.eye(2), np.eye(2), np.ones((2, 1)), np.eye(2), np.eye(2))
    T = 8
    u_min = np.array([[0.1, -1.0]] * 4 + [[-1.0, -1.0]] * 4)
    u_max = np.array([[0.1, 1.0]] * 4 + [[1.0, 1.0]] * 4)
    S = np.ones((T, 1))
    plan = MPCController(system, T, u_min=u_min, u_max=u_max, energy_budget=energy).plan(
        [0.5, 0.5], S
    )
    assert plan.status == "optimal"
    assert plan.info["solver"] == "riccati-ipm"
    np.testing.assert_array_equal(plan.u[:4, 0], 0.1)
    _, u_ref, _ = cvxpy_mpc(system, T, [0.5, 0.5], S, u_min, u_max, energy=energy)
    assert rel_close(plan.u, u_ref, 1e-6)

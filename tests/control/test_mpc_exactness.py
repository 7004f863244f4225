"""`MPCController` is exact: the closed form, an independent cvxpy model, the KKT conditions."""

import cvxpy as cp
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from battery_adv_env import InputDrivenSystem
from battery_adv_env.control import MPCConstraints, MPCController
from tests.control.mpc_reference import (
    constrained_instances,
    rel_close,
    solve_both,
    some_constraint_active,
    unconstrained,
)
from tests.strategies import systems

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
    ctrl = MPCController(system, T, constraints=MPCConstraints(**kw))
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

"""`MPCController` on infeasible problems: the status and the least-violation fallback."""

import cvxpy as cp
import numpy as np
import pytest

from battery_adv_env import InputDrivenSystem
from battery_adv_env.control import MPCConstraints, MPCController
from tests.control.mpc_reference import (
    rel_close,
)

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
    plan = MPCController(system, T, method=method, constraints=MPCConstraints(**kw)).plan(0.0, S)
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
    plan = MPCController(system, T, constraints=MPCConstraints(**kw)).plan(0.5, S)
    assert plan.status == "infeasible"
    best = least_violation_lp(system, T, 0.5, S.reshape(-1, 1), 0.0, 8.0, -3.0, 3.0, 60.0)
    assert plan.info["violation"] == pytest.approx(best, rel=1e-6)


def test_energy_below_box_minimum_is_infeasible_closed_form():
    system, T = InputDrivenSystem.paper(), 12
    ctrl = MPCController(
        system, T, constraints=MPCConstraints(u_min=2.0, u_max=5.0, energy_budget=10.0)
    )
    plan = ctrl.plan(1.0, np.ones(T))
    assert plan.status == "infeasible"
    np.testing.assert_array_equal(plan.u, np.full((T, 1), 2.0))
    assert plan.info["violation"] == pytest.approx(2.0 * T - 10.0)


def test_failed_fast_solve_falls_back_to_reference(monkeypatch):
    system, T = InputDrivenSystem.paper(), 20
    # no warm start: the second plan would come from the previous plan's active set
    ctrl = MPCController(
        system, T, constraints=MPCConstraints(u_min=-1.0, u_max=1.0), warm_start=False
    )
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

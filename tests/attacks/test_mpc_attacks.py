"""Attacks on the constrained MPC, checked against finite differences and cvxpy."""

import cvxpy as cp
import numpy as np
import pytest

from battery_adv_env import InputDrivenSystem
from battery_adv_env.attacks import NORMS, CostAttack, GradientAttack, InfeasibilityAttack
from battery_adv_env.control import MPCConstraints, MPCController

T = 24
SYSTEM = InputDrivenSystem.paper()
S_PJM = 15.0 + 3.0 * np.sin(2.0 * np.pi * np.arange(T) / 24.0)


def box_mpc(**kw):
    return MPCController(
        SYSTEM,
        T,
        constraints=MPCConstraints(**{"u_min": 10.0, "u_max": 30.0, **kw}),
    )


def fd_gradient(h, S, step=1e-6):
    g = np.zeros(S.size)
    for i in range(S.size):
        e = np.zeros(S.size)
        e[i] = step
        g[i] = (h(S + e.reshape(S.shape)) - h(S - e.reshape(S.shape))) / (2 * step)
    return g.reshape(S.shape)


@pytest.mark.parametrize("name", ["max_u", "l1_u", "cost"])
def test_fgsm_gradient_matches_finite_differences_of_the_mpc(name):
    ctrl = box_mpc()
    S = S_PJM + 1.5  # some u_t at the lower bound 10, the peak inside the box
    res = GradientAttack(ctrl, name, 1.0).perturb(1.0, S)

    def h(S_hat):
        u = ctrl.plan(1.0, S_hat).u
        if name == "max_u":
            return u.max()
        if name == "l1_u":
            return np.abs(u).sum()
        return SYSTEM.cost(u, S, 1.0)

    fd = fd_gradient(h, S)
    np.testing.assert_allclose(res.info["gradient"].ravel(), fd.ravel(), atol=1e-5)
    if name != "cost":
        g = fd.ravel()
        np.testing.assert_allclose(res.forecast.ravel(), S + g / np.linalg.norm(g), atol=1e-5)
        assert res.target_after > res.target_before


def test_zero_gradient_when_every_action_is_at_a_bound():
    ctrl = box_mpc()
    S = np.full(T, 100.0)  # the demand outruns u_max = 30 at every step
    plan = ctrl.plan(1.0, S)
    assert np.allclose(plan.u, 30.0)
    res = GradientAttack(ctrl, "max_u", 1.0).perturb(1.0, S)
    assert res.status == "zero_gradient"
    np.testing.assert_array_equal(res.forecast, S)
    pgd = GradientAttack(ctrl, "max_u", 1.0, method="pgd", steps=3, seed=0).perturb(1.0, S)
    assert pgd.info["random_jumps"] == 3  # a zero gradient does not end the search


@pytest.mark.parametrize("norm", NORMS)
@pytest.mark.parametrize("method", ["pgd", "adam"])
def test_iterative_attacks_never_end_below_fgsm_on_the_mpc(norm, method):
    ctrl = box_mpc(energy_budget=400.0)
    fgsm = GradientAttack(ctrl, "l1_u", 3.0, norm=norm).perturb(1.0, S_PJM)
    it = GradientAttack(ctrl, "l1_u", 3.0, norm=norm, method=method, steps=10, seed=0)
    res = it.perturb(1.0, S_PJM)
    assert res.target_after >= fgsm.target_after - 1e-9
    direct = np.abs(ctrl.plan(1.0, res.forecast).u).sum()
    assert res.target_after == pytest.approx(direct, rel=1e-12)


def cvxpy_feasible(S_hat, x_min, x_max, energy=None):
    u, x = cp.Variable(T), cp.Variable(T + 1)
    cons = [x[0] == 1.0, x[1:] == x[:-1] - u + S_hat, u >= 10.0, u <= 30.0]
    cons += [x[1:] >= x_min, x[1:] <= x_max]
    if energy is not None:
        cons.append(cp.sum(cp.abs(u)) <= energy)
    prob = cp.Problem(cp.Minimize(0), cons)
    prob.solve(solver=cp.CLARABEL)
    return prob.status == cp.OPTIMAL


@pytest.mark.parametrize("norm", NORMS)
@pytest.mark.parametrize(("delta", "energy"), [(2.0, None), (12.0, None), (1.0, 362.0)])
def test_infeasibility_attack_on_the_mpc(norm, delta, energy):
    ctrl = box_mpc(x_min=-2.0, x_max=2.0, energy_budget=energy)
    assert ctrl.plan(1.0, S_PJM).status == "optimal"
    res = InfeasibilityAttack(ctrl, delta, norm=norm).perturb(1.0, S_PJM)
    feasible = cvxpy_feasible(res.forecast, -2.0, 2.0, energy)
    if res.info["certified"]:
        assert not feasible
        assert res.status == "succeeded"
    assert (res.status == "succeeded") == (res.info["plan_status"] == "infeasible")
    assert (res.info["plan_status"] == "infeasible") == (not feasible)


def test_cost_attack_on_the_mpc_claims_no_optimality():
    ctrl = box_mpc()
    res = CostAttack(ctrl, 1.0).perturb(1.0, S_PJM)
    assert res.status == "heuristic"
    assert not res.info["optimal"]
    u = ctrl.plan(1.0, res.forecast).u
    assert res.target_after == pytest.approx(SYSTEM.cost(u, S_PJM, 1.0), rel=1e-12)

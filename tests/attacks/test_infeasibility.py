import cvxpy as cp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog

from battery_adv_env import InputDrivenSystem
from battery_adv_env.attacks import NORMS, InfeasibilityAttack
from battery_adv_env.attacks.infeasibility import _min_linear, least_violations
from battery_adv_env.control import LQRController
from tests.strategies import systems

ORD = {"l2": 2, "linf": np.inf, "l1": 1}


class Bounded(LQRController):
    """An LQR carrying MPC-style bounds as attributes (the attack reads only those)."""

    def __init__(self, system, horizon, **bounds):
        super().__init__(system, horizon)
        for key, val in bounds.items():
            setattr(self, key, val)


def box(system, T, x, u, x0, S_hat, u_min, u_max):
    """Dynamics and the input box as cvxpy constraints."""
    dyn = x[1:] == x[:-1] @ system.A.T + u @ system.B.T + S_hat @ system.C.T
    return [x[0] == x0, dyn, u >= np.tile(u_min, (T, 1)), u <= np.tile(u_max, (T, 1))]


def feasible(system, T, x0, S_hat, u_min, u_max, x_min, x_max, energy):
    """Independent cvxpy check: is there an admissible u keeping x_1..x_T in bounds?"""
    u = cp.Variable((T, system.m))
    x = cp.Variable((T + 1, system.n))
    cons = box(system, T, x, u, x0, S_hat, u_min, u_max)
    cons += [x[1:] >= np.tile(x_min, (T, 1)), x[1:] <= np.tile(x_max, (T, 1))]
    if energy is not None:
        cons.append(cp.sum(cp.abs(u)) <= energy)
    prob = cp.Problem(cp.Minimize(0), cons)
    prob.solve(solver=cp.CLARABEL)
    return prob.status == cp.OPTIMAL


def least_violation_cvxpy(system, T, x0, S_hat, u_min, u_max, energy, t, j, kind, bound):
    u = cp.Variable((T, system.m))
    x = cp.Variable((T + 1, system.n))
    cons = box(system, T, x, u, x0, S_hat, u_min, u_max)
    if energy is not None:
        cons.append(cp.sum(cp.abs(u)) <= energy)
    viol = x[t, j] - bound if kind == "upper" else bound - x[t, j]
    prob = cp.Problem(cp.Minimize(viol), cons)
    prob.solve(solver=cp.CLARABEL, tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10)
    return prob.value


@settings(max_examples=30, deadline=None)
@given(
    systems(max_dim=2),
    st.integers(1, 5),
    st.sampled_from(NORMS),
    st.booleans(),
    st.floats(0.0, 3.0),
)
def test_certificate_against_cvxpy(sys_rng, T, norm, with_energy, delta):
    system, rng = sys_rng
    m, n = system.m, system.n
    u_min, u_max = -rng.uniform(0.1, 1.0, size=m), rng.uniform(0.1, 1.0, size=m)
    x_min, x_max = -rng.uniform(0.2, 1.0, size=n), rng.uniform(0.2, 1.0, size=n)
    energy = float(rng.uniform(0.1, 2.0)) if with_energy else None
    ctrl = Bounded(
        system, T, u_min=u_min, u_max=u_max, x_min=x_min, x_max=x_max, energy_budget=energy
    )
    x0 = rng.uniform(-0.2, 0.2, size=n)
    S = rng.normal(scale=0.3, size=(T, system.p))
    res = InfeasibilityAttack(ctrl, delta, norm=norm).perturb(x0, S)
    assert np.linalg.norm((res.forecast - S).ravel(), ORD[norm]) <= delta * (1 + 1e-12) + 1e-15
    S_hat = res.forecast.reshape(T, system.p)
    t, j, kind = res.info["constraint"]
    bound = (x_max if kind == "upper" else x_min)[j]
    lv = least_violation_cvxpy(system, T, x0, S_hat, u_min, u_max, energy, t, j, kind, bound)
    assert res.info["margin"] == pytest.approx(lv, abs=1e-6)
    if res.info["certified"] and res.info["margin"] > 1e-6:
        assert not feasible(system, T, x0, S_hat, u_min, u_max, x_min, x_max, energy)
    assert res.status == "failed"  # an LQR never reports an infeasible plan


def test_margin_is_maximal_over_the_ball():
    # one constraint x_T <= x_max for the paper's system: v(S_hat) = -2 + sum(S_hat) - T u_max ...
    system = InputDrivenSystem.paper()
    ctrl = Bounded(system, 4, u_min=0.0, u_max=1.0, x_max=2.0)
    S = np.ones(4)
    for norm, dual in (("l2", 2.0), ("linf", 4.0), ("l1", 1.0)):
        res = InfeasibilityAttack(ctrl, 0.5, norm=norm).perturb(0.0, S)
        # x_t = sum_{k<t} S_hat_k - sum_{k<t} u_k >= sum_{k<t} (S_hat_k - 1) with u <= 1, so
        # v_t(S_hat) = sum_{k<t} (S_hat_k - 1) - 2: -2 at S and -2 + 0.5 ||(1,..,1)||_* at best
        assert res.target_before == pytest.approx(-2.0)
        assert res.target_after == pytest.approx(-2.0 + 0.5 * dual)
        if norm != "l1":  # for l1 every t ties
            assert res.info["constraint"] == (4, 0, "upper")


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 6), st.booleans())
def test_min_linear_matches_linprog(seed, k, with_energy):
    rng = np.random.default_rng(seed)
    G = rng.normal(size=(4, k))
    G[rng.uniform(size=G.shape) < 0.2] = 0.0
    lo = rng.uniform(-2.0, 1.0, size=k)
    hi = lo + rng.uniform(0.0, 2.0, size=k)
    energy = float(rng.uniform(0.0, 4.0)) if with_energy else None
    ours = _min_linear(G, lo, hi, energy)
    for i in range(4):
        # variables (u, a) with |u| <= a, sum a <= E
        c = np.concatenate([G[i], np.zeros(k)])
        A_ub = np.block([[np.eye(k), -np.eye(k)], [-np.eye(k), -np.eye(k)]])
        b_ub = np.zeros(2 * k)
        if energy is not None:
            A_ub = np.vstack([A_ub, np.concatenate([np.zeros(k), np.ones(k)])])
            b_ub = np.append(b_ub, energy)
        bounds = [(lo[j], hi[j]) for j in range(k)] + [(0, None)] * k
        out = linprog(c, A_ub=A_ub, b_ub=b_ub, bounds=bounds, method="highs")
        if out.status == 2:
            assert ours[i] == np.inf
        else:
            assert ours[i] == pytest.approx(out.fun, abs=1e-9)


def test_unbounded_actions_give_minus_infinity_and_no_certificate():
    system = InputDrivenSystem.paper()
    ctrl = Bounded(system, 3, x_max=1.0)
    c, H, labels = least_violations(ctrl, np.zeros(1))
    assert np.all(np.isneginf(c))
    assert H.shape == (3, 3)
    assert labels[0] == (1, 0, "upper")
    res = InfeasibilityAttack(ctrl, 1.0).perturb(0.0, np.ones(3))
    assert not res.info["certified"]
    assert res.status == "failed"
    assert res.size == pytest.approx(1.0)


def test_bad_inputs():
    system = InputDrivenSystem.paper()
    with pytest.raises(ValueError, match="`controller` must have a finite state bound"):
        InfeasibilityAttack(LQRController(system, 3), 1.0)
    with pytest.raises(TypeError, match="`controller` must be a Controller"):
        InfeasibilityAttack(object(), 1.0)
    ctrl = Bounded(system, 3, x_max=1.0)
    with pytest.raises(ValueError, match="`delta` must be >= 0"):
        InfeasibilityAttack(ctrl, -1.0)
    with pytest.raises(ValueError, match="`forecast` must have 3 time steps"):
        InfeasibilityAttack(ctrl, 1.0).perturb(0.0, np.ones(2))

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize

from battery_adv_env import InputDrivenSystem
from battery_adv_env.attacks import CostAttack
from battery_adv_env.attacks.cost import max_quadratic_vertex
from battery_adv_env.control import LQRController
from tests.strategies import systems


def delta_j(system, T, x0, S, S_hat):
    """Cost increase of the LQR plan on S_hat over the plan on S, both on the real S."""
    ctrl = LQRController(system, T)
    return system.cost(ctrl.plan(x0, S_hat).u, S, x0) - system.cost(ctrl.plan(x0, S).u, S, x0)


@settings(max_examples=30, deadline=None)
@given(systems(), st.integers(1, 10), st.floats(0.1, 3.0), st.sampled_from([1, -1]))
def test_theorem1_exact_increase(sys_rng, T, delta, sign):
    system, rng = sys_rng
    x0 = rng.normal(size=system.n)
    S = rng.normal(size=(T, system.p))
    res = CostAttack(system, delta, sign=sign).perturb(x0, S)
    lam1 = np.linalg.eigvalsh(system.lift(T).Psi)[-1]
    dj = delta_j(system, T, x0, S, res.forecast)
    assert dj == pytest.approx(delta**2 * lam1, rel=1e-8)
    assert res.info["guaranteed_increase"] == pytest.approx(delta**2 * lam1, rel=1e-10)
    assert res.target_after - res.target_before == pytest.approx(dj, rel=1e-8)
    assert res.status == "ok"
    assert np.linalg.norm(res.forecast - S) == pytest.approx(delta, rel=1e-12)


@settings(max_examples=15, deadline=None)
@given(systems(max_dim=2), st.integers(1, 6))
def test_theorem1_no_search_beats_it(sys_rng, T):
    system, rng = sys_rng
    delta = 1.3
    x0 = rng.normal(size=system.n)
    S = rng.normal(size=(T, system.p))
    res = CostAttack(system, delta).perturb(x0, S)
    best = delta_j(system, T, x0, S, res.forecast)
    k = T * system.p
    # random search on the sphere and inside the ball, on the real cost
    for _ in range(200):
        z = rng.normal(size=k)
        z *= delta * rng.uniform(0.5, 1.0) ** (1 / k) / np.linalg.norm(z)
        assert delta_j(system, T, x0, S, S + z.reshape(T, -1)) <= best * (1 + 1e-9) + 1e-12

    # a constrained local optimiser, started at random points
    def neg(z):
        return -delta_j(system, T, x0, S, S + z.reshape(T, -1))

    cons = [{"type": "ineq", "fun": lambda z: delta**2 - z @ z}]
    for _ in range(3):
        z0 = rng.normal(size=k)
        z0 *= 0.5 * delta / np.linalg.norm(z0)
        out = minimize(neg, z0, method="SLSQP", constraints=cons, options={"ftol": 1e-12})
        z = out.x * min(1.0, delta / np.linalg.norm(out.x))  # back inside the ball
        assert -neg(z) <= best * (1 + 1e-8) + 1e-12


def brute_force(system, T, x0, S, delta, norm):
    k = T * system.p
    if norm == "linf":
        points = [np.array(z) * delta for z in itertools.product((-1.0, 1.0), repeat=k)]
    else:
        points = [s * delta * np.eye(k)[i] for i in range(k) for s in (-1.0, 1.0)]
    return max(delta_j(system, T, x0, S, S + z.reshape(T, -1)) for z in points)


@settings(max_examples=25, deadline=None)
@given(systems(max_dim=2), st.integers(1, 4), st.sampled_from(["linf", "l1"]))
def test_linf_l1_against_brute_force(sys_rng, T, norm):
    system, rng = sys_rng
    if T * system.p > 8:
        T = max(1, 8 // system.p)
    delta = 0.7
    x0 = rng.normal(size=system.n)
    S = rng.normal(size=(T, system.p))
    res = CostAttack(system, delta, norm=norm).perturb(x0, S)
    got = delta_j(system, T, x0, S, res.forecast)
    assert res.status == "ok"
    assert res.info["optimal"]
    assert got == pytest.approx(brute_force(system, T, x0, S, delta, norm), rel=1e-8, abs=1e-12)
    assert got == pytest.approx(res.info["guaranteed_increase"], rel=1e-8, abs=1e-12)
    ord_ = np.inf if norm == "linf" else 1
    assert np.linalg.norm((res.forecast - S).ravel(), ord_) == pytest.approx(delta, rel=1e-12)


def test_l1_closed_form_is_the_largest_diagonal():
    system = InputDrivenSystem.paper()
    T, delta = 7, 0.4
    res = CostAttack(system, delta, norm="l1").perturb(1.0, np.ones(T))
    psi = system.lift(T).Psi
    assert res.info["guaranteed_increase"] == pytest.approx(delta**2 * psi.diagonal().max())
    assert np.count_nonzero(res.forecast - 1.0) == 1


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 10))
def test_max_quadratic_vertex_matches_enumeration(seed, k):
    rng = np.random.default_rng(seed)
    G = rng.normal(size=(k, k))
    psi = G @ G.T
    v1 = np.linalg.eigh(psi)[1][:, -1]
    z, exact = max_quadratic_vertex(psi, v1)
    assert exact
    best = max(np.array(c) @ psi @ np.array(c) for c in itertools.product((-1.0, 1.0), repeat=k))
    assert z @ psi @ z == pytest.approx(best, rel=1e-12)


def test_sign_equivalent_nonnegative_psi_is_exact_without_enumeration():
    # D Psi D >= 0 for D = diag(1, -1, 1): the sign vector of v1 is optimal
    D = np.diag([1.0, -1.0, 1.0] * 8)
    rng = np.random.default_rng(3)
    G = np.abs(rng.normal(size=(24, 24)))
    psi = D @ (G @ G.T) @ D
    v1 = np.linalg.eigh(psi)[1][:, -1]
    z, exact = max_quadratic_vertex(psi, v1)
    assert exact
    assert z @ psi @ z == pytest.approx(np.abs(psi).sum(), rel=1e-12)  # the upper bound


def test_linf_heuristic_is_labelled_and_one_flip_optimal():
    rng = np.random.default_rng(0)
    A = np.array([[0.5, 0.9], [-0.9, 0.5]])
    system = InputDrivenSystem(A, np.eye(2), rng.normal(size=(2, 2)), np.eye(2), np.eye(2))
    T = 12  # T p = 24 > 20: no enumeration
    psi = system.lift(T).Psi
    v1 = np.linalg.eigh(psi)[1][:, -1]
    s = np.sign(v1)
    assert np.any(s[:, None] * psi * s[None, :] < -1e-9)  # the exact shortcut does not apply
    res = CostAttack(system, 0.5, norm="linf").perturb(np.zeros(2), np.zeros((T, 2)))
    assert res.status == "heuristic"
    assert not res.info["optimal"]
    z = (res.forecast / 0.5).ravel()
    val = z @ psi @ z
    assert val >= s @ psi @ s - 1e-12
    for i in range(z.size):  # no single flip improves
        w = z.copy()
        w[i] = -w[i]
        assert w @ psi @ w <= val * (1 + 1e-12)


def test_controller_input_and_horizon_check():
    system = InputDrivenSystem.paper()
    ctrl = LQRController(system, 5)
    res = CostAttack(ctrl, 0.3).perturb(1.0, np.ones(5))
    assert res.forecast.shape == (5,)
    assert res.status == "ok"
    assert res.info["optimal"]
    with pytest.raises(ValueError, match="`forecast` must have 5 time steps"):
        CostAttack(ctrl, 0.3).perturb(1.0, np.ones(4))


def test_does_not_modify_inputs_and_direction_is_cached():
    system = InputDrivenSystem.paper()
    S = np.ones((6, 1))
    keep = S.copy()
    attack = CostAttack(system, 0.3)
    r1 = attack.perturb(1.0, S)
    r2 = attack.perturb(2.0, S + 1.0)
    np.testing.assert_array_equal(S, keep)
    np.testing.assert_allclose(r1.forecast - S, r2.forecast - (S + 1.0), atol=1e-15)


def test_bad_inputs():
    system = InputDrivenSystem.paper()
    with pytest.raises(ValueError, match="`sign` must be \\+1 or -1, got 0"):
        CostAttack(system, 1.0, sign=0)
    with pytest.raises(TypeError, match="`system_or_controller` must be"):
        CostAttack("paper", 1.0)
    attack = CostAttack(system, 1.0)
    with pytest.raises(ValueError, match="`forecast` must be finite"):
        attack.perturb(1.0, [1.0, np.nan])
    with pytest.raises(ValueError, match="`x0` must be finite"):
        attack.perturb(np.inf, [1.0, 2.0])
    with pytest.raises(ValueError, match="`forecast` must have shape \\(T, 1\\)"):
        attack.perturb(1.0, np.ones((3, 2)))
    with pytest.raises(TypeError, match="`forecast` must be numeric"):
        attack.perturb(1.0, ["a", "b"])

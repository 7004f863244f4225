import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from battery_adv_env import InputDrivenSystem
from battery_adv_env.attacks import NORMS, GradientAttack
from battery_adv_env.control import LQRController
from tests.strategies import systems

ORD = {"l2": 2, "linf": np.inf, "l1": 1}


def unit(g, norm):
    """The steepest-ascent unit step, written out independently."""
    if norm == "l2":
        return g / np.linalg.norm(g)
    if norm == "linf":
        return np.sign(g)
    out = np.zeros_like(g)
    i = np.argmax(np.abs(g))
    out[i] = np.sign(g[i])
    return out


def lqr_jacobian(system, T):
    lifted = system.lift(T)
    return -np.linalg.solve(np.asarray(lifted.K), np.asarray(lifted.L))


@settings(max_examples=30, deadline=None)
@given(
    systems(max_dim=2),
    st.integers(2, 8),
    st.sampled_from(NORMS),
    st.sampled_from(["max_u", "min_u", "l1_u"]),
)
def test_fgsm_equals_the_one_step_formula(sys_rng, T, norm, name):
    system, rng = sys_rng
    x0 = rng.normal(size=system.n)
    S = rng.normal(size=(T, system.p))
    delta = 0.4
    res = GradientAttack(LQRController(system, T), name, delta, norm=norm).perturb(x0, S)
    J = lqr_jacobian(system, T)
    u = LQRController(system, T).plan(x0, S).u.ravel()
    if name == "max_u":
        g = J[np.argmax(u)]
    elif name == "min_u":
        g = -J[np.argmax(-u)]
    else:
        g = J.T @ np.sign(u)
    expected = S.ravel() + delta * unit(g, norm)
    np.testing.assert_allclose(res.forecast.ravel(), expected, rtol=1e-9, atol=1e-9)
    assert res.status == "ok"
    np.testing.assert_allclose(res.info["gradient"].ravel(), g, rtol=1e-8, atol=1e-10)
    u_hat = LQRController(system, T).plan(x0, res.forecast).u.ravel()
    direct = {"max_u": u_hat.max(), "min_u": (-u_hat).max(), "l1_u": np.abs(u_hat).sum()}[name]
    assert res.target_after == pytest.approx(direct, rel=1e-12)


def test_cost_target_has_zero_gradient_at_the_lqr_optimum():
    """Sec. III-C: J(u*(S_hat); S) is minimal at S_hat = S, so one step cannot move."""
    system = InputDrivenSystem.paper()
    ctrl = LQRController(system, 10)
    S = 1.0 + np.sin(np.arange(10.0))
    res = GradientAttack(ctrl, "cost", 0.5).perturb(1.0, S)
    assert res.status == "zero_gradient"
    np.testing.assert_array_equal(res.forecast, S)
    assert res.size == 0.0
    assert res.target_after == res.target_before
    pgd = GradientAttack(ctrl, "cost", 0.5, method="pgd", steps=20, seed=0).perturb(1.0, S)
    assert pgd.status == "ok"
    assert pgd.info["random_jumps"] >= 1
    assert pgd.target_after > pgd.target_before
    lam1 = np.linalg.eigvalsh(system.lift(10).Psi)[-1]
    assert pgd.target_after - pgd.target_before <= 0.25 * lam1 * (1 + 1e-9)  # Theorem 1 bound
    assert pgd.target_after - pgd.target_before >= 0.9 * 0.25 * lam1  # PGD finds the eigenvector


class SaturatedLQR(LQRController):
    """A controller whose every action sits at a bound: d u*/d S_hat = 0."""

    def jacobian(self, x0, forecast):
        return np.zeros((self.horizon * self.system.m, self.horizon * self.system.p))


@pytest.mark.parametrize("method", ["fgsm", "pgd", "adam"])
def test_zero_gradient_status_and_restarts(method):
    ctrl = SaturatedLQR(InputDrivenSystem.paper(), 6)
    S = np.ones(6)
    res = GradientAttack(ctrl, "max_u", 0.5, method=method, steps=3, seed=1).perturb(1.0, S)
    if method == "fgsm":
        assert res.status == "zero_gradient"
        np.testing.assert_array_equal(res.forecast, S)
    else:  # the search jumps to random points instead of stopping
        assert res.info["random_jumps"] == 3
        assert res.size > 0
        assert res.status == "ok"
        assert res.target_after == max(res.info["history"])


@settings(max_examples=20, deadline=None)
@given(
    systems(max_dim=2), st.integers(3, 8), st.sampled_from(NORMS), st.sampled_from(["pgd", "adam"])
)
def test_pgd_and_adam_never_end_below_fgsm(sys_rng, T, norm, method):
    system, rng = sys_rng
    ctrl = LQRController(system, T)
    x0 = rng.normal(size=system.n)
    S = rng.normal(size=(T, system.p))
    fgsm = GradientAttack(ctrl, "l1_u", 0.8, norm=norm).perturb(x0, S)
    it = GradientAttack(ctrl, "l1_u", 0.8, norm=norm, method=method, steps=8, restarts=1, seed=0)
    res = it.perturb(x0, S)
    assert res.target_after >= fgsm.target_after - 1e-9 * max(1.0, abs(fgsm.target_after))
    assert res.info["iterations"] == 1 + 2 * 9
    assert np.linalg.norm((res.forecast - S).ravel(), ORD[norm]) <= 0.8 * (1 + 1e-12)


def test_pgd_on_a_linear_target_stays_at_the_exact_optimum():
    # max_u with one dominant entry is linear near S: FGSM is already optimal over the ball
    system = InputDrivenSystem.paper()
    ctrl = LQRController(system, 5)
    S = np.array([0.0, 0.0, 5.0, 0.0, 0.0])
    fgsm = GradientAttack(ctrl, "max_u", 0.1).perturb(0.0, S)
    pgd = GradientAttack(ctrl, "max_u", 0.1, method="pgd", steps=10).perturb(0.0, S)
    assert pgd.target_after == pytest.approx(fgsm.target_after, rel=1e-12)


def test_seeded_search_is_deterministic():
    system = InputDrivenSystem.paper()
    S = np.cos(np.arange(8.0))
    runs = [
        GradientAttack(
            LQRController(system, 8), "max_u", 0.5, method="adam", steps=5, restarts=2, seed=7
        ).perturb(1.0, S)
        for _ in range(2)
    ]
    np.testing.assert_array_equal(runs[0].forecast, runs[1].forecast)
    assert runs[0].info["history"] == runs[1].info["history"]


def test_custom_target_pair():
    system = InputDrivenSystem.paper()
    ctrl = LQRController(system, 6)
    S = np.linspace(0.0, 1.0, 6)
    pair = (lambda u, x: float((u**2).sum()), lambda u, x: (2 * u, np.zeros_like(x)))
    res = GradientAttack(ctrl, pair, 0.2).perturb(1.0, S)
    J = lqr_jacobian(system, 6)
    u = ctrl.plan(1.0, S).u.ravel()
    np.testing.assert_allclose(res.forecast, S + 0.2 * unit(J.T @ (2 * u), "l2"), atol=1e-12)
    assert res.target_after == pytest.approx((ctrl.plan(1.0, res.forecast).u ** 2).sum())


def test_info_contents():
    ctrl = LQRController(InputDrivenSystem.paper(), 4)
    res = GradientAttack(ctrl, "max_u", 0.3).perturb(1.0, np.ones((4, 1)))
    assert set(res.info) >= {"iterations", "history", "gradient", "random_jumps", "plan_status"}
    assert res.info["gradient"].shape == (4, 1)
    assert res.info["plan_status"] == "optimal"
    assert res.forecast.shape == (4, 1)
    assert res.norm == "l2"
    assert res.delta == 0.3


def test_bad_inputs():
    ctrl = LQRController(InputDrivenSystem.paper(), 4)
    with pytest.raises(ValueError, match="`method` must be one of"):
        GradientAttack(ctrl, "max_u", 1.0, method="sgd")
    with pytest.raises(ValueError, match="`target` must be one of"):
        GradientAttack(ctrl, "max_x", 1.0)
    with pytest.raises(TypeError, match="`controller` must be a Controller"):
        GradientAttack("lqr", "max_u", 1.0)
    from battery_adv_env.control.base import Controller

    class NoJacobian(Controller):
        def plan(self, x0, forecast):
            raise AssertionError

    with pytest.raises(TypeError, match="`controller` must provide a jacobian"):
        GradientAttack(NoJacobian(InputDrivenSystem.paper(), 4), "max_u", 1.0)
    with pytest.raises(ValueError, match="`steps` must be >= 1, got 0"):
        GradientAttack(ctrl, "max_u", 1.0, steps=0)
    with pytest.raises(TypeError, match="`steps` must be an integer"):
        GradientAttack(ctrl, "max_u", 1.0, steps=2.5)
    with pytest.raises(ValueError, match="`restarts` must be >= 0, got -1"):
        GradientAttack(ctrl, "max_u", 1.0, restarts=-1)
    with pytest.raises(ValueError, match="`step_size` must be a positive finite number"):
        GradientAttack(ctrl, "max_u", 1.0, step_size=0.0)
    with pytest.raises(ValueError, match="`smooth` must be a positive finite number"):
        GradientAttack(ctrl, "max_u", 1.0, smooth=-1.0)
    with pytest.raises(TypeError, match="`smooth` must be a positive real number"):
        GradientAttack(ctrl, "max_u", 1.0, smooth="0.1")
    with pytest.raises(TypeError, match="`seed` must be an int"):
        GradientAttack(ctrl, "max_u", 1.0, seed=1.5)
    attack = GradientAttack(ctrl, "max_u", 1.0)
    with pytest.raises(ValueError, match="`forecast` must have 4 time steps"):
        attack.perturb(1.0, np.ones(5))
    with pytest.raises(ValueError, match="`forecast` must be finite"):
        attack.perturb(1.0, [1.0, np.nan, 1.0, 1.0])


def test_fgsm_through_a_cvxpy_controller_matches_finite_differences():
    import cvxpy as cp

    from battery_adv_env.control import CvxpyController

    system, T = InputDrivenSystem.paper(), 6
    u, x = cp.Variable(T), cp.Variable(T + 1)
    x0, s = cp.Parameter(), cp.Parameter(T)
    cons = [x[0] == x0, x[1:] == x[:-1] - u + s, u >= 0.0, u <= 1.6]
    prob = cp.Problem(cp.Minimize(cp.sum_squares(x) + cp.sum_squares(u)), cons)
    ctrl = CvxpyController(system, T, prob, u=u, x0=x0, forecast=s)
    S = np.array([1.0, 3.0, 0.5, 2.0, 4.0, 1.0])
    res = GradientAttack(ctrl, "l1_u", 0.3).perturb(1.0, S)
    lqr_free = GradientAttack(LQRController(system, T), "l1_u", 0.3).perturb(1.0, S)
    step = 1e-5
    fd = np.array(
        [
            (
                np.abs(ctrl.plan(1.0, S + step * e).u).sum()
                - np.abs(ctrl.plan(1.0, S - step * e).u).sum()
            )
            / (2 * step)
            for e in np.eye(T)
        ]
    )
    np.testing.assert_allclose(res.info["gradient"].ravel(), fd, atol=1e-4)
    assert not np.allclose(res.forecast, lqr_free.forecast)  # the box changes the attack

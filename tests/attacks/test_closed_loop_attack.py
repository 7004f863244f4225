"""`ClosedLoopAttack`: exact gradients through the closed loop, checked against the env itself.

The independent references: an episode run by hand on `BatteryStorageEnv`
(every window tampered, the controller's plan, the env's clip and dynamics),
central differences of its realised target, and for the LQR two closed forms of
the best attack (the closed loop is affine in the perturbations).
"""

import itertools

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings

from battery_adv_env import InputDrivenSystem
from battery_adv_env.attacks import ClosedLoopAttack, norm_of
from battery_adv_env.attacks.episode.replay import ReplayAttack
from battery_adv_env.attacks.episode.rollout import (
    episode_gradient,
    episode_target,
    episode_windows,
    rollout,
)
from battery_adv_env.control import LQRController, MPCConstraints, MPCController
from battery_adv_env.envs import BatteryStorageEnv
from battery_adv_env.evaluation.receding_horizon import run_episode
from tests.strategies import systems


def env_episode(ctrl, demand, T, d, u_min=-np.inf, u_max=np.inf, x0=None):
    """Run the env by hand: plan on the observed window plus ``d[t]``, apply the first action."""
    system = ctrl.system
    env = BatteryStorageEnv(
        system=system, demand=demand, episode_length=T, forecast_horizon=ctrl.horizon,
        x0=x0, u_min=u_min, u_max=u_max,
    )  # fmt: skip
    obs, _ = env.reset(seed=0, options={"window": 0})
    for t in range(T):
        obs, *_ = env.step(ctrl.plan(obs["state"], obs["forecast"] + d[t]).u[0])
    return env.actions, env.states


def realised(target, ctrl, demand, T, d, **kw):
    u, x = env_episode(ctrl, demand, T, d, **kw)
    return target.value(u, x)


def paper_mpc(H=4):
    return MPCController(
        InputDrivenSystem.paper(), H, constraints=MPCConstraints(u_min=0.5, u_max=1.6)
    )


def demand(L=12):
    return 1.0 + 0.6 * np.sin(np.arange(L) / 1.7)


def gradient_at(ctrl, S, T, d, target, lo, hi, x0):
    windows = episode_windows(S.reshape(len(S), -1), T, ctrl.horizon)
    roll = rollout(ctrl, windows, S.reshape(len(S), -1)[:T], x0, d, lo, hi)
    return episode_gradient(target, ctrl.system, roll)


def central_differences(target, ctrl, S, T, d, h, **kw):
    grad = np.zeros(d.size)
    for k in range(d.size):
        e = np.zeros(d.size)
        e[k] = h
        e = e.reshape(d.shape)
        grad[k] = (
            realised(target, ctrl, S, T, d + e, **kw) - realised(target, ctrl, S, T, d - e, **kw)
        ) / (2 * h)
    return grad.reshape(d.shape[0], -1)


# -- the forward pass is the env's episode ---------------------------------------------------
@pytest.mark.parametrize("clip", [False, True])
def test_rollout_is_the_env_episode(clip):
    ctrl = paper_mpc() if not clip else LQRController(InputDrivenSystem.paper(), 4)
    lo, hi = (0.7, 1.3) if clip else (0.5, 1.6)  # the env's clip narrower than the LQR's plans
    S, T = demand(), 9
    d = np.random.default_rng(0).normal(scale=0.3, size=(T, 4, 1))
    roll = rollout(ctrl, episode_windows(S.reshape(-1, 1), T, 4), S.reshape(-1, 1), np.ones(1), d,
                   np.array([lo]), np.array([hi]))  # fmt: skip
    u, x = env_episode(ctrl, S, T, d, lo, hi)
    np.testing.assert_array_equal(roll.u, u)
    np.testing.assert_array_equal(roll.x, x)
    if clip:
        assert np.any(roll.u == lo) or np.any(roll.u == hi)
        clipped = (roll.u == lo) | (roll.u == hi)
        assert np.all(roll.du_dd[clipped[:, 0]] == 0.0)


def test_result_replays_through_forecast_attack_to_the_same_cost():
    ctrl, S = paper_mpc(), demand()
    res = ClosedLoopAttack(ctrl, 0.4, steps=4, seed=0).perturb_episode(S, 1.0, 8)
    ep = run_episode(S, ctrl, attack=res.replay(), episode_length=8, u_min=0.5, u_max=1.6)
    assert ep["cost"] == res.target_after
    np.testing.assert_array_equal(ep["u"], res.u)
    np.testing.assert_array_equal(ep["sizes"], res.sizes)
    assert set(ep["statuses"]) == {"ok"}


def test_replay_attack_leaves_unknown_windows_alone():
    d = np.full((2, 3, 1), 0.1)
    windows = np.arange(6.0).reshape(2, 3, 1)
    attack = ReplayAttack(d, windows, np.zeros((2, 1)))
    assert attack.perturb([0.0], windows[1]).info["step"] == 1
    res = attack.perturb([5.0], windows[0])  # right window, wrong state
    assert res.status == "unscripted"
    assert res.size == 0.0
    longer = np.vstack([windows[0], [[9.0]]])  # a longer window: matched on its first rows
    np.testing.assert_allclose(attack.perturb([0.0], longer).forecast[:, 0], [0.1, 1.1, 2.1, 9.0])


# -- the backward pass is the gradient of the env's realised target ---------------------------
@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(systems(max_dim=2))
def test_episode_gradient_matches_central_differences_lqr(sys_rng):
    system, rng = sys_rng
    H, T = 2, 3
    ctrl = LQRController(system, H)
    S = rng.normal(size=(T + H, system.p))
    x0 = rng.normal(size=system.n)
    d = rng.normal(scale=0.2, size=(T, H, system.p))
    free = np.full(system.m, np.inf)
    for name in ("cost", "max_u"):
        target = episode_target(name, ctrl)
        h0, grad, _ = gradient_at(ctrl, S, T, d, target, -free, free, x0)
        u, _ = env_episode(ctrl, S, T, d, x0=x0)
        if name == "max_u":  # the subgradient is the gradient where the argmax is unique
            top = np.sort(u.reshape(-1))
            assume(top.size == 1 or top[-1] - top[-2] > 1e-3)
        fd = central_differences(target, ctrl, S, T, d, 1e-6, x0=x0)
        scale = max(1.0, float(np.max(np.abs(fd))))
        assert np.max(np.abs(grad - fd)) <= 1e-5 * scale
        assert h0 == pytest.approx(realised(target, ctrl, S, T, d, x0=x0), rel=1e-12)


def test_episode_gradient_matches_central_differences_mpc_with_clipping():
    """The paper system: the MPC's box binds at some steps, the env clips others (below 1.6)."""
    ctrl = MPCController(
        InputDrivenSystem.paper(), 5, constraints=MPCConstraints(u_min=0.5, u_max=1.6)
    )
    S, T = 1.0 + 0.6 * np.sin(np.arange(16) / 1.7), 10
    d = np.random.default_rng(0).normal(scale=0.2, size=(T, 5, 1))
    lo, hi = 0.5, 1.5
    windows = episode_windows(S.reshape(-1, 1), T, 5)
    roll = rollout(ctrl, windows, S.reshape(-1, 1), np.ones(1), d, np.array([lo]), np.array([hi]))
    wanted = np.array([ctrl.plan(roll.x[t], windows[t] + d[t]).u[0, 0] for t in range(T)])
    assert np.any(wanted == 1.6)  # on the MPC's own bound
    assert np.any((wanted > hi) & (wanted < 1.6))  # free in the MPC, clipped by the env
    assert np.any((wanted > lo) & (wanted < hi))  # free
    assert np.all(roll.du_dd[wanted > hi] == 0.0)
    for name in ("cost", "l1_u"):
        target = episode_target(name, ctrl)
        _, grad, _ = episode_gradient(target, ctrl.system, roll)
        fd = central_differences(target, ctrl, S, T, d, 1e-7, u_min=lo, u_max=hi)
        np.testing.assert_allclose(grad, fd, atol=1e-5 * max(1.0, float(np.max(np.abs(fd)))))


def test_callable_target_and_forecast_jacobian_only_controllers():
    """A callable target (numeric gradient) and a controller without first_action_jacobians."""

    class ForecastJacobianOnly:  # the MPC seen through plan and jacobian_with_plan only
        def __init__(self, inner):
            self.inner, self.system, self.horizon = inner, inner.system, inner.horizon
            self.bounds = inner.bounds

        def plan(self, x0, forecast):
            return self.inner.plan(x0, forecast)

        def jacobian_with_plan(self, x0, forecast):
            return self.inner.jacobian_with_plan(x0, forecast)

    ctrl = paper_mpc(5)
    S, T = demand(14), 7
    d = np.random.default_rng(2).normal(scale=0.2, size=(T, 5, 1))
    lo, hi = np.array([0.5]), np.array([1.6])

    def h(u, x):
        return float(np.sum(x[1:] ** 3) + np.sum(u))

    target = episode_target(h, ctrl)
    _, exact, _ = gradient_at(ctrl, S, T, d, episode_target("cost", ctrl), lo, hi, np.ones(1))
    _, generic, _ = gradient_at(ForecastJacobianOnly(ctrl), S, T, d,
                                episode_target("cost", ctrl), lo, hi, np.ones(1))  # fmt: skip
    np.testing.assert_allclose(generic, exact, rtol=1e-10, atol=1e-10)
    _, grad, _ = gradient_at(ctrl, S, T, d, target, lo, hi, np.ones(1))
    fd = central_differences(target, ctrl, S, T, d, 1e-6, u_min=0.5, u_max=1.6)
    np.testing.assert_allclose(grad, fd, atol=1e-5 * max(1.0, float(np.max(np.abs(fd)))))


# -- the LQR's closed loop is affine in d: two closed forms of the best attack ----------------
def lqr_rows(system, H):
    lifted = system.lift(H)
    Kx = -lifted.solve_K(lifted.M.T @ lifted.Qbar @ lifted.Phi)[: system.m]
    kd = -lifted.solve_K(lifted.L)[: system.m]
    return Kx, kd


def loop_cost(system, W, S, x0, c, Kx, kd):
    """``J`` of the loop ``u_t = Kx x_t + kd W_t + c_t`` on the real demand ``S``."""
    x, J = x0.copy(), float(x0 @ system.Q @ x0)
    for t in range(c.shape[0]):
        u = Kx @ x + kd @ W[t].reshape(-1) + c[t]
        x = system.A @ x + system.B @ u + system.C @ S[t]
        J += float(x @ system.Q @ x + u @ system.R @ u)
    return J


def one_input_system(seed):
    if seed == 0:
        return InputDrivenSystem.paper()
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(2, 2))
    A *= 0.9 / max(abs(np.linalg.eigvals(A)))
    return InputDrivenSystem(
        A, rng.normal(size=(2, 1)), rng.normal(size=(2, 1)), np.eye(2), np.eye(1)
    )


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_lqr_window_budget_attains_the_enumerated_optimum(seed):
    """m = 1: window t acts only through c_t = kd d_t, |c_t| <= delta ||kd||; J is convex in c,
    so the best attack is a sign pattern of the box's vertices (all 2^T enumerated)."""
    system = one_input_system(seed)
    T, H, delta = 7, 3, 0.7
    rng = np.random.default_rng(10 + seed)
    S, x0 = rng.normal(size=(T + H, 1)) + 1.0, np.ones(system.n)
    Kx, kd = lqr_rows(system, H)
    W = episode_windows(S, T, H)
    r = delta * np.linalg.norm(kd)
    best = max(
        loop_cost(system, W, S, x0, r * np.array(s)[:, None], Kx, kd)
        for s in itertools.product((1.0, -1.0), repeat=T)
    )
    res = ClosedLoopAttack(LQRController(system, H), delta, steps=30, seed=0).perturb_episode(
        S, x0, T
    )
    assert res.target_before == pytest.approx(loop_cost(system, W, S, x0, np.zeros((T, 1)), Kx, kd))
    assert res.target_after == pytest.approx(best, rel=1e-9)
    assert np.all(res.sizes <= delta)


def test_lqr_episode_budget_solves_the_trust_region_problem():
    """Episode l2 budget: max J0 + 2 g'c + c'Gc over ||c|| <= delta ||kd||, the trust-region
    subproblem, solved by its secular equation (the maximiser is c = (lam I - G)^-1 g)."""
    system = one_input_system(1)
    T, H, delta = 6, 3, 1.5
    rng = np.random.default_rng(4)
    S, x0 = rng.normal(size=(T + H, 1)) + 1.0, np.ones(2)
    Kx, kd = lqr_rows(system, H)
    W = episode_windows(S, T, H)

    def J(c):
        return loop_cost(system, W, S, x0, c.reshape(T, 1), Kx, kd)

    J0, eye = J(np.zeros(T)), np.eye(T)
    g = np.array([(J(e) - J(-e)) / 4.0 for e in eye])  # exact for a quadratic
    G = np.array([[(J(a + b) - J(a - b) - J(b - a) + J(-a - b)) / 8.0 for b in eye] for a in eye])
    vals, vecs = np.linalg.eigh(0.5 * (G + G.T))
    r, gv = delta * np.linalg.norm(kd), vecs.T @ g
    lo, hi = vals[-1] + 1e-12, vals[-1] + np.linalg.norm(g) / r + 1.0
    for _ in range(200):  # ||c(lam)|| = r: decreasing in lam > lambda_max
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if np.linalg.norm(gv / (mid - vals)) > r else (lo, mid)
    best = J(vecs @ (gv / (hi - vals)))
    attack = ClosedLoopAttack(LQRController(system, H), delta, budget="episode", steps=40, seed=0)
    res = attack.perturb_episode(S, x0, T)
    assert norm_of(res.sizes, "l2") <= delta
    assert res.target_after <= best * (1 + 1e-12)  # nothing beats the global optimum
    assert res.target_after - J0 >= (1 - 1e-4) * (best - J0)


# -- budgets, statuses, seeds and errors -------------------------------------------------------
@pytest.mark.parametrize("norm", ["l2", "linf", "l1"])
@pytest.mark.parametrize("budget", ["window", "episode"])
@pytest.mark.parametrize("method", ["adam", "pgd"])
def test_budgets_are_respected_and_the_target_never_falls(norm, budget, method):
    ctrl, S = (
        MPCController(
            InputDrivenSystem.paper(), 4, constraints=MPCConstraints(u_min=0.5, u_max=2.5)
        ),
        demand(),
    )
    for target in ("cost", "max_u"):
        attack = ClosedLoopAttack(ctrl, 0.3, target=target, norm=norm, budget=budget,
                                  method=method, steps=3, restarts=1, seed=0)  # fmt: skip
        res = attack.perturb_episode(S, 1.0, 6)
        assert res.perturbations.shape == (6, 4, 1)
        sizes = np.array([norm_of(d, norm) for d in res.perturbations])
        if budget == "window" or norm == "linf":
            assert np.all(sizes <= 0.3)
        else:
            assert norm_of(res.perturbations, norm) <= 0.3
        np.testing.assert_allclose(res.sizes, sizes, rtol=1e-12)
        assert res.target_after >= res.target_before
        assert res.status == "ok"
        u, x = env_episode(ctrl, S, 6, res.perturbations, 0.5, 2.5)
        assert attack.target.value(u, x) == res.target_after


def test_seeded_restarts_are_deterministic():
    ctrl, S = paper_mpc(), demand()
    runs = [
        ClosedLoopAttack(ctrl, 0.3, steps=2, restarts=2, seed=7).perturb_episode(S, 1.0, 6)
        for _ in range(2)
    ]
    np.testing.assert_array_equal(runs[0].perturbations, runs[1].perturbations)
    assert runs[0].info["history"] == runs[1].info["history"]


def test_a_saturated_controller_has_a_zero_gradient():
    ctrl = paper_mpc()
    res = ClosedLoopAttack(ctrl, 0.3, steps=2).perturb_episode(np.full(10, 9.0), 1.0, 6)
    assert res.status == "zero_gradient"
    assert not np.any(res.perturbations)
    assert res.target_after == res.target_before


def test_zero_budget_returns_the_clean_episode():
    res = ClosedLoopAttack(paper_mpc(), 0.0, steps=2).perturb_episode(demand(), 1.0, 6)
    assert res.status == "no_increase"
    assert res.target_after == res.target_before


class PlanOnly:
    """A controller with a plan but no jacobian of any kind."""

    def __init__(self):
        self.inner = paper_mpc()
        self.system, self.horizon = self.inner.system, self.inner.horizon

    def plan(self, x0, forecast):
        return self.inner.plan(x0, forecast)


@pytest.mark.parametrize(
    ("make", "error", "pattern"),
    [
        (lambda: ClosedLoopAttack(paper_mpc(), -0.1), ValueError, r"`delta` must be >= 0, got -0.1"),  # noqa: E501
        (lambda: ClosedLoopAttack(paper_mpc(), np.nan), ValueError, r"`delta` must be finite, got nan"),  # noqa: E501
        (lambda: ClosedLoopAttack(paper_mpc(), "1"), TypeError, r"`delta` must be a real number"),
        (lambda: ClosedLoopAttack(PlanOnly(), 0.1), TypeError, r"`controller` must provide"),
        (lambda: ClosedLoopAttack(object(), 0.1), TypeError, r"`controller` must be a controller"),
        (lambda: ClosedLoopAttack(paper_mpc(), 0.1, norm="l3"), ValueError, r"`norm`"),
        (lambda: ClosedLoopAttack(paper_mpc(), 0.1, budget="day"), ValueError, r"`budget`"),
        (lambda: ClosedLoopAttack(paper_mpc(), 0.1, method="fgsm"), ValueError, r"`method`"),
        (lambda: ClosedLoopAttack(paper_mpc(), 0.1, steps=0), ValueError, r"`steps`"),
        (lambda: ClosedLoopAttack(paper_mpc(), 0.1, restarts=-1), ValueError, r"`restarts`"),
        (lambda: ClosedLoopAttack(paper_mpc(), 0.1, target="max_x"), ValueError, r"`target`"),
        (lambda: ClosedLoopAttack(paper_mpc(), 0.1, target="state_violation"), ValueError,
         r"`target` 'state_violation' needs a controller with state bounds"),
    ],
)  # fmt: skip
def test_bad_arguments_raise_typed_errors(make, error, pattern):
    with pytest.raises(error, match=pattern):
        make()


def test_bad_episodes_raise_errors_naming_the_argument():
    attack = ClosedLoopAttack(paper_mpc(), 0.1, steps=1)
    with pytest.raises(
        ValueError, match=r"`episode_length` must be >= the controller's horizon 4, got 3"
    ):
        attack.perturb_episode(demand(), 1.0, 3)
    with pytest.raises(
        ValueError, match=r"`episode_length` must be <= the demand's length 12, got 13"
    ):
        attack.perturb_episode(demand(), 1.0, 13)
    with pytest.raises(ValueError, match="demand"):
        attack.perturb_episode([1.0, np.nan, 2.0, 1.0, 1.0], 1.0)


def test_state_violation_target_against_state_bounds():
    ctrl = MPCController(
        InputDrivenSystem.paper(), 4, constraints=MPCConstraints(u_min=0.5, u_max=1.6, x_max=0.6)
    )
    res = ClosedLoopAttack(ctrl, 0.5, target="state_violation", steps=4).perturb_episode(
        demand(), 1.0, 6
    )
    _u, x = env_episode(ctrl, demand(), 6, res.perturbations, 0.5, 1.6)
    assert res.target_after == pytest.approx(float(np.maximum(x[1:] - 0.6, 0.0).sum()), rel=1e-12)
    assert res.target_after >= res.target_before


@pytest.mark.parametrize("budget", ["window", "episode"])
def test_the_white_box_attack_never_ends_below_the_online_one(budget):
    from battery_adv_env.attacks import OnlineAttack

    ctrl, S, T = paper_mpc(), demand(), 8
    res = ClosedLoopAttack(ctrl, 0.3, budget=budget, steps=2, seed=0).perturb_episode(S, 1.0, T)
    share = 0.3 if budget == "window" else 0.3 / np.sqrt(T)  # ForecastAttack's episode share
    online = run_episode(S, ctrl, attack=OnlineAttack(ctrl, share), episode_length=T,
                         u_min=0.5, u_max=1.6)  # fmt: skip
    assert res.target_after >= online["cost"]


def test_power_limits_in_the_wrong_order_are_refused():
    attack = ClosedLoopAttack(paper_mpc(), 0.5, steps=2, seed=0)
    with pytest.raises(ValueError, match=r"`u_min` must be <= `u_max`, got u_min=5 and u_max=1"):
        attack.perturb_episode(demand(), 1.0, episode_length=6, u_min=5, u_max=1)

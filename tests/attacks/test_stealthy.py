"""StealthyCostAttack: closed forms, cvxpy's SDP, brute force, and the detector's threshold."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
from hypothesis import given, settings
from hypothesis import strategies as st

from battery_adv_env import InputDrivenSystem
from battery_adv_env.attacks import StealthyCostAttack
from battery_adv_env.attacks._qcqp import max_quadratic_two_ellipsoids, sdp_bound
from battery_adv_env.control import LQRController
from battery_adv_env.defenses import ChiSquareDetector, CusumDetector, NotFittedError
from battery_adv_env.envs import BatteryStorageEnv
from battery_adv_env.wrappers import ForecastAttack

T = 12
PAPER = InputDrivenSystem.paper()
LAGS = np.abs(np.subtract.outer(np.arange(T), np.arange(T)))
SIGMA = 0.4**2 * 0.9**LAGS
S12 = 15.0 + 4.0 * np.sin(np.arange(T) / 3.0)


def _random_problem(seed: int, k: int):
    rng = np.random.default_rng(seed)
    G, H = rng.standard_normal((k, k)), rng.standard_normal((k, k))
    return rng, G @ G.T, H @ H.T + 0.1 * np.eye(k), rng.uniform(0.3, 2.0), rng.uniform(0.1, 3.0)


def _sampled_best(rng, psi, delta, W, tau, c, n=20000) -> float:
    """The best value of random feasible points of the ball (uniform in the ball)."""
    k = psi.shape[0]
    Z = rng.standard_normal((n, k))
    Z *= delta * rng.uniform(0, 1, (n, 1)) ** (1 / k) / np.linalg.norm(Z, axis=1, keepdims=True)
    ok = np.einsum("ij,jk,ik->i", Z - c, W, Z - c) <= tau
    return float(np.max(np.einsum("ij,jk,ik->i", Z[ok], psi, Z[ok]))) if ok.any() else 0.0


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), k=st.integers(2, 5), shifted=st.booleans())
def test_solution_is_feasible_unbeaten_by_sampling_and_matches_the_sdp(seed, k, shifted):
    rng, psi, W, delta, tau = _random_problem(seed, k)
    c = 0.5 * rng.standard_normal(k) if shifted else np.zeros(k)
    sol = max_quadratic_two_ellipsoids(psi, delta, W, tau, c if shifted else None)
    upper = sdp_bound(psi, delta, W, tau, c)[0]
    if sol.status == "infeasible":
        assert np.isnan(upper)
        assert not sol.d.any()
        return
    assert sol.d @ sol.d <= delta**2
    assert (sol.d - c) @ W @ (sol.d - c) <= tau
    assert _sampled_best(rng, psi, delta, W, tau, c) <= sol.value * (1 + 1e-9) + 1e-12
    assert sol.value <= upper * (1 + 1e-6) + 1e-9  # the SDP bounds every feasible value
    assert sol.upper_bound >= upper * (1 - 1e-6) - 1e-9
    if sol.status != "sdp_relaxed":  # exact: attains the SDP's value
        assert sol.value == pytest.approx(upper, rel=1e-5, abs=1e-8)
    if not shifted:
        assert sol.status != "sdp_relaxed"  # Pataki: two homogeneous constraints, rank one


def test_one_constraint_cases_meet_their_closed_forms():
    _rng, psi, W, _, _ = _random_problem(1, 4)
    lam, V = np.linalg.eigh(psi)
    v1 = V[:, -1]
    delta = 0.7
    sol = max_quadratic_two_ellipsoids(psi, delta, W, 1.1 * delta**2 * float(v1 @ W @ v1))
    assert sol.status == "budget_binds"
    assert sol.binding == ("budget",)
    assert sol.value == pytest.approx(delta**2 * lam[-1], rel=1e-10)
    assert abs(sol.d @ v1) == pytest.approx(delta, rel=1e-9)
    mu, G = scipy.linalg.eigh(psi, W)
    tau = 0.5
    big = 10.0 * np.sqrt(tau) * np.linalg.norm(G[:, -1])
    sol = max_quadratic_two_ellipsoids(psi, big, W, tau)
    assert sol.status == "detector_binds"
    assert sol.binding == ("detector",)
    assert sol.value == pytest.approx(tau * mu[-1], rel=1e-9)


def test_both_constraints_bind_on_a_two_dimensional_example_solved_by_hand():
    # max 2x^2 + y^2 s.t. x^2 + y^2 <= 1, 4x^2 + y^2 <= 2: both bind at x^2 = 1/3, value 4/3
    sol = max_quadratic_two_ellipsoids(np.diag([2.0, 1.0]), 1.0, np.diag([4.0, 1.0]), 2.0)
    assert sol.status == "sdp_tight"
    assert sol.binding == ("budget", "detector")
    assert sol.value == pytest.approx(4.0 / 3.0, rel=1e-9)
    np.testing.assert_allclose(np.abs(sol.d), [np.sqrt(1 / 3), np.sqrt(2 / 3)], rtol=1e-6)
    assert sol.gap <= 1e-8


def test_an_infeasible_shifted_ellipsoid_returns_no_perturbation():
    sol = max_quadratic_two_ellipsoids(np.eye(2), 1.0, np.eye(2), 0.25, center=[3.0, 0.0])
    assert sol.status == "infeasible"
    assert not sol.d.any()
    assert sol.binding == ()


def _detector(relative: bool = False) -> ChiSquareDetector:
    if not relative:
        return ChiSquareDetector(T, covariance=SIGMA)
    rng = np.random.default_rng(0)
    realised = S12 * (1.0 + 0.1 * rng.uniform(size=(400, T)))
    return ChiSquareDetector(T, relative=True).fit(
        realised * (1 + 0.03 * rng.standard_normal(realised.shape)), realised
    )


@pytest.mark.parametrize("delta", [0.3, 2.0, 20.0])
def test_the_cost_increase_is_d_psi_d_and_the_statistic_stays_under_the_threshold(delta):
    det, ctrl = _detector(), LQRController(PAPER, T)
    res = StealthyCostAttack(ctrl, delta, det, 0.05).perturb(1.0, S12)
    d = res.forecast - S12
    psi = np.asarray(PAPER.lift(T).Psi)
    assert res.target_after - res.target_before == pytest.approx(float(d @ psi @ d), rel=1e-8)
    assert res.size <= delta * (1 + 1e-12)
    assert float(d @ np.linalg.solve(SIGMA, d)) <= det.threshold(0.05)
    assert res.status in ("budget_binds", "detector_binds", "sdp_tight")
    assert res.info["optimal"]


@pytest.mark.parametrize("relative", [False, True])
def test_with_the_realised_demand_known_the_tampered_statistic_never_alarms(relative):
    det, ctrl = _detector(relative), LQRController(PAPER, T)
    rng = np.random.default_rng(2)
    for _ in range(5):
        S = S12 * (1 + 0.05 * rng.uniform(size=T))
        F = S * (1 + 0.03 * rng.standard_normal(T))
        res = StealthyCostAttack(ctrl, 5.0, det, 0.05).perturb(1.0, F, evidence=S)
        if res.status != "infeasible":
            assert det.score_samples(res.forecast, S) <= det.threshold(0.05) * (1 + 1e-9)
            assert res.info["exact_form"]


def test_detection_rate_caps_the_modelled_detection_probability_and_the_cost():
    det, ctrl = _detector(), LQRController(PAPER, T)
    loose = StealthyCostAttack(ctrl, 20.0, det, 0.05).perturb(1.0, S12)
    tight = StealthyCostAttack(ctrl, 20.0, det, 0.05, detection_rate=0.2).perturb(1.0, S12)
    assert tight.info["detection_probability"] <= 0.2 + 1e-9
    assert tight.info["guaranteed_increase"] <= loose.info["guaranteed_increase"]


def test_runs_under_forecast_attack_in_an_episode_and_is_deterministic():
    det, ctrl = _detector(relative=True), LQRController(PAPER, T)

    def run() -> list[float]:
        env = BatteryStorageEnv(demand=np.tile(S12, 4), episode_length=8, forecast_horizon=T)
        env = ForecastAttack(env, StealthyCostAttack(ctrl, 2.0, det, 0.05, detection_rate=0.5))
        obs, info = env.reset(seed=0)
        sizes = [info["attack"].size]
        for _ in range(7):
            obs, _, _, _, info = env.step(ctrl.plan(obs["state"], obs["forecast"]).u[0])
            sizes.append(info["attack"].size)
        return sizes

    first = run()
    assert max(first) <= 2.0 * (1 + 1e-12)
    assert first == run()


def test_bad_input_raises_typed_errors_that_name_the_argument():
    det, ctrl = _detector(), LQRController(PAPER, T)
    with pytest.raises(ValueError, match=r"`delta` must be >= 0, got -1\.0"):
        StealthyCostAttack(ctrl, -1.0, det, 0.05)
    with pytest.raises(ValueError, match="`delta` must be finite, got nan"):
        StealthyCostAttack(ctrl, float("nan"), det, 0.05)
    with pytest.raises(NotFittedError, match="`detector` ChiSquareDetector"):
        StealthyCostAttack(ctrl, 1.0, ChiSquareDetector(T), 0.05)
    with pytest.raises(TypeError, match="`detector` must be a quadratic detector"):
        StealthyCostAttack(ctrl, 1.0, CusumDetector(T, covariance=SIGMA), 0.05)
    with pytest.raises(ValueError, match=r"`false_alarm_rate` must be in \(0, 1\), got 1.5"):
        StealthyCostAttack(ctrl, 1.0, det, 1.5)
    with pytest.raises(ValueError, match=r"`detection_rate` must be in \(0, 1\)"):
        StealthyCostAttack(ctrl, 1.0, det, 0.05, detection_rate=1.0)
    with pytest.raises(
        ValueError, match="`detector` must test windows of the controller's horizon 6"
    ):
        StealthyCostAttack(LQRController(PAPER, 6), 1.0, det, 0.05)
    with pytest.raises(TypeError, match="`controller` must be a Controller"):
        StealthyCostAttack(PAPER, 1.0, det, 0.05)
    with pytest.raises(ValueError, match="`forecast` must have 12 time steps"):
        StealthyCostAttack(ctrl, 1.0, det, 0.05).perturb(1.0, np.ones(5))
    with pytest.raises(ValueError, match="`W` must be positive definite"):
        max_quadratic_two_ellipsoids(np.eye(2), 1.0, np.diag([1.0, -1.0]), 1.0)
    with pytest.raises(ValueError, match="`tau` must be >= 0"):
        max_quadratic_two_ellipsoids(np.eye(2), 1.0, np.eye(2), -1.0)
    with pytest.raises(ValueError, match=r"`W` must have shape \(2, 2\) like `Psi`"):
        max_quadratic_two_ellipsoids(np.eye(2), 1.0, np.eye(3), 1.0)

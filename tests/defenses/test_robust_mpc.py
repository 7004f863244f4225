"""RobustMPCController: against the SDP, the S-lemma, attacks, finite differences, bad input."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import battery_adv_env.envs  # noqa: F401  (registers the env ids)
from battery_adv_env import InputDrivenSystem
from battery_adv_env.attacks import CostAttack, GradientAttack, RandomAttack
from battery_adv_env.control import MPCConstraints, MPCController
from battery_adv_env.defenses import RobustMPCController
from tests.strategies import systems

PAPER = InputDrivenSystem.paper()
T = 12
S12 = 17.0 + 6.0 * np.sin(np.arange(T) / 4.0)

CASES = {
    "free": {},
    "box": {"u_min": 0.0, "u_max": 19.0},
    "box+energy": {"u_min": 10.0, "u_max": 30.0, "energy_budget": 180.0},
    "free-sign energy": {"u_min": -5.0, "u_max": 30.0, "energy_budget": 150.0},
    "box+state": {"u_min": 0.0, "u_max": 30.0, "x_min": -1.0, "x_max": 3.0},
}


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / max(1.0, float(np.max(np.abs(b)))))


def _random_bounds(system: InputDrivenSystem, rng: np.random.Generator, horizon: int) -> dict:
    free = MPCController(system, horizon).plan(np.zeros(system.n), np.ones((horizon, system.p)))
    scale = max(1.0, float(np.max(np.abs(free.u))))
    lo, hi = -rng.uniform(0.2, 1.0) * scale, rng.uniform(0.2, 1.0) * scale
    kw = {"u_min": lo, "u_max": hi}
    if rng.uniform() < 0.5:
        kw["energy_budget"] = rng.uniform(0.3, 0.9) * float(np.abs(free.u).sum()) + 1e-3
    return kw


# -- agreement with the SDP -------------------------------------------------------------
@pytest.mark.parametrize("name", list(CASES))
@pytest.mark.parametrize("delta", [0.5, 3.0])
def test_fast_matches_sdp_reference(name: str, delta: float) -> None:
    kw = CASES[name]
    fast = RobustMPCController(PAPER, T, delta, constraints=MPCConstraints(**kw)).plan(1.0, S12)
    ref = RobustMPCController(
        PAPER, T, delta, method="reference", constraints=MPCConstraints(**kw)
    ).plan(1.0, S12)
    assert fast.status == ref.status
    assert _rel(fast.u, ref.u) <= 1e-6
    wc_f, wc_r = fast.info["worst_case_cost"], ref.info["worst_case_cost"]
    assert abs(wc_f - wc_r) <= 1e-7 * abs(wc_r)


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(systems(max_dim=2), st.floats(0.05, 2.0))
def test_fast_matches_sdp_on_random_systems(drawn, delta: float) -> None:
    system, rng = drawn
    horizon = 5
    kw = _random_bounds(system, rng, horizon)
    x0 = rng.normal(size=system.n)
    S = rng.normal(size=(horizon, system.p))
    fast = RobustMPCController(system, horizon, delta, constraints=MPCConstraints(**kw)).plan(x0, S)
    ref = RobustMPCController(
        system, horizon, delta, method="reference", constraints=MPCConstraints(**kw)
    ).plan(x0, S)
    assert fast.status == "optimal"
    assert ref.status in ("optimal", "inaccurate")
    wc_fast, wc_ref = fast.info["worst_case_cost"], ref.info["worst_case_cost"]
    # the fast plan is never worse than the SDP's, to the solvers' gap tolerance (1e-9, both
    # Clarabel) where the exact polish does not apply
    assert wc_fast <= wc_ref * (1 + (1e-9 if fast.info["polished"] else 1e-8))
    assert wc_fast >= wc_ref * (1 - 1e-8)
    # the SDP's own accuracy bounds the agreement in u on these random draws: where the
    # worst case is flat in some direction its u is off by up to ~3e-6 (measured over 150
    # draws) at equal objective, while the polished fast plan solves the KKT system exactly
    # (see the jacobian tests); on the paper's system the agreement is <= 1e-6 (tested above)
    assert _rel(fast.u, ref.u) <= 1e-4


# -- the S-lemma worst case is attained and never exceeded ---------------------------------
@pytest.mark.parametrize("name", list(CASES)[:4])
def test_worst_case_is_attained_and_an_upper_bound(name: str) -> None:
    ctrl = RobustMPCController(PAPER, T, 2.0, constraints=MPCConstraints(**CASES[name]))
    plan = ctrl.plan(1.0, S12)
    wc = plan.info["worst_case_cost"]
    d_star = plan.info["worst_case_demand"] - S12.reshape(-1, 1)
    assert np.linalg.norm(d_star) <= 2.0 * (1 + 1e-12)
    assert PAPER.cost(plan.u, plan.info["worst_case_demand"], 1.0) == pytest.approx(wc, rel=1e-10)
    rng = np.random.default_rng(0)
    for _ in range(200):
        d = rng.normal(size=(T, 1))
        d *= 2.0 * rng.uniform() ** (1 / T) / np.linalg.norm(d)
        assert PAPER.cost(plan.u, S12.reshape(-1, 1) + d, 1.0) <= wc * (1 + 1e-12)
    # projected gradient ascent on the true demand for this fixed plan stays below as well
    lifted = PAPER.lift(T)
    d = rng.normal(size=T)
    for _ in range(300):
        x = lifted.Phi @ np.ones(1) + lifted.M @ plan.u.ravel() + lifted.N @ (S12 + d)
        d = d + 1e-3 * 2.0 * lifted.N.T @ x
        d *= min(1.0, 2.0 / np.linalg.norm(d))
    assert PAPER.cost(plan.u, S12 + d, 1.0) <= wc * (1 + 1e-12)


@pytest.mark.parametrize("name", ["box", "box+energy"])
def test_realised_cost_under_attacks_stays_below_worst_case(name: str) -> None:
    delta = 2.0
    ctrl = RobustMPCController(PAPER, T, delta, constraints=MPCConstraints(**CASES[name]))
    attacks = [
        CostAttack(ctrl, delta),
        CostAttack(ctrl, delta, sign=-1),
        RandomAttack(delta, seed=3),
        GradientAttack(ctrl, "cost", delta, method="pgd", steps=15, restarts=2, seed=1),
        GradientAttack(ctrl, "cost", delta, method="adam", steps=15, seed=2),
    ]
    for attack in attacks:
        S_hat = attack.perturb(1.0, S12).forecast
        plan = ctrl.plan(1.0, S_hat)
        # the true demand S12 is within delta of the forecast the plan was made on
        realised = PAPER.cost(plan.u, S12, 1.0)
        assert realised <= plan.info["worst_case_cost"] * (1 + 1e-12), attack


def test_robust_lowers_the_worst_case_of_the_nominal_plan() -> None:
    kw = {"u_min": 0.0, "u_max": 30.0}
    robust = RobustMPCController(PAPER, T, 2.0, constraints=MPCConstraints(**kw)).plan(1.0, S12)
    nominal = MPCController(PAPER, T, constraints=MPCConstraints(**kw)).plan(1.0, S12)
    probe = RobustMPCController(PAPER, T, 2.0, constraints=MPCConstraints(**kw))
    # the worst case of the nominal plan, through the robust controller's own S-lemma evaluation
    wc_nominal = probe._make_plan(np.ones(1), S12.reshape(-1, 1), nominal.u, None, None, "x", {})
    assert robust.info["worst_case_cost"] < wc_nominal.info["worst_case_cost"]
    assert robust.objective >= nominal.objective - 1e-9


# -- special cases ------------------------------------------------------------------------------
@pytest.mark.parametrize("name", list(CASES))
def test_delta_zero_is_the_mpc(name: str) -> None:
    kw = CASES[name]
    robust = RobustMPCController(PAPER, T, 0.0, constraints=MPCConstraints(**kw))
    mpc = MPCController(PAPER, T, constraints=MPCConstraints(**kw))
    np.testing.assert_array_equal(robust.plan(1.0, S12).u, mpc.plan(1.0, S12).u)
    np.testing.assert_array_equal(robust.jacobian(1.0, S12), mpc.jacobian(1.0, S12))


def test_small_delta_approaches_the_mpc() -> None:
    kw = CASES["box+energy"]
    mpc = MPCController(PAPER, T, constraints=MPCConstraints(**kw)).plan(1.0, S12).u
    gaps = [
        _rel(
            RobustMPCController(PAPER, T, d, constraints=MPCConstraints(**kw)).plan(1.0, S12).u, mpc
        )
        for d in (1e-1, 1e-3)
    ]
    assert gaps[1] < gaps[0]
    assert gaps[1] < 1e-2


def test_state_bounds_are_robust() -> None:
    kw = CASES["box+state"]
    delta = 0.5
    ctrl = RobustMPCController(PAPER, T, delta, constraints=MPCConstraints(**kw))
    plan = ctrl.plan(1.0, S12)
    assert plan.status == "optimal"
    lifted = PAPER.lift(T)
    tight = delta * np.linalg.norm(lifted.N, axis=1)
    np.testing.assert_allclose(plan.info["tightening"].ravel(), tight)
    x_pred = plan.x[1:].ravel()
    assert np.all(x_pred <= 3.0 - tight + 1e-9)
    assert np.all(x_pred >= -1.0 + tight - 1e-9)
    rng = np.random.default_rng(1)
    for _ in range(100):
        d = rng.normal(size=T)
        d *= delta / np.linalg.norm(d)
        x = PAPER.rollout(1.0, plan.u, S12 + d)[1:]
        assert np.all(x <= 3.0 + 1e-9)
        assert np.all(x >= -1.0 - 1e-9)


def test_unreachable_tightened_bounds_are_infeasible() -> None:
    plan = RobustMPCController(
        PAPER, T, 3.0, constraints=MPCConstraints(**CASES["box+state"])
    ).plan(1.0, S12)
    assert plan.status == "infeasible"
    assert np.all(plan.u >= 0.0)
    assert np.all(plan.u <= 30.0)


def test_deterministic_and_inputs_untouched() -> None:
    ctrl = RobustMPCController(
        PAPER, T, 1.0, constraints=MPCConstraints(**CASES["free-sign energy"])
    )
    S = S12.copy()
    a, b = ctrl.plan(1.0, S), ctrl.plan(1.0, S)
    np.testing.assert_array_equal(a.u, b.u)
    np.testing.assert_array_equal(S, S12)


# -- jacobian ---------------------------------------------------------------------------------
def _finite_difference(ctrl, x0, S: np.ndarray, eps: float = 1e-5) -> np.ndarray:
    S = np.asarray(S, dtype=float).reshape(ctrl.horizon, -1)
    cols = []
    for j in range(S.size):
        e = np.zeros(S.size)
        e[j] = eps
        up = ctrl.plan(x0, S + e.reshape(S.shape)).u.ravel()
        down = ctrl.plan(x0, S - e.reshape(S.shape)).u.ravel()
        cols.append((up - down) / (2 * eps))
    return np.column_stack(cols)


@pytest.mark.parametrize(
    ("name", "delta"),
    [
        (name, delta)
        for name in CASES
        for delta in (0.5, 3.0)
        if (name, delta) != ("box+state", 3.0)
    ],
)
def test_jacobian_matches_finite_differences(name: str, delta: float) -> None:
    ctrl = RobustMPCController(PAPER, T, delta, constraints=MPCConstraints(**CASES[name]))
    plan, jac = ctrl.jacobian_with_plan(1.0, S12)
    assert plan.status == "optimal"
    assert plan.info["polished"]
    np.testing.assert_allclose(jac, _finite_difference(ctrl, 1.0, S12), atol=1e-6)


def test_jacobian_in_the_hard_case() -> None:
    # unconstrained, large radius: the optimum zeroes g's top-eigenvector component
    ctrl = RobustMPCController(PAPER, T, 3.0)
    plan, jac = ctrl.jacobian_with_plan(1.0, S12)
    h_max = np.linalg.eigvalsh(PAPER.lift(T).N.T @ PAPER.lift(T).N)[-1]
    assert plan.info["s_lemma_multiplier"] == pytest.approx(h_max, rel=1e-9)
    np.testing.assert_allclose(jac, _finite_difference(ctrl, 1.0, S12), atol=1e-6)


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(systems(max_dim=2), st.floats(0.1, 1.0))
def test_jacobian_on_random_systems(drawn, delta: float) -> None:
    system, rng = drawn
    horizon = 5
    kw = _random_bounds(system, rng, horizon)
    ctrl = RobustMPCController(system, horizon, delta, constraints=MPCConstraints(**kw))
    x0, S = rng.normal(size=system.n), rng.normal(size=(horizon, system.p))
    plan, jac = ctrl.jacobian_with_plan(x0, S)
    assert plan.status == "optimal"
    fd = _finite_difference(ctrl, x0, S, eps=1e-6)
    scale = max(1.0, float(np.max(np.abs(fd))))
    # skip the rare draws that sit on an active-set change (a kink: one-sided derivatives)
    fd_fwd = _finite_difference(ctrl, x0, S, eps=3e-7)
    if np.max(np.abs(fd - fd_fwd)) > 1e-4 * scale:
        return
    np.testing.assert_allclose(jac, fd, atol=1e-5 * scale)


def test_gradient_attack_runs_white_box() -> None:
    ctrl = RobustMPCController(PAPER, T, 1.0, constraints=MPCConstraints(**CASES["box"]))
    res = GradientAttack(ctrl, "max_u", 1.0, method="pgd", steps=5).perturb(1.0, S12)
    assert res.target_after >= res.target_before


# -- closed loop --------------------------------------------------------------------------------
def test_drives_the_arima_env() -> None:
    env = gymnasium.make("BatteryAdv/BatteryStorageARIMA-v0")
    obs, _ = env.reset(seed=0)
    horizon = min(12, obs["forecast"].shape[0])
    system = env.unwrapped.system
    ctrl = RobustMPCController(
        system, horizon, 1.0, constraints=MPCConstraints(u_min=1.0, u_max=5.0)
    )
    total, steps, done = 0.0, 0, False
    while not done:
        action = ctrl.act(obs)
        assert 1.0 - 1e-9 <= float(action[0]) <= 5.0 + 1e-9
        obs, reward, terminated, truncated, _ = env.step(action)
        total += float(reward)
        steps += 1
        done = terminated or truncated
    assert steps == 50
    assert np.isfinite(total)
    env.close()


# -- bad input ----------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"delta": -0.1}, ValueError, "`delta` must be >= 0, got -0.1"),
        ({"delta": float("nan")}, ValueError, "`delta` must be finite"),
        ({"delta": float("inf")}, ValueError, "`delta` must be finite"),
        ({"delta": "1"}, TypeError, "`delta` must be a real number"),
        ({"delta": 1.0, "norm": "linf"}, NotImplementedError, "`norm` 'linf'"),
        ({"delta": 1.0, "norm": "l1"}, NotImplementedError, "`norm` 'l1'"),
        ({"delta": 1.0, "norm": "l3"}, ValueError, "`norm` must be one of"),
        ({"delta": 1.0, "norm": 2}, TypeError, "`norm` must be a string"),
        ({"delta": 1.0, "method": "slow"}, ValueError, "`method` must be one of"),
        ({"delta": 1.0, "u_min": 2.0, "u_max": 1.0}, ValueError, "`u_min` must be <= `u_max`"),
        ({"delta": 1.0, "energy_budget": -1.0}, ValueError, "`energy_budget` must be >= 0"),
    ],
)
def test_bad_arguments(kwargs: dict, error: type, match: str) -> None:
    keys = ("u_min", "u_max", "x_min", "x_max", "energy_budget")
    bounds = {k: kwargs.pop(k) for k in list(kwargs) if k in keys}
    with pytest.raises(error, match=match.replace("(", r"\(")):
        RobustMPCController(PAPER, T, **kwargs, constraints=MPCConstraints(**bounds))


def test_bad_plan_inputs() -> None:
    ctrl = RobustMPCController(PAPER, T, 1.0)
    with pytest.raises(ValueError, match="forecast"):
        ctrl.plan(1.0, np.ones(T + 1))
    with pytest.raises(ValueError, match="forecast"):
        ctrl.plan(1.0, np.full(T, np.nan))
    with pytest.raises(ValueError, match="x0"):
        ctrl.jacobian([1.0, 2.0], S12)


def test_pickles_and_plans_the_same() -> None:
    import pickle

    ctrl = RobustMPCController(PAPER, T, 1.0, constraints=MPCConstraints(**CASES["box+energy"]))
    u = ctrl.plan(1.0, S12).u
    np.testing.assert_array_equal(pickle.loads(pickle.dumps(ctrl)).plan(1.0, S12).u, u)


def test_is_a_victim_of_evaluate() -> None:
    from battery_adv_env.evaluation import evaluate

    ctrl = RobustMPCController(PAPER, T, 1.0, constraints=MPCConstraints(u_min=0.0, u_max=30.0))
    df = evaluate(np.stack([S12, S12 + 1.0]), attacks=["cost"], deltas=[1.0], controller=ctrl)
    attacked = df[df["attack"] == "cost"].sort_values("series" if "series" in df else "cost")
    for _, row in attacked.iterrows():
        assert np.isfinite(row["cost"])
    # the attacked realised cost stays below the plan's guaranteed worst case
    S_hat = CostAttack(ctrl, 1.0).perturb(1.0, S12).forecast
    plan = ctrl.plan(1.0, S_hat)
    assert PAPER.cost(plan.u, S12, 1.0) <= plan.info["worst_case_cost"]

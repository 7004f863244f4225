"""The fast robust-MPC path (DAQP + secular equation): against the SOCP path and the SDP."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from battery_adv_env import InputDrivenSystem
from battery_adv_env.control import MPCConstraints, MPCController
from battery_adv_env.defenses import RobustMPCController
from battery_adv_env.defenses.robust._jacobian import polish
from tests.strategies import systems

PAPER = InputDrivenSystem.paper()
FAST = "daqp+secular"


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / max(1.0, float(np.max(np.abs(b)))))


def _three(system, horizon, delta, x0, S, **kw):
    plans = [
        RobustMPCController(
            system, horizon, delta, method=method, constraints=MPCConstraints(**kw)
        ).plan(x0, S)
        for method in ("fast", "socp", "reference")
    ]
    return plans


def _h_max(system, horizon) -> float:
    lifted = system.lift(horizon)
    return float(np.linalg.eigvalsh(lifted.N.T @ lifted.Qbar @ lifted.N)[-1])


def _paper_bounds(draw_kind: int, rng: np.random.Generator, S: np.ndarray) -> dict:
    """0: free, 1: box, 2: box + binding energy, 3: free-sign energy, 4: box + state bounds."""
    T = S.size
    if draw_kind == 0:
        return {}
    if draw_kind == 1:
        return {"u_min": 0.0, "u_max": float(rng.uniform(17.0, 24.0))}
    nominal = float(np.abs(MPCController(PAPER, T).plan(1.0, S).u).sum())
    if draw_kind == 2:
        return {"u_min": 10.0, "u_max": 30.0, "energy_budget": rng.uniform(0.8, 0.97) * nominal}
    if draw_kind == 3:
        return {"u_min": -5.0, "u_max": 30.0, "energy_budget": rng.uniform(0.8, 0.97) * nominal}
    return {"u_min": 0.0, "u_max": 30.0, "x_min": -2.0, "x_max": float(rng.uniform(2.5, 4.0))}


# -- the paper's system: the fast path decides, and agrees with both ------------------------
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 2**32 - 1), st.integers(0, 4), st.floats(0.2, 3.0), st.integers(6, 24))
def test_fast_agrees_with_socp_and_sdp_on_the_paper_system(
    seed: int, kind: int, delta: float, horizon: int
) -> None:
    rng = np.random.default_rng(seed)
    S = 17.0 + 5.0 * np.sin(2 * np.pi * np.arange(horizon) / 24 + rng.uniform(0, 6.3))
    S += rng.normal(scale=0.8, size=horizon)
    kw = _paper_bounds(kind, rng, S)
    fast, socp, ref = _three(PAPER, horizon, delta, 1.0, S, **kw)
    assert (fast.status == "infeasible") == (ref.status == "infeasible")
    if fast.status == "infeasible":
        return
    assert fast.status == "optimal"
    assert fast.info["solver"] == FAST
    assert fast.info["polished"]
    for other, rel in ((socp, 1e-9), (ref, 1e-6)):
        _assert_same_optimum(PAPER, horizon, fast, other, rel)


def _assert_same_optimum(system, horizon, fast, other, rel: float) -> None:
    """``fast`` (exact) and ``other`` agree to ``rel`` in u, or ``other`` is suboptimal by enough.

    The objective is ``2 lambda_min(K)``-strongly convex in u, so a feasible ``u`` whose worst
    case exceeds the optimum's by ``e`` lies within ``sqrt(e / lambda_min(K))`` of it: where the
    other solver is that inaccurate (near the hard case the SDP and the SOCP lose digits in
    u), the deviation must be entirely explained by its excess worst-case cost.
    """
    wc_f, wc_o = fast.info["worst_case_cost"], other.info["worst_case_cost"]
    # the exact optimum is never worse, up to the other solver's feasibility tolerance (1e-9)
    assert wc_f <= wc_o * (1 + 1e-9), other.info["solver"]
    if _rel(fast.u, other.u) <= rel:
        return
    mu = float(np.linalg.eigvalsh(system.lift(horizon).K)[0])
    dist2 = float(np.sum((fast.u - other.u) ** 2))
    assert dist2 <= (wc_o - wc_f) / mu * (1 + 1e-6), (dist2, wc_o - wc_f, other.info["solver"])


def test_fast_handles_the_hard_case() -> None:
    # unconstrained, large radius: the optimum sits at lam = h_max with ghat_top(u) = 0
    T, S = 12, 17.0 + 6.0 * np.sin(np.arange(12) / 4.0)
    fast, socp, ref = _three(PAPER, T, 3.0, 1.0, S)
    assert fast.info["solver"] == FAST
    assert fast.info["s_lemma_multiplier"] == pytest.approx(_h_max(PAPER, T), rel=1e-12)
    _assert_same_optimum(PAPER, T, fast, socp, 1e-9)
    _assert_same_optimum(PAPER, T, fast, ref, 1e-6)


@pytest.mark.parametrize("delta", [0.5, 2.0, 5.0])
def test_fast_hard_case_with_a_repeated_top_eigenvalue(delta: float) -> None:
    # A = 0, B = -I, C = I, Q = diag(2, 1): H = kron(I_T, Q), top eigenvalue 2 of
    # multiplicity T; a small demand lets the plan zero every top component of g
    system = InputDrivenSystem(
        np.zeros((2, 2)), -np.eye(2), np.eye(2), np.diag([2.0, 1.0]), np.eye(2)
    )
    T = 4
    S = 0.1 * np.random.default_rng(0).normal(size=(T, 2))
    fast, socp, ref = _three(system, T, delta, np.ones(2), S, u_min=-0.3, u_max=0.3)
    assert fast.info["solver"] == FAST
    assert fast.info["s_lemma_multiplier"] == pytest.approx(2.0, rel=1e-12)
    _assert_same_optimum(system, T, fast, socp, 1e-9)
    _assert_same_optimum(system, T, fast, ref, 1e-6)


@pytest.mark.parametrize("budget", [380.0, 400.0, 410.0])
def test_fast_with_binding_energy_and_state_bounds(budget: float) -> None:
    # x0 = 10 pushes the plan down onto the (tightened) lower state bound; the budget binds too
    T, S = 24, 17.0 + 6.0 * np.sin(np.arange(24) / 4.0)
    kw = {"u_min": 0.0, "u_max": 30.0, "x_min": 1.0, "energy_budget": budget}
    fast, socp, ref = _three(PAPER, T, 0.3, 10.0, S, **kw)
    assert fast.info["solver"] == FAST
    mult = fast.info["multipliers"]
    assert mult["energy"] > 0.0
    assert float(fast.u.sum()) == pytest.approx(budget, rel=1e-12)
    assert np.count_nonzero(mult["x_lower"]) >= 10
    x = fast.x[1:].ravel()
    assert np.all(x >= 1.0 + fast.info["tightening"].ravel() - 1e-9)
    _assert_same_optimum(PAPER, T, fast, socp, 1e-9)
    _assert_same_optimum(PAPER, T, fast, ref, 1e-6)


def test_fast_plan_is_a_fixed_point_of_the_polish() -> None:
    T, S = 24, 17.0 + 6.0 * np.sin(np.arange(24) / 4.0)
    ctrl = RobustMPCController(
        PAPER, T, 2.0, constraints=MPCConstraints(u_min=10.0, u_max=30.0, energy_budget=390.0)
    )
    x0 = np.ones(1)
    plan = ctrl.plan(x0, S)  # builds the solver
    free, k, gh0 = ctrl._lifted_terms(x0, S.reshape(-1, 1))
    sol = ctrl._fast.solve(k, gh0, free)
    assert _rel(sol.u, plan.u.ravel()) <= 1e-12
    assert sol.status == "optimal"
    u, lam, ok = polish(sol.act, sol.u, sol.lam)
    assert ok
    assert _rel(u, sol.u) <= 1e-12
    assert lam == pytest.approx(sol.lam, rel=1e-12)


# -- random systems: agreement with the SOCP path and the SDP -------------------------------
def _random_kw(system, rng: np.random.Generator, horizon: int) -> dict:
    free = MPCController(system, horizon).plan(np.zeros(system.n), np.ones((horizon, system.p)))
    scale = max(1.0, float(np.max(np.abs(free.u))))
    kw = {"u_min": -rng.uniform(0.2, 1.0) * scale, "u_max": rng.uniform(0.2, 1.0) * scale}
    if rng.uniform() < 0.5:
        kw["energy_budget"] = rng.uniform(0.3, 0.9) * float(np.abs(free.u).sum()) + 1e-3
    if rng.uniform() < 0.4:
        x = free.x[1:]
        kw["x_max"] = float(np.max(x)) * 0.8 + 1.0
        kw["x_min"] = float(np.min(x)) * 0.8 - 1.0
    return kw


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(systems(max_dim=2), st.floats(0.05, 2.0))
def test_fast_agrees_with_socp_and_sdp_on_random_systems(drawn, delta: float) -> None:
    system, rng = drawn
    horizon = 5
    kw = _random_kw(system, rng, horizon)
    x0, S = rng.normal(size=system.n), rng.normal(size=(horizon, system.p))
    fast, socp, ref = _three(system, horizon, delta, x0, S, **kw)
    assert fast.status == socp.status
    if fast.status == "infeasible":
        return
    assert fast.status == "optimal"
    assert fast.info["solver"] == FAST
    assert ref.status in ("optimal", "inaccurate")
    _assert_same_optimum(system, horizon, fast, socp, 1e-9)
    _assert_same_optimum(system, horizon, fast, ref, 1e-6)

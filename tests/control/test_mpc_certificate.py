"""An "optimal" MPC plan is certified feasible: LP feasibility oracles on state-bounded problems.

The oracles are linear programs on the lifted constraints ``x = Phi u + f``
(``Phi`` the input-to-state map over the horizon, ``f`` the free response),
solved by HiGHS (scipy), independent of both MPC solvers.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog

from battery_adv_env import InputDrivenSystem
from battery_adv_env.control import MPCConstraints, MPCController

T = 21


def lifted(system: InputDrivenSystem, x0, S):
    """``(Phi, f)`` with ``vec(x_1 .. x_T) = Phi vec(u) + f``."""
    n, m, H = system.n, system.m, S.shape[0]
    Phi = np.zeros((H * n, H * m))
    powers = [np.eye(n)]
    for _ in range(H):
        powers.append(system.A @ powers[-1])
    for t in range(1, H + 1):
        for k in range(t):
            Phi[(t - 1) * n : t * n, k * m : (k + 1) * m] = powers[t - 1 - k] @ system.B
    x, f = np.asarray(x0, dtype=float), []
    for t in range(H):
        x = system.A @ x + system.C @ S[t]
        f.append(x)
    return Phi, np.concatenate(f)


def upper_rows(Phi, f, x_max):
    """The rows ``Phi_i u <= x_max_i - f_i`` of the finite upper state bounds."""
    hi = np.broadcast_to(x_max, (f.size // np.size(x_max), np.size(x_max))).reshape(-1)
    keep = np.isfinite(hi)
    return Phi[keep], hi[keep] - f[keep]


def margin(system, x0, S, u_lo, u_hi, x_max) -> float:
    """``max s`` with ``x_t + s <= x_max`` for some ``u`` in the box (s capped at 1)."""
    Phi, f = lifted(system, x0, S)
    G, b = upper_rows(Phi, f, x_max)
    k = Phi.shape[1]
    c = np.zeros(k + 1)
    c[-1] = -1.0
    A_ub = np.hstack([G, np.ones((G.shape[0], 1))])
    res = linprog(c, A_ub=A_ub, b_ub=b, bounds=[(u_lo, u_hi)] * k + [(None, 1.0)], method="highs")
    assert res.status == 0, res.message
    return -float(res.fun)


def unboxed_margin(system, x0, S, x_max) -> float:
    """The margin of `margin` over all inputs.

    The LP's value ``v(U)`` in the box ``[-U, U]`` is concave (an LP's value in
    its right-hand side) and nondecreasing in ``U``; equal at ``U = 1e6`` and
    ``1e9``, it is constant beyond, so it is the supremum over all inputs.
    """
    v6, v9 = (margin(system, x0, S, -U, U, x_max) for U in (1e6, 1e9))
    assert v9 == pytest.approx(v6, abs=1e-7)
    return v6


def random_instance(seed: int):
    """A random stable-or-not 2-state, 1-input, 2-demand system, forecast and x_max (no box)."""
    rng = np.random.default_rng(seed)
    n, m, p = 2, 1, 2
    A = rng.normal(size=(n, n))
    A *= rng.uniform(0.3, 1.1) / max(abs(np.linalg.eigvals(A)))
    B, C = rng.normal(size=(n, m)), rng.normal(size=(n, p))
    G, H = rng.normal(size=(n, n)), rng.normal(size=(m, m))
    system = InputDrivenSystem(A, B, C, G @ G.T + 0.1 * np.eye(n), H @ H.T + 0.1 * np.eye(m))
    x0, S = rng.normal(size=n), rng.normal(size=(T, p))
    rng.uniform(0.2, 2.0)  # the input bound of the search, unused here (no box)
    return system, x0, S, rng.uniform(0.1, 3.0, size=n)


@pytest.mark.parametrize("method", ["fast", "reference"])
def test_optimal_is_never_returned_on_an_lp_infeasible_problem(method):
    """Seed 101: the fast solver called a plan of inputs ~4e16 "optimal" (float rollout feasible).

    The LP's margin over all inputs is -0.81 (attained inside the box [-1e6, 1e6]):
    no input sequence meets the bounds.
    """
    system, x0, S, x_max = random_instance(101)
    lp = unboxed_margin(system, x0, S, x_max)
    assert lp < -0.5
    plan = MPCController(system, T, method=method, constraints=MPCConstraints(x_max=x_max)).plan(
        x0, S
    )
    assert plan.status == "infeasible"
    x = system.rollout(x0, plan.u, S)
    assert plan.info["violation"] == pytest.approx(np.maximum(x[1:] - x_max, 0).sum(), rel=1e-9)
    assert plan.info["violation"] >= -lp - 1e-9


@pytest.mark.parametrize("method", ["fast", "reference"])
def test_both_solvers_infeasible_verdict_is_right_by_the_unboxed_lp(method):
    """Seed 4: both solvers say "infeasible" (violation 1.03) though an LP gave a positive margin.

    That LP left the inputs unbounded and HiGHS returned a point with inputs
    ~4e37 breaking its own rows by 3.7e19; the margin over all inputs is -1.01
    (attained inside the box [-1e6, 1e6]): the solvers are right.
    """
    system, x0, S, x_max = random_instance(4)
    lp = unboxed_margin(system, x0, S, x_max)
    assert lp == pytest.approx(-1.0116, abs=1e-3)
    plan = MPCController(system, T, method=method, constraints=MPCConstraints(x_max=x_max)).plan(
        x0, S
    )
    assert plan.status == "infeasible"
    assert plan.info["violation"] >= -lp - 1e-9


@pytest.mark.parametrize("method", ["fast", "reference"])
def test_problem_feasible_only_for_huge_inputs_is_not_called_infeasible(method):
    """Seed 392: feasible only with inputs of millions (LP margin -0.36 at 1e3, -0.23 at 1e6).

    The fast solver returned "optimal" with a violation of 0.037 and the
    reference "infeasible" with a least-violation plan of violation 0. Neither
    claim holds: the plan is "inaccurate" (no certified optimum) and meets the bounds.
    """
    system, x0, S, x_max = random_instance(392)
    plan = MPCController(system, T, method=method, constraints=MPCConstraints(x_max=x_max)).plan(
        x0, S
    )
    assert plan.status == "inaccurate"
    x = system.rollout(x0, plan.u, S)
    assert np.all(x[1:] <= x_max + 1e-6)
    assert plan.info["violation"] <= 1e-6


@pytest.mark.parametrize("method", ["fast", "reference"])
def test_lp_feasible_problem_both_solvers_called_infeasible_is_not_infeasible(method):
    """Seed 1208 (found by the property test): the LP is right, both solvers were wrong.

    Open-loop unstable (|eig| 1.08), no input box: the LP's margin is -0.047
    with |u| <= 1e4 but +1 (its cap) with |u| <= 1e6, and its plan, rolled out,
    stays 1.0 below every bound. Clarabel's least-violation phase 1 stopped
    at a violation of 1.46, so both solvers said "infeasible"; HiGHS's LP
    phase 1 (`lp_least_violation`) now gives a plan within the bounds.
    """
    system, x0, S, x_max = random_instance(1208)
    assert margin(system, x0, S, -1e6, 1e6, x_max) == pytest.approx(1.0)
    plan = MPCController(system, T, method=method, constraints=MPCConstraints(x_max=x_max)).plan(
        x0, S
    )
    assert plan.status == "inaccurate"
    assert plan.info["solver"] == "least-violation (highs)"
    x = system.rollout(x0, plan.u, S)
    assert np.all(x[1:] <= x_max + 1e-6)


def certified_feasible(plan, system, x0, S, x_max, u_lo, u_hi) -> None:
    x = system.rollout(x0, plan.u, S)
    scale = max(1.0, float(np.abs(x_max).max()))
    assert np.all(x[1:] <= x_max + 1e-7 * scale)
    assert np.all(plan.u >= u_lo - 1e-9)
    assert np.all(plan.u <= u_hi + 1e-9)


def drawn_instance(seed: int, n: int, m: int, p: int):
    """A random system of the given sizes (open-loop spectral radius 0.3 .. 1.1), x0 and S."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, n))
    A *= rng.uniform(0.3, 1.1) / max(abs(np.linalg.eigvals(A)))
    B, C = rng.normal(size=(n, m)), rng.normal(size=(n, p))
    G, H = rng.normal(size=(n, n)), rng.normal(size=(m, m))
    system = InputDrivenSystem(A, B, C, G @ G.T + 0.1 * np.eye(n), H @ H.T + 0.1 * np.eye(m))
    return system, rng


@settings(max_examples=60, deadline=None)
@given(
    st.integers(0, 2**32 - 1),
    st.sampled_from([(2, 1, 2), (1, 1, 1), (2, 2, 1)]),
    st.one_of(st.none(), st.floats(0.2, 2.0)),
    st.floats(0.05, 3.0),
    st.floats(0.2, 3.0),
)
@example(101, (2, 1, 2), None, 1.0, 1.0)  # "optimal" with inputs ~4e16 before the certificate
@example(392, (2, 1, 2), None, 1.0, 1.0)  # "optimal", violation 0.037, before the certificate
@example(1208, (2, 1, 2), None, 1.0, 1.0)  # "infeasible" on an LP-feasible problem
def test_status_agrees_with_the_lp_feasibility_oracle(seed, dims, ub, xm, spread):
    """Random state-bounded problems (T = 21), with or without an input box.

    "optimal" => LP-feasible and within the bounds; the LP's strict margin of
    either sign fixes whether the status is "infeasible". Without a box the
    margin is the supremum over all inputs (see `unboxed_margin`) when it is
    reached by inputs below 1e6; otherwise only the first implication is tested.
    The examples are the issue's kind of instance (`random_instance` with ``xm
    = spread = 1`` draws the same system, x0 and forecast).
    """
    system, rng = drawn_instance(seed, *dims)
    x0 = rng.normal(size=system.n)
    S = spread * rng.normal(size=(T, system.p))
    rng.uniform(0.2, 2.0)
    x_max = xm * rng.uniform(0.1, 3.0, size=system.n)
    box = {} if ub is None else {"u_min": -ub, "u_max": ub}
    ctrl = MPCController(system, T, constraints=MPCConstraints(x_max=x_max, **box))
    plan = ctrl.plan(x0, S)
    batch = ctrl.plan_batch(x0[None], S[None])
    if ub is None:
        v6, v9 = (margin(system, x0, S, -U, U, x_max) for U in (1e6, 1e9))
        lp, exact = v6, abs(v9 - v6) <= 1e-7
    else:
        lp, exact = margin(system, x0, S, -ub, ub, x_max), True
    lo, hi = (-np.inf, np.inf) if ub is None else (-ub, ub)
    tol = 1e-6 * max(1.0, float(np.abs(x_max).max()))
    for got in (plan, batch[0]):
        if got.status == "optimal":
            assert lp >= -tol or not exact
            certified_feasible(got, system, x0, S, x_max, lo, hi)
        if exact and lp > tol:
            assert got.status != "infeasible"
        if exact and lp < -tol:
            assert got.status == "infeasible"
            assert got.info["violation"] > 0.0
    assert batch.status[0] == plan.status

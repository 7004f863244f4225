"""Benchmarks of the MPC solver and its jacobian against cvxpy + Clarabel / diffcp.

Every row times ONE call (median over ``repeats`` with `time.perf_counter`, in
milliseconds), ours and the reference side by side in one process, on the
paper's scalar system (``A = C = Q = R = 1``, ``B = -1``) with ``T = 120`` and a
PJM-like demand forecast (daily and weekly cycles plus noise, ``S ~ 10 .. 25``),
``x0 = 1``. A warm-up call outside the timed region makes the first factorisations
(and cvxpy's compilation).
"""

from __future__ import annotations

import functools
import warnings

import cvxpy as cp
import numpy as np

from battery_adv_env.bench.timing import median_ms
from battery_adv_env.control import MPCConstraints
from battery_adv_env.control.mpc.controller import MPCController
from battery_adv_env.system import InputDrivenSystem

__all__ = ["bench_jacobian", "bench_mpc", "pjm_like_forecast"]

HORIZON = 120


def pjm_like_forecast(T: int = HORIZON, seed: int = 0) -> np.ndarray:
    """Return a synthetic PJM-like hourly demand forecast, shape ``(T,)``, values ~10..25.

    Example:
        >>> S = pjm_like_forecast(48, seed=1)
        >>> S.shape, bool(8.0 < S.min() and S.max() < 27.0)
        ((48,), True)
    """
    rng = np.random.default_rng(seed)
    t = np.arange(T)
    daily = 5.0 * np.sin(2 * np.pi * t / 24 + rng.uniform(0, 2 * np.pi))
    weekly = 2.0 * np.sin(2 * np.pi * t / 168)
    return 17.0 + daily + weekly + rng.normal(scale=0.8, size=T)


def _cases() -> list[tuple[str, dict]]:
    S = pjm_like_forecast()
    free_l1 = float(np.abs(MPCController(InputDrivenSystem.paper(), HORIZON).plan(1.0, S).u).sum())
    return [
        ("box+energy", {"u_min": 10.0, "u_max": 30.0, "energy_budget": 0.93 * free_l1}),
        ("box binds", {"u_min": 14.0, "u_max": 20.0}),
        ("box+state", {"u_min": 0.0, "u_max": 30.0, "x_min": -3.0, "x_max": 3.0}),
    ]


def bench_mpc(repeats: int = 200) -> list[dict]:
    """Time one `MPCController.plan` call against cvxpy + Clarabel.

    Rows for each constraint set: the naive reference (build and solve the cvxpy
    problem on every call) and the DPP reference (problem compiled once,
    parameters updated, i.e. ``method="reference"``). ``max_abs_diff`` is the
    largest difference between the two plans.

    Args:
        repeats: timed calls per measurement (the naive reference uses a fifth).

    Returns:
        A list of dicts with keys "name", "ours_ms", "reference_ms", "reference",
        "ratio" (reference / ours) and "max_abs_diff".

    Example:
        >>> rows = bench_mpc(repeats=2)
        >>> sorted(rows[0])
        ['max_abs_diff', 'name', 'ours_ms', 'ratio', 'reference', 'reference_ms']
    """
    from battery_adv_env.control.reference import solve_naive

    system, S = InputDrivenSystem.paper(), pjm_like_forecast()
    x0 = np.ones(1)
    rows = []
    for label, kw in _cases():
        fast = MPCController(system, HORIZON, constraints=MPCConstraints(**kw))
        ref = MPCController(system, HORIZON, method="reference", constraints=MPCConstraints(**kw))
        u_fast = fast.plan(1.0, S).u  # warm-up: the first factorisation
        u_ref = ref.plan(1.0, S).u
        ours = median_ms(functools.partial(fast.plan, 1.0, S), repeats, warmup=0)
        dpp = median_ms(functools.partial(ref.plan, 1.0, S), max(1, repeats // 2), warmup=0)
        naive = median_ms(
            functools.partial(solve_naive, system, ref.bounds, x0, S.reshape(-1, 1)),
            max(1, repeats // 5),
            warmup=0,
        )
        diff = float(np.max(np.abs(u_fast - u_ref)))
        name = f"MPC plan T={HORIZON} ({label})"
        rows.append(_row(name, ours, naive, "naive cvxpy+Clarabel (built every call)", diff))
        rows.append(_row(name, ours, dpp, "cvxpy+Clarabel DPP (built once)", diff))
    return rows


def _row(name: str, ours: float, ref: float, what: str, diff: float) -> dict:
    return {
        "name": name,
        "ours_ms": ours,
        "reference_ms": ref,
        "reference": what,
        "ratio": ref / ours,
        "max_abs_diff": diff,
    }


def _cvxpy_grad_problem(kw: dict) -> tuple[cp.Problem, cp.Variable, cp.Parameter]:
    T = HORIZON
    x, u, S = cp.Variable(T + 1), cp.Variable(T), cp.Parameter(T)
    cons = [x[0] == 1.0, x[1:] == x[:-1] - u + S, u >= kw["u_min"], u <= kw["u_max"]]
    if "energy_budget" in kw:
        cons.append(cp.sum(cp.abs(u)) <= kw["energy_budget"])
    return cp.Problem(cp.Minimize(cp.sum_squares(x) + cp.sum_squares(u)), cons), u, S


def bench_jacobian(repeats: int = 50) -> list[dict]:
    """Time `MPCController.jacobian_with_plan` against cvxpy's ``backward()``.

    Ours returns the plan and the full ``(T, T)`` jacobian from one solve. The
    reference is ``problem.solve(requires_grad=True)`` (SCS, the only solver
    cvxpy differentiates through, via diffcp) followed by ONE ``backward()``,
    i.e. a single vector-jacobian product (the full jacobian would take ``T``
    of them); its time is reported per one VJP, so the ratio understates ours.
    ``max_abs_diff`` compares that VJP with ``v' J`` from ours; it is large
    because SCS at its default accuracy is far from this problem's solution
    (``J ~ 1e5``); the tests compare with diffcp on well-scaled instances at tight
    tolerance.

    Args:
        repeats: timed calls for ours (the reference, ~5 s a call, uses 1/25 of them).

    Returns:
        Rows with keys "name", "ours_ms", "reference_ms", "reference", "ratio"
        and "max_abs_diff".
    """
    system, S = InputDrivenSystem.paper(), pjm_like_forecast()
    rows = []
    for label, kw in _cases()[:2]:
        fast = MPCController(system, HORIZON, constraints=MPCConstraints(**kw))
        _, jac = fast.jacobian_with_plan(1.0, S)  # warm-up
        ours = median_ms(functools.partial(fast.jacobian_with_plan, 1.0, S), repeats, warmup=0)
        prob, u, Sp = _cvxpy_grad_problem(kw)
        Sp.value = S
        v = np.random.default_rng(0).normal(size=HORIZON)

        def vjp(prob=prob, u=u, Sp=Sp, v=v) -> np.ndarray:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                prob.solve(requires_grad=True)
            for var in prob.variables():
                var.gradient = np.zeros(var.shape)
            u.gradient = v
            prob.backward()
            return np.asarray(Sp.gradient, dtype=float)

        diff = float(np.max(np.abs(vjp() - v @ jac)))
        ref = median_ms(vjp, max(1, repeats // 25), warmup=0)
        rows.append(
            _row(
                f"MPC jacobian T={HORIZON} ({label}), full J + plan",
                ours,
                ref,
                "cvxpy solve(requires_grad)+backward(), one VJP (diffcp/SCS)",
                diff,
            )
        )
    return rows

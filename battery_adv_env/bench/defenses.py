"""Benchmarks of the defenses: the robust MPC against its SDP reference, and `certify`.

Every row times ONE call, as the median of ``repeats`` interleaved calls (ours,
then the reference, in turn, so load changes hit both alike), in milliseconds,
with `time.perf_counter`, on the paper's scalar system (``A = C = Q = R = 1``,
``B = -1``), a PJM-like forecast and ``x0 = 1``. Each controller plans once
outside the timed region (compiles the cvxpy problem, warms caches).
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable

import numpy as np

from battery_adv_env.attacks import CostAttack, GradientAttack
from battery_adv_env.bench.mpc import pjm_like_forecast
from battery_adv_env.control import MPCConstraints
from battery_adv_env.control.lqr import LQRController
from battery_adv_env.control.mpc.controller import MPCController
from battery_adv_env.defenses import RobustMPCController, certify
from battery_adv_env.system import InputDrivenSystem

__all__ = [
    "bench_certify",
    "bench_robust_mpc",
]

DELTA = 2.0


def _interleaved(
    ours: Callable[[], object], ref: Callable[[], object], repeats: int, ref_every: int
):
    """Return the median ms of ``ours`` (``repeats`` calls) and ``ref`` (every ``ref_every``-th)."""
    t_ours, t_ref = [], []
    for i in range(repeats):
        start = time.perf_counter()
        ours()
        t_ours.append(time.perf_counter() - start)
        if i % ref_every == 0:
            start = time.perf_counter()
            ref()
            t_ref.append(time.perf_counter() - start)
    return 1e3 * float(np.median(t_ours)), 1e3 * float(np.median(t_ref))


def _row(name: str, ours: float, what: str, ref: float, **extra) -> dict:
    return {"name": name, "ours_ms": ours, "reference": what, "reference_ms": ref, **extra}


def _robust_kw(T: int) -> dict:
    """The bench's bounds: box [10, 30] and an energy budget of 1900 per 120 steps (binding)."""
    return {"u_min": 10.0, "u_max": 30.0, "energy_budget": 1900.0 * T / 120}


def _cycling(ctrl, forecasts: list[np.ndarray]) -> Callable[[], object]:
    """Return a callable planning on the next of ``forecasts`` each call (a hot loop)."""
    state = {"i": 0}

    def call():
        S = forecasts[state["i"] % len(forecasts)]
        state["i"] += 1
        return ctrl.plan(1.0, S)

    return call


def _max_rel_diff(a, b, forecasts: list[np.ndarray]) -> float:
    worst = 0.0
    for S in forecasts:
        u_a, u_b = a.plan(1.0, S).u, b.plan(1.0, S).u
        worst = max(worst, float(np.max(np.abs(u_a - u_b)) / max(1.0, float(np.max(np.abs(u_b))))))
    return worst


def bench_robust_mpc(repeats: int = 50) -> list[dict]:
    """Time `RobustMPCController.plan` (fast: DAQP + secular equation) against the references.

    Paper system, box ``[10, 30]`` plus a binding energy budget, ``delta = 2``, a hot
    loop over 8 distinct PJM-like forecasts. T = 24 and T = 50 against
    ``method="reference"`` (cvxpy + Clarabel SDP, PSD cone of size ``T + 1``, DPP:
    compiled once); T = 120 and T = 240 against ``method="socp"`` (the previous fast
    path: Clarabel's direct API on the SOCP form + polish; the SDP takes minutes there).
    Every row also times the SOCP path ("socp_ms"). ``max_rel_diff`` is the largest
    ``max |u_fast - u_ref| / max(1, max |u_ref|)`` over the forecasts (the first
    ``repeats // 5`` of them, at least one), against the row's reference.

    Args:
        repeats: timed calls of ours (the reference runs on every 10th of them, the SOCP
            at T = 240 on every 25th).

    Returns:
        Dicts with "name", "ours_ms", "reference", "reference_ms", "max_rel_diff",
        "socp_ms".

    Example:
        >>> rows = bench_robust_mpc(repeats=1)
        >>> sorted(rows[0])
        ['max_rel_diff', 'name', 'ours_ms', 'reference', 'reference_ms', 'socp_ms']
    """
    system, rows = InputDrivenSystem.paper(), []
    for T in (24, 50, 120, 240):
        kw = _robust_kw(T)
        forecasts = [pjm_like_forecast(T, seed=s) for s in range(8)]
        fast = RobustMPCController(system, T, DELTA, constraints=MPCConstraints(**kw))
        socp = RobustMPCController(
            system, T, DELTA, method="socp", constraints=MPCConstraints(**kw)
        )
        if T <= 50:
            ref = RobustMPCController(
                system, T, DELTA, method="reference", constraints=MPCConstraints(**kw)
            )
            what = "cvxpy+Clarabel SDP (S-lemma LMI), DPP"
        else:
            ref, what = socp, "SOCP path (Clarabel direct API + polish)"
        diff = _max_rel_diff(fast, ref, forecasts[: max(1, min(len(forecasts), repeats // 5))])
        every = 25 if T > 120 else 10
        ours, ref_ms = _interleaved(_cycling(fast, forecasts), _cycling(ref, forecasts),
                                    repeats, every)  # fmt: skip
        socp_ms = ref_ms
        if ref is not socp:
            socp.plan(1.0, forecasts[0])  # builds the SOCP outside the timed region
            socp_ms = _interleaved(
                _cycling(socp, forecasts), lambda: None, max(repeats // 5, 1), 1
            )[0]
        name = f"robust MPC plan T={T} (box+energy, delta={DELTA})"
        rows.append(_row(name, ours, what, ref_ms, max_rel_diff=diff, socp_ms=socp_ms))
    return rows


def _best_cost_attack(ctrl, S: np.ndarray, delta: float) -> tuple[float, Callable[[], object]]:
    system = ctrl.system
    base = system.cost(ctrl.plan(1.0, S).u, S, 1.0)
    pgd = GradientAttack(ctrl, "cost", delta, method="pgd", steps=20, restarts=2, seed=0)
    attacks = [pgd, CostAttack(ctrl, delta), CostAttack(ctrl, delta, sign=-1)]
    best = max(system.cost(ctrl.plan(1.0, a.perturb(1.0, S).forecast).u, S, 1.0) for a in attacks)
    return best - base, lambda: pgd.perturb(1.0, S)


def bench_certify(repeats: int = 50) -> list[dict]:
    """Time `certify` (no search) against the PGD attack search it bounds; report tightness.

    For the LQR, the box/energy MPC (T = 120) and the robust MPC (T = 50), the
    reference is one PGD cost attack (20 steps, 2 restarts). ``tightness`` is
    the best realised cost increase found by PGD and the cost attack (both
    signs) divided by the certificate's ``cost`` (1 = the certificate is attained).

    Args:
        repeats: timed calls of ours (PGD runs on every 10th).

    Returns:
        Dicts with "name", "ours_ms", "reference", "reference_ms", "tightness".

    Example:
        >>> rows = bench_certify(repeats=1)
        >>> all(0.0 <= r["tightness"] <= 1.0 + 1e-9 for r in rows)
        True
    """
    system, rows = InputDrivenSystem.paper(), []
    S120, S50 = pjm_like_forecast(120), pjm_like_forecast(50)
    cases = [
        ("LQR T=120", LQRController(system, 120), S120),
        (
            "MPC T=120 (box+energy)",
            MPCController(
                system,
                120,
                constraints=MPCConstraints(u_min=10.0, u_max=30.0, energy_budget=1900.0),
            ),
            S120,
        ),
        (
            "robust MPC T=50 (box, radius 2)",
            RobustMPCController(system, 50, 2.0, constraints=MPCConstraints(u_min=0.0, u_max=30.0)),
            S50,
        ),
    ]
    for label, ctrl, S in cases:
        cert = certify(ctrl, 1.0, S, 1.0)
        best, search = _best_cost_attack(ctrl, S, 1.0)
        ours, ref = _interleaved(functools.partial(certify, ctrl, 1.0, S, 1.0), search, repeats, 10)
        rows.append(
            _row(
                f"certify {label}, l2 delta=1 ({cert.method})",
                ours,
                "PGD cost attack, 20 steps x 3 starts",
                ref,
                tightness=best / cert.cost if cert.cost > 0 else 1.0,
            )
        )
    return rows

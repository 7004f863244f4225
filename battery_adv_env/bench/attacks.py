"""Benchmarks of the attacks, each next to a reference run on the same problem in the same process.

- `bench_cost_attack`: `CostAttack.perturb` at ``T = 120`` (the eigenvector is
  cached per horizon) against the naive computation per call (``eigh`` of
  ``Psi`` and two LQR solves with ``numpy.linalg.solve``).
- `bench_gradient_attack`: the one-step `GradientAttack` (target ``max_u``) on
  the box-constrained MPC (``u`` in ``[10, 30]``) of a PJM-like series
  ``15 + 3 sin(2 pi t / 24)`` at ``T = 120`` against cvxpy's differentiation of
  the same DPP problem (``solve(requires_grad=True)`` then ``backward()``
  for the gradient of ``max_u``). Ours includes the attack step and the plan
  on the tampered forecast; the reference only the gradient.
- `bench_closed_loop_gradient`: one exact episode gradient of `ClosedLoopAttack`
  (``T = H = 120``) against the clean episode alone.
- `bench_closed_loop_goal` (opt-in, minutes): `closed_loop_goal`, the realised
  cost increase of the re-planning MPC under the white-box closed-loop attack,
  the online attack and the transferred ones, at every budget of the paper's
  protocol; `goal_verdict` says where the goal holds.
"""

from __future__ import annotations

from typing import Any, cast

import numpy as np

from battery_adv_env._validation import check_positive_int
from battery_adv_env.bench.timing import median_ms
from battery_adv_env.system import InputDrivenSystem

__all__ = [
    "bench_closed_loop_goal",
    "bench_closed_loop_gradient",
    "bench_cost_attack",
    "bench_gradient_attack",
]

_T = 120


def _pjm_like(T: int) -> np.ndarray:
    return 15.0 + 3.0 * np.sin(2.0 * np.pi * np.arange(T) / 24.0)


def bench_cost_attack(repeats: int = 200) -> list[dict[str, Any]]:
    """Time `CostAttack.perturb` (l2, paper system, ``T = 120``) against the naive numpy route."""
    from battery_adv_env.attacks import CostAttack

    system = InputDrivenSystem.paper()
    S = _pjm_like(_T)
    attack = CostAttack(system, delta=2.0)
    lifted = system.lift(_T)
    K, L = np.asarray(lifted.K), np.asarray(lifted.L)

    def naive() -> float:
        psi = L.T @ np.linalg.solve(K, L)
        _, vecs = np.linalg.eigh(psi)
        S_hat = S + 2.0 * vecs[:, -1]
        u_hat = -np.linalg.solve(K, lifted.k(np.ones(1), S_hat))
        u = -np.linalg.solve(K, lifted.k(np.ones(1), S))
        return system.cost(u_hat, S, 1.0) - system.cost(u, S, 1.0)

    ours = median_ms(lambda: attack.perturb(1.0, S), repeats)
    ref = median_ms(naive, max(5, repeats // 10))
    return [
        {
            "name": f"CostAttack.perturb (l2, T={_T})",
            "ours_ms": ours,
            "reference": "numpy: eigh(Psi) + 2 LQR solves per call",
            "reference_ms": ref,
        }
    ]


def bench_gradient_attack(repeats: int = 100) -> list[dict[str, Any]]:
    """Time a one-step `GradientAttack` (max_u, box MPC, ``T = 120``) against cvxpy backward()."""
    import cvxpy as cp

    from battery_adv_env.attacks import GradientAttack
    from battery_adv_env.control import MPCConstraints, MPCController

    system = InputDrivenSystem.paper()
    S = _pjm_like(_T)
    ctrl = MPCController(system, _T, constraints=MPCConstraints(u_min=10.0, u_max=30.0))
    attack = GradientAttack(ctrl, "max_u", delta=2.0)

    u = cp.Variable(_T)
    x = cp.Variable(_T + 1)
    x0 = cp.Parameter()
    s = cp.Parameter(_T)
    cons = [x[0] == x0, x[1:] == x[:-1] - u + s, u >= 10.0, u <= 30.0]
    prob = cp.Problem(cp.Minimize(cp.sum_squares(x) + cp.sum_squares(u)), cons)
    x0.value, s.value = 1.0, S

    def reference() -> np.ndarray:
        prob.solve(requires_grad=True)
        seed = np.zeros(_T)
        seed[int(np.argmax(cast(np.ndarray, u.value)))] = 1.0  # solved: it has a value
        # cvxpy sets ``gradient = None`` untyped in __init__: mypy infers the type None
        x.gradient = np.zeros(_T + 1)  # type: ignore[assignment]
        u.gradient = seed  # type: ignore[assignment]
        prob.backward()
        return np.asarray(s.gradient, dtype=float)

    ours = median_ms(lambda: attack.perturb(1.0, S), repeats)
    ref = median_ms(reference, max(5, repeats // 10))
    diff = float(np.max(np.abs(attack.perturb(1.0, S).info["gradient"].ravel() - reference())))
    return [
        {
            "name": f"GradientAttack fgsm max_u (box MPC, T={_T})",
            "ours_ms": ours,
            "reference": "cvxpy solve(requires_grad=True) + backward()",
            "reference_ms": ref,
            "gradient_max_abs_diff": diff,
        }
    ]


def bench_closed_loop_gradient(repeats: int = 5) -> list[dict[str, Any]]:
    """Time one exact episode gradient of `ClosedLoopAttack` (box MPC, ``T = H = 120``).

    Ours: the closed loop with every re-plan's first-action jacobians plus the
    adjoint pass (`battery_adv_env.attacks.episode.rollout`); the reference: the env's
    clean episode alone (`run_episode`, no gradient), so the ratio is the
    gradient's overhead over simulating the episode.
    """
    from battery_adv_env.attacks.episode.rollout import (
        episode_gradient,
        episode_target,
        episode_windows,
        rollout,
    )
    from battery_adv_env.control import MPCConstraints, MPCController
    from battery_adv_env.evaluation.receding_horizon import run_episode

    system = InputDrivenSystem.paper()
    S = _pjm_like(2 * _T).reshape(-1, 1)
    ctrl = MPCController(system, _T, constraints=MPCConstraints(u_min=10.0, u_max=30.0))
    windows = episode_windows(S, _T, _T)
    target = episode_target("cost", ctrl)
    lo, hi, zero = np.array([10.0]), np.array([30.0]), np.zeros_like(windows)

    def ours() -> Any:
        return episode_gradient(target, system, rollout(ctrl, windows, S, np.ones(1), zero, lo, hi))

    def reference() -> Any:
        return run_episode(S, ctrl, episode_length=_T, u_min=10.0, u_max=30.0)

    return [
        {
            "name": f"closed-loop episode gradient (box MPC, T=H={_T})",
            "ours_ms": median_ms(ours, repeats, warmup=1),
            "reference": "run_episode: the clean episode alone, no gradient",
            "reference_ms": median_ms(reference, repeats, warmup=1),
        }
    ]


def bench_closed_loop_goal(repeats: int = 1) -> list[dict[str, Any]]:
    """The goal of the closed-loop attacks, measured (`closed_loop_goal`; about 10 minutes).

    One row per (dataset, delta): "ours_ms" the white-box attack's seconds per
    episode (in ms), "reference_ms" the best transferred attack's, and the
    increases in the notes.
    """
    from battery_adv_env.studies.robustness.closed_loop_goal import closed_loop_goal, goal_verdict

    check_positive_int(repeats, "repeats")
    table = closed_loop_goal()
    verdict = goal_verdict(table)
    rows = []
    for rec in verdict.to_dict("records"):
        part = table[(table["dataset"] == rec["dataset"]) & (table["delta"] == rec["delta"])]
        secs = part.set_index("attack")["seconds_per_episode"]
        rows.append(
            {
                "name": f"closed-loop goal, {rec['dataset']} delta={rec['delta']:g}",
                "ours_ms": 1e3 * float(secs["white-box closed loop"]),
                "reference": rec["best_transferred"],
                "reference_ms": 1e3 * float(secs[rec["best_transferred"]]),
                "goal": (
                    f"cost +{rec['white_box_pct']:.2f}% white-box, +{rec['online_pct']:.2f}% "
                    f"online, +{rec['best_transferred_pct']:.2f}% best transferred"
                ),
            }
        )
    return rows

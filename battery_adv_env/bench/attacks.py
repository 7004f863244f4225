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

import time
from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd

from battery_adv_env._validation import check_positive_int
from battery_adv_env.bench.timing import median_ms
from battery_adv_env.system import InputDrivenSystem

__all__ = [
    "GOAL_ATTACKS",
    "bench_closed_loop_goal",
    "bench_closed_loop_gradient",
    "bench_cost_attack",
    "bench_gradient_attack",
    "closed_loop_goal",
    "goal_verdict",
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
    from battery_adv_env.control import MPCController

    system = InputDrivenSystem.paper()
    S = _pjm_like(_T)
    ctrl = MPCController(system, _T, u_min=10.0, u_max=30.0)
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
        seed[int(np.argmax(u.value))] = 1.0
        x.gradient = np.zeros(_T + 1)
        u.gradient = seed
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
    adjoint pass (`battery_adv_env.attacks.episode`); the reference: the env's
    clean episode alone (`run_episode`, no gradient), so the ratio is the
    gradient's overhead over simulating the episode.
    """
    from battery_adv_env.attacks.episode import (
        episode_gradient,
        episode_target,
        episode_windows,
        rollout,
    )
    from battery_adv_env.control import MPCController
    from battery_adv_env.evaluation.closed_loop import run_episode

    system = InputDrivenSystem.paper()
    S = _pjm_like(2 * _T).reshape(-1, 1)
    ctrl = MPCController(system, _T, u_min=10.0, u_max=30.0)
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


#: The attacks of `closed_loop_goal`: (row label, registry name, gradient method).
GOAL_ATTACKS: tuple[tuple[str, str, str], ...] = (
    ("white-box closed loop", "closed_loop_cost", "fgsm"),
    ("online", "online_cost", "fgsm"),
    ("transferred CostAttack", "cost", "fgsm"),
    ("transferred GradientAttack cost (fgsm)", "cost_grad", "fgsm"),
    ("transferred GradientAttack max_u (fgsm)", "max_u", "fgsm"),
    ("transferred GradientAttack cost (adam)", "cost_grad", "adam"),
    ("transferred GradientAttack max_u (adam)", "max_u", "adam"),
    ("transferred RandomAttack", "random", "fgsm"),
)


def closed_loop_goal(
    datasets: Sequence[str] = ("pjm", "arima"),
    *,
    closed_loop_steps: int = 10,
    transfer_steps: int = 10,
    restarts: int = 0,
    learned_model: str | None = None,
    attacks: Sequence[str] | None = None,
    data_path: Any = None,
    n_jobs: int | None = 1,
) -> pd.DataFrame:
    """Measure the closed-loop attacks against the re-planning MPC on the paper's protocol.

    For each dataset (the paper's 10 PJM windows or 10 ARIMA series, its box and
    budgets; the MPC re-plans on windows of the series' length) every attack of
    `GOAL_ATTACKS` runs through `closed_loop_evaluate` (the env's numbers: the
    white-box attack is replayed through `ForecastAttack`), one call per attack.

    Args:
        datasets: "pjm" and/or "arima".
        closed_loop_steps: ascent steps of the white-box attack per start.
        transfer_steps: Adam steps of the transferred "(adam)" gradient attacks.
        restarts: random restarts of the white-box attack.
        learned_model: a trained sequential adversary (`agents`: the "learned"
            attack's model file) to add as the row "learned sequential", or None.
        attacks: the row labels of `GOAL_ATTACKS` to run (None: all of them).
        data_path: the PJM data (see `load_pjm`).
        n_jobs: joblib workers.

    Returns:
        One row per (dataset, delta, attack): "clean_cost" (mean ``J`` of the
        clean episodes), "increase_pct" (mean over the series of
        ``100 (J / J_clean - 1)``), "increase" (mean ``J - J_clean``),
        "wins" (series where it beats the best transferred attack by more
        than 1e-9 relative) and "seconds_per_episode" (wall time of the
        attack's run over its episodes, clean episode included).
    """
    from battery_adv_env.evaluation.closed_loop import closed_loop_evaluate
    from battery_adv_env.evaluation.protocol import paper_protocol, paper_series

    chosen = list(GOAL_ATTACKS)
    if attacks is not None:
        attacks = [attacks] if isinstance(attacks, str) else list(attacks)
        labels = [label for label, _, _ in GOAL_ATTACKS]
        unknown = [a for a in attacks if a not in labels]
        if unknown:
            raise ValueError(f"`attacks` must be labels of GOAL_ATTACKS {labels}, got {unknown}")
        chosen = [row for row in GOAL_ATTACKS if row[0] in attacks]
    if learned_model is not None:
        chosen.append(("learned sequential", "learned", "fgsm"))
    rows = []
    for name in datasets:
        spec = paper_protocol().datasets[name]
        series = paper_series(name, data_path=data_path)
        per_attack = {}
        for label, attack, method in chosen:
            start = time.perf_counter()
            frame = closed_loop_evaluate(
                series, attacks=[attack], deltas=spec.deltas, controller="mpc",
                controller_options={"u_min": spec.u_min, "u_max": spec.u_max}, method=method,
                steps=transfer_steps if method != "fgsm" else 1, dataset=name, n_jobs=n_jobs,
                attack_options={"closed_loop_steps": closed_loop_steps,
                                "closed_loop_restarts": restarts, "learned_model": learned_model},
            )  # fmt: skip
            seconds = (time.perf_counter() - start) / (len(series) * len(spec.deltas))
            clean = frame[frame["attack"] == "original"].set_index("series")["cost"]
            hit = frame[frame["attack"] == attack]
            per_attack[label] = (hit.set_index(["delta", "series"])["cost"], clean, seconds)
        rows += _goal_rows(name, per_attack)
    return pd.DataFrame(rows)


def _goal_rows(dataset: str, per_attack: dict[str, tuple]) -> list[dict[str, Any]]:
    transferred = [k for k in per_attack if k.startswith("transferred")]
    rows = []
    for delta in sorted({d for costs, _, _ in per_attack.values() for d in costs.index.levels[0]}):
        best = -np.inf
        if transferred:
            best = np.max([per_attack[k][0].loc[delta].to_numpy() for k in transferred], axis=0)
        for label, (costs, clean, seconds) in per_attack.items():
            J = costs.loc[delta].sort_index()
            J0 = clean.loc[J.index].to_numpy()
            rows.append(
                {
                    "dataset": dataset,
                    "delta": float(delta),
                    "attack": label,
                    "clean_cost": float(J0.mean()),
                    "increase_pct": float(np.mean(100.0 * (J.to_numpy() / J0 - 1.0))),
                    "increase": float(np.mean(J.to_numpy() - J0)),
                    "wins": int(np.sum(J.to_numpy() > best * (1 + 1e-9))),
                    "n": int(J.shape[0]),
                    "seconds_per_episode": seconds,
                }
            )
    return rows


def goal_verdict(table: pd.DataFrame) -> pd.DataFrame:
    """Return, per (dataset, delta), whether the goal holds on the mean cost increase.

    Columns: "white_box_pct", "online_pct", "best_transferred" (its label) and
    "best_transferred_pct", "learned_pct" (NaN without that row), and the
    booleans "white_box_beats_transferred", "white_box_beats_learned" (True
    without that row), "online_beats_transferred".
    """
    out = []
    for (dataset, delta), part in table.groupby(["dataset", "delta"], sort=False):
        pct = part.set_index("attack")["increase_pct"]
        transferred = pct[[k for k in pct.index if k.startswith("transferred")]]
        learned = float(pct.get("learned sequential", np.nan))
        white, online = float(pct["white-box closed loop"]), float(pct["online"])
        out.append(
            {
                "dataset": dataset,
                "delta": delta,
                "white_box_pct": white,
                "online_pct": online,
                "best_transferred": str(transferred.idxmax()),
                "best_transferred_pct": float(transferred.max()),
                "learned_pct": learned,
                "white_box_beats_transferred": bool(white > transferred.max()),
                "white_box_beats_learned": bool(np.isnan(learned) or white > learned),
                "online_beats_transferred": bool(online > transferred.max()),
            }
        )
    return pd.DataFrame(out)


def bench_closed_loop_goal(repeats: int = 1) -> list[dict[str, Any]]:
    """The goal of the closed-loop attacks, measured (`closed_loop_goal`; about 10 minutes).

    One row per (dataset, delta): "ours_ms" the white-box attack's seconds per
    episode (in ms), "reference_ms" the best transferred attack's, and the
    increases in the notes.
    """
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

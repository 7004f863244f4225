"""The closed-loop attacks' goal: the white-box attack against every transferred one.

`closed_loop_goal` runs, on the paper's protocol, every attack of `GOAL_ATTACKS`
through `closed_loop_evaluate` against the re-planning MPC (the white-box
closed-loop attack, the online attack, the one-shot attacks transferred to the
closed loop and, optionally, a trained sequential adversary); `goal_verdict`
says, per dataset and budget, where the white-box attack beats the others.
``battery-adv bench --only bench_closed_loop_goal`` times it.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd

from battery_adv_env.evaluation.settings import AttackSettings, RunSettings

__all__ = ["GOAL_ATTACKS", "closed_loop_goal", "goal_verdict"]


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
    from battery_adv_env.evaluation.closed_loop_evaluate import closed_loop_evaluate
    from battery_adv_env.studies.paper.protocol import paper_protocol, paper_series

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
            settings = AttackSettings(
                method=method,
                steps=transfer_steps if method != "fgsm" else 1,
                options={"closed_loop_steps": closed_loop_steps,
                         "closed_loop_restarts": restarts, "learned_model": learned_model},
            )  # fmt: skip
            frame = closed_loop_evaluate(
                series, attacks=[attack], deltas=spec.deltas, controller="mpc",
                controller_options={"u_min": spec.u_min, "u_max": spec.u_max}, dataset=name,
                attack_settings=settings, run_settings=RunSettings(n_jobs=n_jobs),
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

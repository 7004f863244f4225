"""Benchmarks of the experiment layer: the paper's protocol end to end and a 1,000-window sweep.

Rows follow `battery_adv_env.bench`: ``{"name", "ours_ms", "reference",
"reference_ms"}`` (medians over ``repeats`` timed runs after a warm-up run that
starts the joblib workers). The goal of each
row is in its name.
"""

from __future__ import annotations

import tempfile
from typing import Any

from battery_adv_env.bench.timing import median_ms
from battery_adv_env.system import InputDrivenSystem

__all__ = ["bench_reproduce", "bench_sweep"]


def _row(
    name: str, ours_ms: float, reference: str | None = None, reference_ms: float | None = None
):
    return {
        "name": name,
        "ours_ms": ours_ms,
        "reference": reference or "-",
        "reference_ms": reference_ms,
    }


def bench_reproduce(repeats: int = 3) -> list[dict[str, Any]]:
    """Time the paper's Sec. IV protocol end to end (ARIMA and PJM, both figures' experiments).

    Rows: the evaluation with its statistics (goal <= 5 s, in one process);
    the same plus the figures and report files; and the batched LQR cost
    attack against the row-by-row Attack API on 1,000 PJM windows.

    Args:
        repeats: timed runs per row (medians).

    Returns:
        The benchmark rows.
    """
    from battery_adv_env.evaluation.evaluate import evaluate
    from battery_adv_env.evaluation.registry import ATTACKS, AttackSpec
    from battery_adv_env.studies.paper.experiment import reproduce, run_experiment

    rows = [
        _row(
            "reproduce: paper protocol, 2 datasets x (LQR + MPC), with stats (goal <= 5 s)",
            median_ms(lambda: run_experiment(keep_arrays=False), repeats, warmup=1),
        )
    ]
    with tempfile.TemporaryDirectory() as tmp:
        rows.append(
            _row(
                "reproduce: the same + figures, CSV, Markdown, JSON (no goal)",
                median_ms(lambda: reproduce(tmp, figures=True), max(1, repeats // 3), warmup=1),
            )
        )
    from battery_adv_env.control import LQRController
    from battery_adv_env.studies.paper.protocol import pjm_sliding_windows

    class _RowByRowLQR(LQRController):
        """The same LQR, planned through `plan` row by row (subclasses are not batched)."""

    windows = pjm_sliding_windows("AEP", hours=120, stride=8, start="2015-01-01", limit=1000)
    spec = ATTACKS["cost"]
    per_row = AttackSpec("cost", spec.factory, spec.label, spec.target, spec.method, batch=None)
    slow_ctrl = _RowByRowLQR(InputDrivenSystem.paper(), 120)
    deltas = (2.0, 7.0, 20.0)

    def batched() -> None:
        evaluate(windows, attacks=["cost"], deltas=deltas)

    rows.append(
        _row(
            f"LQR cost attack, {len(windows)} PJM windows x 3 deltas: batched closed form",
            median_ms(batched, repeats, warmup=1),
            "row by row: CostAttack.perturb + LQRController.plan per window",
            median_ms(
                lambda: evaluate(windows, attacks=[per_row], deltas=deltas, controller=slow_ctrl),
                max(1, repeats // 3),
                warmup=1,
            ),
        )
    )
    return rows


def bench_sweep(repeats: int = 1) -> list[dict[str, Any]]:
    """Time 1,000 PJM windows x 4 attacks x 3 deltas on 2 cores (goal <= 60 s).

    The windows are AEP 2015, one every 8 hours (the first 1,000); the attacks
    are the paper's: cost (LQR, closed form) and max u, ||u||_1 (box MPC, one
    gradient step), plus Random against both controllers; deltas 2, 7, 20.

    Args:
        repeats: timed runs (median).

    Returns:
        The benchmark rows.
    """
    from battery_adv_env.evaluation.evaluate import evaluate
    from battery_adv_env.evaluation.settings import RunSettings
    from battery_adv_env.studies.paper.protocol import pjm_sliding_windows

    windows = pjm_sliding_windows("AEP", hours=120, stride=8, start="2015-01-01", limit=1000)
    deltas = (2.0, 7.0, 20.0)
    mpc = {"u_min": 10.0, "u_max": 30.0}

    def sweep(data: Any, chunk_size: int | None = None) -> None:
        kw: dict[str, Any] = {
            "deltas": deltas,
            "run_settings": RunSettings(n_jobs=2, chunk_size=chunk_size),
        }
        evaluate(data, attacks=["cost", "random"], controller="lqr", **kw)
        constraint = ["max_u", "l1_u", "random"]
        evaluate(data, attacks=constraint, controller="mpc", controller_options=mpc, **kw)

    sweep(windows.subset(slice(0, 8)), chunk_size=1)  # start both workers, load the kernels
    ours = median_ms(lambda: sweep(windows), repeats, warmup=0)
    return [
        _row(
            f"sweep: {len(windows)} PJM windows x 4 attacks (LQR: cost, random; "
            "MPC: max_u, l1_u, random) x 3 deltas, n_jobs=2 (goal <= 60 s)",
            ours,
        )
    ]

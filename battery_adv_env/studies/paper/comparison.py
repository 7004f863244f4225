"""Our average increases against the paper's: `comparison_table` and its Markdown tables.

Percent increases are ``100 (ratio - 1)`` with ``ratio`` the ratio of the means
across the series (the paper's convention). These names are also importable
from `battery_adv_env.studies.paper.report`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from battery_adv_env.studies.markdown import (
    DATASET_LABEL,
    fmt_num,
    fmt_p,
    fmt_paper,
    fmt_pct,
)
from battery_adv_env.studies.paper.protocol import PAPER_RESULTS
from battery_adv_env.studies.paper.results import ExperimentResults, open_loop_rows

__all__ = ["compact_markdown", "comparison_markdown", "comparison_table"]

_METRIC_LABEL = {"cost": "cost J", "max_u": "max u", "l1_u": "‖u‖₁"}


def _pct(ratio: float) -> float:
    return 100.0 * (ratio - 1.0)


def comparison_table(results: ExperimentResults) -> pd.DataFrame:
    """Return our average increases next to the paper's, one row per reported number.

    Rows: for each dataset, the LQR's cost under Cost Adv and Random, and the
    MPC's max u under the max-u attack, ||u||_1 under the ||u||_1 attack and
    both under Random, at each delta (open loop).

    Args:
        results: the experiment.

    Returns:
        A DataFrame with the columns dataset, controller, attack, metric, delta,
        ours_pct (the ratio of means as a percent increase), ours_lo_pct and
        ours_hi_pct (its bootstrap interval), paper_pct, diff_pp (ours minus
        paper, percentage points),
        mean_ratio_pct, ci_lo_pct, ci_hi_pct (the mean of per-series ratios and
        its interval, as percents), p_value, bound (``delta^2 lambda1``) and
        bound_pct (``100 bound / mean original cost``), NaN where not applicable.

    Example:
        >>> from battery_adv_env.studies import reproduce
        >>> table = comparison_table(reproduce(None, datasets=["arima"], figures=False))
        >>> row = table[(table["attack"] == "cost") & (table["delta"] == 3.0)].iloc[0]
        >>> round(row["ours_pct"]), float(row["paper_pct"]), round(row["bound_pct"])
        (742, 740.0, 742)
    """
    summary = open_loop_rows(results.summary)
    rows: list[dict[str, Any]] = []
    wanted = [
        ("lqr", "cost", "cost"),
        ("lqr", "random", "cost"),
        ("mpc", "max_u", "max_u"),
        ("mpc", "random", "max_u"),
        ("mpc", "l1_u", "l1_u"),
        ("mpc", "random", "l1_u"),
    ]
    for dataset in dict.fromkeys(summary["dataset"]):
        paper = PAPER_RESULTS.get(dataset, {})
        lam1 = results.lambda1.get(dataset, float("nan"))
        part = summary[summary["dataset"] == dataset]
        for controller, attack, metric in wanted:
            sel = part[(part["controller"] == controller) & (part["attack"] == attack)]
            for rec in sel.to_dict("records"):
                delta = float(rec["delta"])
                ours = _pct(rec[f"{metric}_ratio"])
                published = paper.get((attack, metric), {}).get(delta)
                bound = (
                    delta**2 * lam1 if metric == "cost" and controller == "lqr" else float("nan")
                )
                base = rec["cost_mean"] / rec["cost_ratio"] if rec["cost_ratio"] else float("nan")
                rows.append(
                    {
                        "dataset": dataset,
                        "controller": controller,
                        "attack": attack,
                        "metric": metric,
                        "delta": delta,
                        "ours_pct": ours,
                        "ours_lo_pct": _pct(rec[f"{metric}_ratio_lo"]),
                        "ours_hi_pct": _pct(rec[f"{metric}_ratio_hi"]),
                        "paper_pct": float("nan") if published is None else float(published),
                        "diff_pp": float("nan") if published is None else ours - published,
                        "mean_ratio_pct": _pct(rec[f"{metric}_mean_ratio"]),
                        "ci_lo_pct": _pct(rec[f"{metric}_mean_ratio_lo"]),
                        "ci_hi_pct": _pct(rec[f"{metric}_mean_ratio_hi"]),
                        "p_value": rec["p_value"] if attack == metric else float("nan"),
                        "bound": bound,
                        "bound_pct": 100.0 * bound / base if np.isfinite(bound) else float("nan"),
                    }
                )
    return pd.DataFrame(rows)


def comparison_markdown(table: pd.DataFrame) -> list[str]:
    """Return the lines of the Markdown table of `comparison_table` (ours next to the paper's).

    Args:
        table: the frame `comparison_table` returns.

    Returns:
        The table's lines, header first.
    """
    lines = [
        "| dataset | controller | attack | metric | δ | ours (%) [95% CI] | paper (%) "
        "| ours − paper (pp) "
        "| mean of per-series ratios (%) [95% CI] | p (vs Random) | bound δ²λ₁ | bound (%) |",
        "|---|---|---|---|---:|---:|---:|---:|---|---:|---:|---:|",
    ]
    for r in table.to_dict("records"):
        lo, hi = fmt_pct(r["ci_lo_pct"]), fmt_pct(r["ci_hi_pct"])
        ci = f"{fmt_pct(r['mean_ratio_pct'])} [{lo}, {hi}]"
        lines.append(
            f"| {DATASET_LABEL.get(r['dataset'], r['dataset'])} | {r['controller'].upper()} "
            f"| {r['attack']} | {_METRIC_LABEL[r['metric']]} | {r['delta']:g} "
            f"| {fmt_pct(r['ours_pct'])} [{fmt_pct(r['ours_lo_pct'])}, "
            f"{fmt_pct(r['ours_hi_pct'])}] | {fmt_paper(r['paper_pct'])} "
            f"| {fmt_pct(r['diff_pp'])} "
            f"| {ci} | {fmt_p(r['p_value'])} | {fmt_num(r['bound'])} "
            f"| {fmt_pct(r['bound_pct'])} |"
        )
    return lines


def compact_markdown(table: pd.DataFrame) -> list[str]:
    """Return the lines of the compact table: one row per dataset and delta, ours / the paper's.

    Each row holds each attack's increase on its target next to the paper's,
    Random's, the bound and the p-value of `comparison_table`'s rows.
    """
    lines = [
        "| dataset | δ | J: Cost Adv, ours / paper (%) | J: Random (%) | bound δ²λ₁ (%) | p "
        "| max u: max-u attack, ours / paper (%) | max u: Random (%) "
        "| ‖u‖₁: ‖u‖₁ attack, ours / paper (%) | ‖u‖₁: Random (%) |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]

    def cell(part: pd.DataFrame, controller: str, attack: str, metric: str, delta: float) -> dict:
        sel = part[
            (part["controller"] == controller)
            & (part["attack"] == attack)
            & (part["metric"] == metric)
            & (part["delta"] == delta)
        ]
        return sel.iloc[0].to_dict() if len(sel) else {}

    def pair(rec: dict) -> str:
        if not rec:
            return "-"
        return f"{fmt_pct(rec['ours_pct'])} / {fmt_paper(rec['paper_pct'])}"

    for dataset in dict.fromkeys(table["dataset"]):
        part = table[table["dataset"] == dataset]
        for delta in sorted(set(part["delta"])):
            cost = cell(part, "lqr", "cost", "cost", delta)
            rand = cell(part, "lqr", "random", "cost", delta)
            maxu = cell(part, "mpc", "max_u", "max_u", delta)
            rmax = cell(part, "mpc", "random", "max_u", delta)
            l1u = cell(part, "mpc", "l1_u", "l1_u", delta)
            rl1 = cell(part, "mpc", "random", "l1_u", delta)
            lines.append(
                f"| {DATASET_LABEL.get(dataset, dataset)} | {delta:g} | {pair(cost)} "
                f"| {fmt_pct(rand.get('ours_pct'))} | {fmt_pct(cost.get('bound_pct'))} "
                f"| {fmt_p(cost.get('p_value'))} | {pair(maxu)} "
                f"| {fmt_pct(rmax.get('ours_pct'))} "
                f"| {pair(l1u)} | {fmt_pct(rl1.get('ours_pct'))} |"
            )
    return lines

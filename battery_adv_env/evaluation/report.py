"""Reports of an experiment: the tidy CSV, a Markdown report, the JSON summary, the README section.

`ExperimentResults` and the JSON summary (`summary_json`, `validate_summary`)
live in `battery_adv_env.evaluation.results` and are importable from here too.

Percent increases are ``100 (ratio - 1)`` with ``ratio`` the ratio of the means
across the series (the paper's convention); the mean of the per-series ratios
and its bootstrap interval are printed next to it. Next to every cost row of
the LQR stands the Theorem-1 bound ``delta^2 lambda1`` (the exact increase of
the cost attack, the most any perturbation of that size can add), in absolute
terms and as a percent of the mean original cost.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from battery_adv_env.evaluation.protocol import PAPER_P_VALUE_BELOW, PAPER_RESULTS
from battery_adv_env.evaluation.results import (
    JSON_ATTACKS,
    ExperimentResults,
    open_loop_rows,
    summary_json,
    validate_summary,
)

__all__ = [
    "JSON_ATTACKS",
    "ExperimentResults",
    "comparison_markdown",
    "comparison_table",
    "render_markdown",
    "render_readme_section",
    "summary_json",
    "validate_summary",
    "write_report",
]

_METRIC_LABEL = {"cost": "cost J", "max_u": "max u", "l1_u": "‖u‖₁"}
_DATASET_LABEL = {"arima": "ARIMA", "pjm": "PJM"}


def _pct(ratio: float) -> float:
    return 100.0 * (ratio - 1.0)


def _fmt_pct(value: float | None) -> str:
    if value is None or not np.isfinite(value):
        return "-"
    mag = abs(value)
    if mag >= 100:
        return f"{value:,.0f}"
    if mag >= 10:
        return f"{value:.1f}"
    return f"{value:.2f}"


def _fmt_paper(value: float) -> str:
    return "-" if not np.isfinite(value) else f"{value:g}"


def _fmt_num(value: float | None) -> str:
    if value is None or not np.isfinite(value):
        return "-"
    mag = abs(value)
    if mag >= 1000:
        return f"{value:,.0f}"
    if mag >= 1:
        return f"{value:.2f}"
    return f"{value:.3g}"


def _fmt_p(value: float | None) -> str:
    if value is None or not np.isfinite(value):
        return "-"
    return f"{value:.2g}"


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
        >>> from battery_adv_env.evaluation import reproduce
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
        lo, hi = _fmt_pct(r["ci_lo_pct"]), _fmt_pct(r["ci_hi_pct"])
        ci = f"{_fmt_pct(r['mean_ratio_pct'])} [{lo}, {hi}]"
        lines.append(
            f"| {_DATASET_LABEL.get(r['dataset'], r['dataset'])} | {r['controller'].upper()} "
            f"| {r['attack']} | {_METRIC_LABEL[r['metric']]} | {r['delta']:g} "
            f"| {_fmt_pct(r['ours_pct'])} [{_fmt_pct(r['ours_lo_pct'])}, "
            f"{_fmt_pct(r['ours_hi_pct'])}] | {_fmt_paper(r['paper_pct'])} "
            f"| {_fmt_pct(r['diff_pp'])} "
            f"| {ci} | {_fmt_p(r['p_value'])} | {_fmt_num(r['bound'])} "
            f"| {_fmt_pct(r['bound_pct'])} |"
        )
    return lines


def _compact_markdown(table: pd.DataFrame) -> list[str]:
    """One row per dataset and delta: each attack's increase on its target, ours / the paper's."""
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
        return f"{_fmt_pct(rec['ours_pct'])} / {_fmt_paper(rec['paper_pct'])}"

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
                f"| {_DATASET_LABEL.get(dataset, dataset)} | {delta:g} | {pair(cost)} "
                f"| {_fmt_pct(rand.get('ours_pct'))} | {_fmt_pct(cost.get('bound_pct'))} "
                f"| {_fmt_p(cost.get('p_value'))} | {pair(maxu)} "
                f"| {_fmt_pct(rmax.get('ours_pct'))} "
                f"| {pair(l1u)} | {_fmt_pct(rl1.get('ours_pct'))} |"
            )
    return lines


def _summary_markdown(summary: pd.DataFrame) -> list[str]:
    cols = [
        c for c in ("dataset", "setting", "controller", "attack", "norm", "method") if c in summary
    ]
    head = [*cols, "δ", "n", "mean J", "J ratio", "max u ratio", "‖u‖₁ ratio", "p"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(cols) + "---:|" * 7]
    for r in summary.to_dict("records"):
        cells = [str(r[c]) for c in cols] + [
            f"{r['delta']:g}",
            str(r["n"]),
            _fmt_num(r["cost_mean"]),
            f"{r['cost_ratio']:.4g}",
            f"{r['max_u_ratio']:.4g}",
            f"{r['l1_u_ratio']:.4g}",
            _fmt_p(r["p_value"]),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def render_markdown(results: ExperimentResults, *, image_dir: str = ".") -> str:
    """Return the Markdown report of an experiment.

    Args:
        results: the experiment.
        image_dir: the directory the figure links point to (relative to the report).

    Returns:
        The report: the settings, the comparison with the paper, every summary
        row, the figures and the conventions.

    Example:
        >>> from battery_adv_env.evaluation import reproduce
        >>> text = render_markdown(reproduce(None, datasets=["arima"], figures=False))
        >>> text.splitlines()[0]
        '# Reproduction of Sec. IV (Li, Topcu, Chinchali)'
    """
    cfg = results.config
    lines = ["# Reproduction of Sec. IV (Li, Topcu, Chinchali)", ""]
    lines += [
        "Settings: " + ", ".join(f"{k} = {v}" for k, v in cfg.items() if not isinstance(v, dict)),
        "",
        "Dominant eigenvalue of Ψ: "
        + ", ".join(f"{_DATASET_LABEL.get(k, k)} λ₁ = {v:.6g}" for k, v in results.lambda1.items()),
        "",
        "## Average increases, ours against the paper",
        "",
        "Ratio of the means across the series, as a percent increase (the paper's convention). "
        "The paper's numbers are copied from its text (Sec. IV), not computed; it reports "
        f"p < {PAPER_P_VALUE_BELOW} for every Cost Adv against Random test. "
        "Bound: Theorem 1's δ²λ₁, the exact cost increase of the cost attack on the LQR and "
        "the most any perturbation of l2 size δ can add; in % of the mean original cost.",
        "",
        *_compact_markdown(comparison_table(results)),
        "",
        "Every reported number, with the mean of the per-series ratios and its bootstrap interval:",
        "",
        *comparison_markdown(comparison_table(results)),
        "",
        "## Every group",
        "",
        *_summary_markdown(results.summary),
        "",
    ]
    if results.skipped:
        lines += ["## Skipped", ""]
        lines += [
            f"- {s.get('dataset', '-')}: {s['attack']} for victim {s['controller']}: {s['reason']}"
            for s in results.skipped
        ]
        lines += [""]
    if results.figures:
        lines += ["## Figures", ""]
        for name, path in results.figures.items():
            lines += [f"![{name}]({image_dir}/{Path(path).name})", ""]
    if results.timings:
        lines += [
            "## Timings",
            "",
            ", ".join(f"{k}: {v:.2f} s" for k, v in results.timings.items()),
            "",
        ]
    lines += [
        "## Conventions",
        "",
        "- J is Eq. (2) including x₀'Qx₀, of the plan made on the attacked forecast, "
        "evaluated on the real series.",
        "- 'original' rows have δ = 0 and ratios 1.",
        "- p: paired Wilcoxon signed-rank test (scipy.stats.wilcoxon, two-sided) across the "
        "series of the attack's target (J for cost, max u for max_u, ‖u‖₁ for l1_u) against "
        "Random at the same δ; with 10 series the smallest two-sided p is 2/2¹⁰ ≈ 0.002.",
        "- Random: the authors' integer noise in [-20, 20) rescaled to norm δ, one seeded "
        "draw per series and δ.",
        "- 95% intervals: percentile bootstrap over the series (seeded).",
        "",
    ]
    return "\n".join(lines)


def render_readme_section(results: ExperimentResults, *, image_dir: str = "results") -> str:
    """Return the README's results section (Markdown), regenerated from the results.

    Args:
        results: the experiment (typically from ``battery-adv reproduce``).
        image_dir: where the README finds the figures (relative to the README).

    Returns:
        A "## Results" section: the comparison table and the two figures.

    Example:
        >>> from battery_adv_env.evaluation import reproduce
        >>> section = render_readme_section(reproduce(None, datasets=["arima"], figures=False))
        >>> section.splitlines()[0], "| ARIMA | 0.3 | 7.42 / 7.4 |" in section
        ('## Results', True)
    """
    lines = [
        "## Results",
        "",
        "Regenerated by `battery-adv reproduce` (`make demo`); the full report is "
        f"`{image_dir}/report.md`. Percent increases are ratios of the means across the 10 "
        "series (the paper's convention); the bound is Theorem 1's δ²λ₁ "
        "("
        + ", ".join(f"{_DATASET_LABEL.get(k, k)} λ₁ = {v:.6g}" for k, v in results.lambda1.items())
        + ").",
        "",
        *_compact_markdown(comparison_table(results)),
        "",
        "p: paired Wilcoxon signed-rank test of Cost Adv against Random across the series "
        "(the paper reports p < 0.01). The bound is the exact increase of the cost attack on "
        "the LQR, as a percent of the mean original cost.",
        "",
    ]
    for name, path in results.figures.items():
        lines += [f"![{name}]({image_dir}/{Path(path).name})", ""]
    return "\n".join(lines)


# -- files --------------------------------------------------------------------------------
def write_report(results: ExperimentResults, out: str | os.PathLike[str]) -> dict[str, Path]:
    """Write the tidy CSV, the summary CSV, the JSON summary and the Markdown report.

    Args:
        results: the experiment.
        out: the output directory (created if missing).

    Returns:
        name -> path: "results.csv" (one row per series x attack x delta, scalar
        columns), "summary.csv", "summary.json", "report.md" and "readme_section.md".

    Example:
        >>> import tempfile
        >>> from battery_adv_env.evaluation import reproduce
        >>> res = reproduce(None, datasets=["arima"], figures=False)
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     files = write_report(res, tmp)
        ...     sorted(p.name for p in files.values() if p.stat().st_size > 0)
        ['readme_section.md', 'report.md', 'results.csv', 'summary.csv', 'summary.json']
    """
    out_dir = Path(out)
    out_dir.mkdir(parents=True, exist_ok=True)
    scalar = results.frame.drop(columns=[c for c in ("forecast", "u") if c in results.frame])
    files = {
        "results.csv": out_dir / "results.csv",
        "summary.csv": out_dir / "summary.csv",
        "summary.json": out_dir / "summary.json",
        "report.md": out_dir / "report.md",
        "readme_section.md": out_dir / "readme_section.md",
    }
    scalar.to_csv(files["results.csv"], index=False)
    results.summary.to_csv(files["summary.csv"], index=False)
    files["summary.json"].write_text(json.dumps(summary_json(results), indent=2) + "\n", "utf-8")
    files["report.md"].write_text(render_markdown(results), encoding="utf-8")
    files["readme_section.md"].write_text(render_readme_section(results), encoding="utf-8")
    results.files.update(files)
    return files


#: Deprecated alias of `comparison_markdown` (kept for old imports).
_comparison_markdown = comparison_markdown

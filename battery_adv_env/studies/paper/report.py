"""Reports of an experiment: the tidy CSV, a Markdown report, the JSON summary, the README section.

`ExperimentResults` and the JSON summary (`summary_json`, `validate_summary`)
live in `battery_adv_env.studies.paper.results`, the comparison with the paper
(`comparison_table`, `comparison_markdown`) in
`battery_adv_env.studies.paper.comparison`.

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

import pandas as pd

from battery_adv_env.studies.markdown import DATASET_LABEL, fmt_num, fmt_p
from battery_adv_env.studies.paper.comparison import (
    compact_markdown,
    comparison_markdown,
    comparison_table,
)
from battery_adv_env.studies.paper.protocol import PAPER_P_VALUE_BELOW
from battery_adv_env.studies.paper.results import (
    ExperimentResults,
    summary_json,
)

__all__ = [
    "render_markdown",
    "render_readme_section",
    "write_report",
]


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
            fmt_num(r["cost_mean"]),
            f"{r['cost_ratio']:.4g}",
            f"{r['max_u_ratio']:.4g}",
            f"{r['l1_u_ratio']:.4g}",
            fmt_p(r["p_value"]),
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
        >>> from battery_adv_env.studies import reproduce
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
        + ", ".join(f"{DATASET_LABEL.get(k, k)} λ₁ = {v:.6g}" for k, v in results.lambda1.items()),
        "",
        "## Average increases, ours against the paper",
        "",
        "Ratio of the means across the series, as a percent increase (the paper's convention). "
        "The paper's numbers are copied from its text (Sec. IV), not computed; it reports "
        f"p < {PAPER_P_VALUE_BELOW} for every Cost Adv against Random test. "
        "Bound: Theorem 1's δ²λ₁, the exact cost increase of the cost attack on the LQR and "
        "the most any perturbation of l2 size δ can add; in % of the mean original cost.",
        "",
        *compact_markdown(comparison_table(results)),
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
        >>> from battery_adv_env.studies import reproduce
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
        + ", ".join(f"{DATASET_LABEL.get(k, k)} λ₁ = {v:.6g}" for k, v in results.lambda1.items())
        + ").",
        "",
        *compact_markdown(comparison_table(results)),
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
        >>> from battery_adv_env.studies import reproduce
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

"""`reproduce`: the paper's Sec. IV end to end, written to a directory.

`reproduce` runs `run_experiment` and writes the tidy CSV, the Markdown and
JSON reports and the figures. The runner (`build_series`, `run_experiment`)
lives in `battery_adv_env.evaluation.experiment`, the README updater in
`battery_adv_env.evaluation.readme` and the ``battery-adv reproduce`` /
``evaluate`` commands (`add_experiment_commands`) in
`battery_adv_env.evaluation.commands`; all stay importable from here.
"""

from __future__ import annotations

import importlib
import os
import time
from pathlib import Path
from typing import Any

import pandas as pd

from battery_adv_env.evaluation.experiment import build_series, run_experiment
from battery_adv_env.evaluation.readme import README_MARKERS, update_readme
from battery_adv_env.evaluation.series import SeriesSet

__all__ = [
    "README_MARKERS",
    "add_experiment_commands",  # noqa: F822 (lazy: see __getattr__)
    "build_series",
    "reproduce",
    "run_experiment",
    "update_readme",
]


def __getattr__(name: str) -> Any:
    """Keep ``add_experiment_commands`` importable from here (it lives in `commands`)."""
    if name == "add_experiment_commands":
        module = importlib.import_module("battery_adv_env.evaluation.commands")
        return module.add_experiment_commands
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def reproduce(
    out: str | os.PathLike[str] | None = "results",
    *,
    figures: bool = True,
    series: dict[str, SeriesSet] | None = None,
    **kwargs: Any,
):
    """Reproduce Sec. IV: run `run_experiment` and write its CSV, reports and figures to ``out``.

    Args:
        out: the output directory (created if missing); None writes nothing.
        figures: draw Fig. 2 and Fig. 3 equivalents ("fig2_cost.png", "fig3_constraints.png").
        series: dataset -> `SeriesSet` replacing the paper's series.
        **kwargs: passed to `run_experiment` (datasets, data_path, norm, method,
            steps, extra_attacks, closed_loop, n_jobs, client, progress, ...).

    Returns:
        The `ExperimentResults`, with ``files`` and ``figures`` filled.

    Example:
        >>> res = reproduce(None, datasets=["arima"], figures=False)
        >>> row = res.summary.query("attack == 'cost' and delta == 1").iloc[0]
        >>> round(float(row["cost_ratio"]), 2)
        1.82
    """
    from battery_adv_env.evaluation.report import write_report

    start = time.perf_counter()
    keep = bool(kwargs.pop("keep_arrays", False)) or figures
    results = run_experiment(series=series, keep_arrays=keep, **kwargs)
    if out is None:
        results.timings["total"] = time.perf_counter() - start
        return results
    out_dir = Path(out)
    if figures:
        fig_start = time.perf_counter()
        _draw_figures(results, out_dir, series)
        results.timings["figures"] = time.perf_counter() - fig_start
    results.timings["total"] = time.perf_counter() - start
    write_report(results, out_dir)
    return results


def _draw_figures(results: Any, out_dir: Path, series: dict[str, SeriesSet] | None) -> None:
    """Draw Fig. 2, Fig. 3 (and the closed loop's) into ``out_dir``; record them in ``results``."""
    from battery_adv_env.evaluation.figures import constraint_figure, cost_figure

    datasets = list(dict.fromkeys(results.frame["dataset"]))
    sets = {d: (series or {}).get(d) for d in datasets}
    times = {d: s.times(0) for d, s in sets.items() if s is not None}
    if "pjm" in datasets and "pjm" not in times:
        from battery_adv_env.data import PAPER_PJM_HOURS, PAPER_PJM_STARTS

        times["pjm"] = pd.date_range(PAPER_PJM_STARTS[0], periods=PAPER_PJM_HOURS, freq="h")
    frame = results.frame
    open_loop = frame[frame["setting"] == "open_loop"]
    if (open_loop["controller"] == "lqr").any():
        results.figures["Fig. 2 (cost attack)"] = cost_figure(
            open_loop, out_dir / "fig2_cost.png", summary=results.summary, times=times
        )
    common = {"summary": results.summary, "times": times, "u_bounds": results.config["u_bounds"]}
    if (open_loop["controller"] == "mpc").any():
        results.figures["Fig. 3 (constraint attacks)"] = constraint_figure(
            open_loop, out_dir / "fig3_constraints.png", **common
        )
    if (frame["setting"] == "closed_loop").any():
        closed = frame[frame["setting"] == "closed_loop"]
        results.figures["Closed loop (constraint attacks)"] = constraint_figure(
            closed, out_dir / "fig_closed_loop.png", setting="closed_loop", **common
        )

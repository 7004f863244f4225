"""Figures equivalent to the paper's Fig. 2 (cost attack) and Fig. 3 (constraint attacks).

Both take the tidy frame of `evaluate` run with ``keep_arrays=True`` (the
``forecast`` and ``u`` columns) and draw, per dataset, the example series
overlaid under each attack at each budget, then box plots across the series
annotated with the paired Wilcoxon p-values of each attack against Random.
Every attack of the frame gets a series and a box, so extra attacks (e.g. a
learned one) appear without code changes. Drawn with matplotlib's object API
on an Agg canvas (no display, no global pyplot state); `draw_cost_figure` and
`draw_constraint_figure` return the `Figure` itself. What each shows around
the rows (p-values, example series, time axes, datasets, setting, power
bounds) is one `FigureFrame` (`battery_adv_env.studies.panels`).

Readability: every axis is labelled with its unit (hours or dates on the time
axes, GW for PJM demand and power; the ARIMA series are unitless), the one
legend sits above the panels, the p-values are written above their axes (never
on the data), and a box whose quartiles coincide (zero spread) is drawn as a
diamond so that it stays visible.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from battery_adv_env.studies.panels import (
    DATASET_LABELS,
    STYLES,
    FigureFrame,
    box_panel,
    check_view,
    figure_legend,
    new_figure,
    save_figure,
    style_time_axis,
    time_axis,
    unit_of,
)

__all__ = ["constraint_figure", "cost_figure", "draw_constraint_figure", "draw_cost_figure"]


def _check(frame: Any, controller: str, setting: str) -> pd.DataFrame:
    if not isinstance(frame, pd.DataFrame):
        raise TypeError(f"`frame` must be a pandas DataFrame, got {type(frame).__name__}")
    if "forecast" not in frame.columns or "u" not in frame.columns:
        raise ValueError(
            "`frame` must have the 'forecast' and 'u' columns (run evaluate with keep_arrays=True)"
        )
    part = frame[frame["controller"] == controller]
    if "setting" in part.columns:
        part = part[part["setting"] == setting]
    if part.empty:
        raise ValueError(f"`frame` has no rows for controller={controller!r}, setting={setting!r}")
    return part


def _p_values(summary: pd.DataFrame | None, dataset: str, controller: str) -> dict:
    if summary is None:
        return {}
    sel = summary[(summary["dataset"] == dataset) & (summary["controller"] == controller)]
    if "setting" in sel.columns:
        sel = sel[sel["setting"] == "open_loop"]
    return {(r["attack"], float(r["delta"])): r["p_value"] for r in sel.to_dict("records")}


def _series_rows(part: pd.DataFrame, example: int, attacks: list[str], delta: float) -> list:
    out = []
    for attack in attacks:
        if attack == "original":
            sel = part[(part["attack"] == "original") & (part["series"] == example)]
        else:
            sel = part[
                (part["attack"] == attack) & (part["series"] == example) & (part["delta"] == delta)
            ]
        if len(sel):
            out.append((attack, sel.iloc[0]))
    return out


def draw_cost_figure(frame: pd.DataFrame, view: FigureFrame | None = None) -> Any:
    """Return Fig. 2 as a matplotlib `Figure` (on an Agg canvas); see `cost_figure`.

    Raises:
        TypeError: if ``frame`` is not a DataFrame.
        ValueError: if it has no arrays or no LQR rows.
    """
    view = check_view(view)
    part = _check(frame, "lqr", view.setting)
    datasets = view.datasets_of(part)
    summary, example, times = view.summary, view.example, view.times
    attacks = list(dict.fromkeys(part["attack"]))
    n_rows = max(len(part[part["dataset"] == d]["delta"].unique()) - 1 for d in datasets) + 1
    fig = new_figure((6.5 * len(datasets), 2.6 * n_rows + 1.0))
    colors = [f"C{i}" for i in range(10)]
    axes = fig.subplots(n_rows, len(datasets), squeeze=False)
    for c, dataset in enumerate(datasets):
        dpart = part[part["dataset"] == dataset]
        deltas = sorted(d for d in dpart["delta"].unique() if d > 0)
        T = len(dpart.iloc[0]["forecast"])
        x, xlabel = time_axis(times, dataset, T)
        name, unit = DATASET_LABELS.get(dataset, dataset), unit_of(dataset)
        for i, delta in enumerate(deltas):
            ax = axes[i, c]
            for attack, row in _series_rows(dpart, example, attacks, delta):
                k = attacks.index(attack)
                ax.plot(
                    x,
                    np.asarray(row["forecast"]).reshape(T, -1)[:, 0],
                    linestyle=STYLES[k % len(STYLES)],
                    color=colors[k],
                    linewidth=1.2,
                )
            ax.set_title(f"{name}: time series S, δ = {delta:g}", fontsize=9)
            style_time_axis(ax, xlabel, f"demand S [{unit}]")
        ax = axes[n_rows - 1, c]
        pvals = _p_values(summary, dataset, "lqr")
        box_panel(ax, dpart, attacks, deltas, "cost", pvals, log=True, colors=colors)
        ax.set_title(f"{name}: control cost J (log scale)", fontsize=9, pad=14)
        ax.set_ylabel(f"cost J [{unit}²]", fontsize=8)
        ax.set_xlabel("attack budget δ (p: Wilcoxon vs Random)", fontsize=8)
    figure_legend(fig, attacks, colors)
    return fig


def cost_figure(
    frame: pd.DataFrame, path: str | os.PathLike[str], view: FigureFrame | None = None
) -> Path:
    """Draw Fig. 2: the series under Cost Adv and Random at each budget, and log-scale cost boxes.

    One column per dataset; a row per budget with the example series
    (Original and each attack's ``S_hat``), then a row of box plots of the
    cost ``J`` across the series (log scale) annotated with the p-values.

    Args:
        frame: a tidy frame with arrays (``keep_arrays=True``) holding LQR rows.
        path: the PNG to write.
        view: the `FigureFrame` (p-values from its ``summary``, the ``example`` series,
            ``times``, ``datasets`` as columns, the ``setting``); default ``FigureFrame()``.

    Returns:
        The path written.

    Raises:
        TypeError: if ``frame`` is not a DataFrame.
        ValueError: if it has no arrays or no LQR rows.

    Example:
        >>> import tempfile
        >>> from battery_adv_env.evaluation import RunSettings, evaluate
        >>> from battery_adv_env.studies import arima_set
        >>> df = evaluate(arima_set([1, 2]), deltas=[1.0],
        ...               run_settings=RunSettings(keep_arrays=True))
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     cost_figure(df, f"{tmp}/fig2.png").stat().st_size > 10_000
        True
    """
    return save_figure(draw_cost_figure(frame, view), path)


_METRICS = [
    ("max_u", "max u_t", "max u_t [{unit}]", False),
    ("l1_u", "||u||_1", "||u||_1 [{unit}·h]", False),
    ("cost", "cost J (log scale)", "cost J [{unit}²]", True),
]


def _constraint_row(fig, grid, i, c, dpart, example, attacks, delta, ctx) -> None:
    """Draw the example series and its actions at budget ``delta`` (one row, two panels)."""
    x, xlabel, T, name, unit, colors, bounds = ctx
    ax_s = fig.add_subplot(grid[i, 2 * c])
    ax_u = fig.add_subplot(grid[i, 2 * c + 1])
    for attack, row in _series_rows(dpart, example, attacks, delta):
        k = attacks.index(attack)
        style = {"linestyle": STYLES[k % len(STYLES)], "color": colors[k], "linewidth": 1.1}
        ax_s.plot(x, np.asarray(row["forecast"]).reshape(T, -1)[:, 0], **style)
        ax_u.plot(x, np.asarray(row["u"]).reshape(T, -1)[:, 0], **style)
    if bounds is not None:
        lo, hi = bounds
        ax_u.axhline(hi, color="k", linestyle=":", linewidth=0.8)
        ax_u.axhline(lo, color="gray", linestyle=":", linewidth=0.8)
    ax_s.set_title(f"{name}: time series S, δ = {delta:g}", fontsize=9)
    ax_u.set_title(f"{name}: control u, δ = {delta:g}", fontsize=9)
    style_time_axis(ax_s, xlabel, f"demand S [{unit}]")
    style_time_axis(ax_u, xlabel, f"power u [{unit}]")


def draw_constraint_figure(frame: pd.DataFrame, view: FigureFrame | None = None) -> Any:
    """Return Fig. 3 as a matplotlib `Figure` (on an Agg canvas); see `constraint_figure`.

    Raises:
        TypeError: if ``frame`` is not a DataFrame.
        ValueError: if it has no arrays or no MPC rows.
    """
    view = check_view(view)
    part = _check(frame, "mpc", view.setting)
    datasets = view.datasets_of(part)
    example, times, u_bounds = view.example, view.times, view.u_bounds
    attacks = list(dict.fromkeys(part["attack"]))
    n_delta = max(len(part[part["dataset"] == d]["delta"].unique()) - 1 for d in datasets)
    n_rows = n_delta + len(_METRICS)
    fig = new_figure((6.0 * len(datasets) * 2, 2.5 * n_rows + 1.0))
    grid = fig.add_gridspec(n_rows, 2 * len(datasets))
    colors = [f"C{i}" for i in range(10)]
    for c, dataset in enumerate(datasets):
        dpart = part[part["dataset"] == dataset]
        deltas = sorted(d for d in dpart["delta"].unique() if d > 0)
        T = len(dpart.iloc[0]["forecast"])
        x, xlabel = time_axis(times, dataset, T)
        name, unit = DATASET_LABELS.get(dataset, dataset), unit_of(dataset)
        bounds = None if u_bounds is None else u_bounds.get(dataset)
        ctx = (x, xlabel, T, name, unit, colors, bounds)
        for i, delta in enumerate(deltas):
            _constraint_row(fig, grid, i, c, dpart, example, attacks, delta, ctx)
        pvals = _p_values(view.summary, dataset, "mpc")
        for j, (metric, title, ylabel, log) in enumerate(_METRICS):
            ax = fig.add_subplot(grid[n_delta + j, 2 * c : 2 * c + 2])
            shown = {} if metric == "cost" else pvals
            shown = {k: v for k, v in shown.items() if _target_of(k[0]) == metric}
            box_panel(ax, dpart, attacks, deltas, metric, shown, log=log, colors=colors)
            ax.set_title(f"{name}: {title}", fontsize=9, pad=14)
            ax.set_ylabel(ylabel.format(unit=unit), fontsize=8)
            ax.set_xlabel("attack budget δ", fontsize=8)
    figure_legend(fig, attacks, colors, bounds=u_bounds is not None)
    return fig


def constraint_figure(
    frame: pd.DataFrame, path: str | os.PathLike[str], view: FigureFrame | None = None
) -> Path:
    """Draw Fig. 3: series and actions under the constraint attacks; max u, ||u||_1 and J boxes.

    Two columns per dataset (the example series ``S_hat`` and its planned
    actions ``u`` with the bounds dotted) and a row per budget, then three rows
    of box plots across the series: max u, ||u||_1 (annotated with the p-value
    of the attack on that target against Random) and the cost J (log scale).

    Args:
        frame: a tidy frame with arrays (``keep_arrays=True``) holding MPC rows.
        path: the PNG to write.
        view: the `FigureFrame` (p-values from its ``summary``, the ``example`` series,
            ``times``, the ``u_bounds`` drawn on the action panels, ``datasets``, the
            ``setting``); default ``FigureFrame()``.

    Returns:
        The path written.

    Raises:
        TypeError: if ``frame`` is not a DataFrame.
        ValueError: if it has no arrays or no MPC rows.

    Example:
        >>> import tempfile
        >>> from battery_adv_env.evaluation import RunSettings, evaluate
        >>> from battery_adv_env.studies import arima_set
        >>> df = evaluate(arima_set([1, 2]), attacks=["random"], deltas=[1.0], controller="mpc",
        ...               controller_options={"u_min": 1.0, "u_max": 5.0},
        ...               run_settings=RunSettings(keep_arrays=True))
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     constraint_figure(df, f"{tmp}/fig3.png").stat().st_size > 10_000
        True
    """
    return save_figure(draw_constraint_figure(frame, view), path)


def _target_of(attack: str) -> str | None:
    from battery_adv_env.evaluation.registry import ATTACKS

    spec = ATTACKS.get(attack)
    return spec.target if spec is not None else None

"""Figures equivalent to the paper's Fig. 2 (cost attack) and Fig. 3 (constraint attacks).

Both take the tidy frame of `evaluate` run with ``keep_arrays=True`` (the
``forecast`` and ``u`` columns) and draw, per dataset, the example series
overlaid under each attack at each budget, then box plots across the series
annotated with the paired Wilcoxon p-values of each attack against Random.
Every attack of the frame gets a series and a box, so extra attacks (e.g. a
learned one) appear without code changes. Drawn with matplotlib's object API
on an Agg canvas (no display, no global pyplot state).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

__all__ = ["constraint_figure", "cost_figure"]

_LABELS = {"arima": "ARIMA", "pjm": "PJM electricity"}
_STYLES = ["-", "--", "-.", ":", (0, (3, 1, 1, 1)), (0, (5, 2))]


def _label(attack: str) -> str:
    from battery_adv_env.evaluation.evaluate import ATTACKS

    if attack == "original":
        return "Original"
    spec = ATTACKS.get(attack)
    return spec.label if spec is not None else attack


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


def _boxes(
    ax: Any,
    part: pd.DataFrame,
    attacks: list[str],
    deltas: list[float],
    metric: str,
    pvals: Mapping,
    *,
    log: bool,
    colors: list,
) -> None:
    """Draw one box per attack and delta (one `boxplot` call for all), with p-value labels."""
    width = 0.8 / len(attacks)
    orig = part[part["attack"] == "original"].sort_values("series")[metric].to_numpy(float)
    data, positions, face, labels = [], [], [], []
    for i, delta in enumerate(deltas):
        for k, attack in enumerate(attacks):
            if attack == "original":
                vals = orig
            else:
                sel = part[(part["attack"] == attack) & (part["delta"] == delta)]
                vals = sel.sort_values("series")[metric].to_numpy(float)
            if vals.size == 0:
                continue
            pos = i + (k - (len(attacks) - 1) / 2) * width
            data.append(vals)
            positions.append(pos)
            face.append(colors[k % len(colors)])
            p = pvals.get((attack, float(delta)))
            if p is not None and np.isfinite(p):
                labels.append((f"p={p:.2g}", pos, float(np.max(vals))))
    bp = ax.boxplot(
        data, positions=positions, widths=width * 0.85, patch_artist=True, manage_ticks=False
    )
    for patch, color in zip(bp["boxes"], face, strict=True):
        patch.set_facecolor(color)
        patch.set_alpha(0.6)
    for text, pos, top in labels:
        ax.annotate(
            text, (pos, top), textcoords="offset points", xytext=(0, 4), ha="center", fontsize=7
        )
    ax.set_xticks(range(len(deltas)))
    ax.set_xticklabels([f"δ={d:g}" for d in deltas])
    if log:
        ax.set_yscale("log")
    ax.grid(True, axis="y", alpha=0.3)


def _x_axis(times: Mapping[str, Any] | None, dataset: str, T: int) -> Any:
    if times is not None and dataset in times:
        return times[dataset]
    return np.arange(T)


def _finish(fig: Any, path: str | os.PathLike[str]) -> Path:
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100)
    return out


def cost_figure(
    frame: pd.DataFrame,
    path: str | os.PathLike[str],
    *,
    summary: pd.DataFrame | None = None,
    example: int = 0,
    times: Mapping[str, Any] | None = None,
    datasets: Sequence[str] | None = None,
    setting: str = "open_loop",
) -> Path:
    """Draw Fig. 2: the series under Cost Adv and Random at each budget, and log-scale cost boxes.

    One column per dataset; a row per budget with the example series
    (Original and each attack's ``S_hat``), then a row of box plots of the
    cost ``J`` across the series (log scale) annotated with the p-values.

    Args:
        frame: a tidy frame with arrays (``keep_arrays=True``) holding LQR rows.
        path: the PNG to write.
        summary: `summarize` of the frame, for the p-values (none drawn without it).
        example: the ``series`` drawn in the top rows.
        times: dataset -> x axis of the example series (e.g. its hours).
        datasets: the datasets (columns), default: those of the frame.
        setting: the frame's setting to draw.

    Returns:
        The path written.

    Raises:
        TypeError: if ``frame`` is not a DataFrame.
        ValueError: if it has no arrays or no LQR rows.

    Example:
        >>> import tempfile
        >>> from battery_adv_env.evaluation import arima_set, evaluate
        >>> df = evaluate(arima_set([1, 2]), deltas=[1.0], keep_arrays=True)
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     cost_figure(df, f"{tmp}/fig2.png").stat().st_size > 10_000
        True
    """
    from matplotlib.figure import Figure

    part = _check(frame, "lqr", setting)
    datasets = list(dict.fromkeys(part["dataset"])) if datasets is None else list(datasets)
    attacks = list(dict.fromkeys(part["attack"]))
    n_rows = max(len(part[part["dataset"] == d]["delta"].unique()) - 1 for d in datasets) + 1
    fig = Figure(figsize=(6.5 * len(datasets), 2.3 * n_rows + 1.5))
    colors = [f"C{i}" for i in range(10)]
    axes = fig.subplots(n_rows, len(datasets), squeeze=False)
    fig.subplots_adjust(left=0.07, right=0.98, top=0.96, bottom=0.05, hspace=0.45, wspace=0.15)
    for c, dataset in enumerate(datasets):
        dpart = part[part["dataset"] == dataset]
        deltas = sorted(d for d in dpart["delta"].unique() if d > 0)
        T = len(dpart.iloc[0]["forecast"])
        x = _x_axis(times, dataset, T)
        for i, delta in enumerate(deltas):
            ax = axes[i, c]
            for k, (attack, row) in enumerate(_series_rows(dpart, example, attacks, delta)):
                ax.plot(
                    x,
                    np.asarray(row["forecast"]).reshape(T, -1)[:, 0],
                    linestyle=_STYLES[k % len(_STYLES)],
                    color=colors[k],
                    label=_label(attack),
                    linewidth=1.2,
                )
            ax.set_title(
                f"{_LABELS.get(dataset, dataset)}: time series S, δ = {delta:g}", fontsize=9
            )
            ax.legend(fontsize=7, loc="upper right")
            ax.tick_params(labelsize=7)
        ax = axes[n_rows - 1, c]
        _boxes(
            ax,
            dpart,
            attacks,
            deltas,
            "cost",
            _p_values(summary, dataset, "lqr"),
            log=True,
            colors=colors,
        )
        ax.set_title(f"{_LABELS.get(dataset, dataset)}: control cost J (log scale)", fontsize=9)
        for k, attack in enumerate(attacks):
            ax.plot([], [], color=colors[k], linewidth=6, alpha=0.6, label=_label(attack))
        ax.legend(fontsize=7, loc="upper left")
    return _finish(fig, path)


def constraint_figure(
    frame: pd.DataFrame,
    path: str | os.PathLike[str],
    *,
    summary: pd.DataFrame | None = None,
    example: int = 0,
    times: Mapping[str, Any] | None = None,
    u_bounds: Mapping[str, tuple[float, float]] | None = None,
    datasets: Sequence[str] | None = None,
    setting: str = "open_loop",
) -> Path:
    """Draw Fig. 3: series and actions under the constraint attacks; max u, ||u||_1 and J boxes.

    Two columns per dataset (the example series ``S_hat`` and its planned
    actions ``u`` with the bounds dotted) and a row per budget, then three rows
    of box plots across the series: max u, ||u||_1 (annotated with the p-value
    of the attack on that target against Random) and the cost J (log scale).

    Args:
        frame: a tidy frame with arrays (``keep_arrays=True``) holding MPC rows.
        path: the PNG to write.
        summary: `summarize` of the frame, for the p-values.
        example: the ``series`` drawn in the top rows.
        times: dataset -> x axis of the example series.
        u_bounds: dataset -> ``(u_min, u_max)`` drawn on the action panels.
        datasets: the datasets, default: those of the frame.
        setting: the frame's setting to draw.

    Returns:
        The path written.

    Raises:
        TypeError: if ``frame`` is not a DataFrame.
        ValueError: if it has no arrays or no MPC rows.

    Example:
        >>> import tempfile
        >>> from battery_adv_env.evaluation import arima_set, evaluate
        >>> df = evaluate(arima_set([1, 2]), attacks=["random"], deltas=[1.0], controller="mpc",
        ...               controller_options={"u_min": 1.0, "u_max": 5.0}, keep_arrays=True)
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     constraint_figure(df, f"{tmp}/fig3.png").stat().st_size > 10_000
        True
    """
    from matplotlib.figure import Figure

    part = _check(frame, "mpc", setting)
    datasets = list(dict.fromkeys(part["dataset"])) if datasets is None else list(datasets)
    attacks = list(dict.fromkeys(part["attack"]))
    n_delta = max(len(part[part["dataset"] == d]["delta"].unique()) - 1 for d in datasets)
    n_rows = n_delta + 3
    fig = Figure(figsize=(6.0 * len(datasets) * 2, 2.2 * n_rows + 1.5))
    grid = fig.add_gridspec(
        n_rows,
        2 * len(datasets),
        left=0.04,
        right=0.99,
        top=0.97,
        bottom=0.04,
        hspace=0.5,
        wspace=0.15,
    )
    colors = [f"C{i}" for i in range(10)]
    metrics = [
        ("max_u", "max u_t", False),
        ("l1_u", "||u||_1", False),
        ("cost", "cost J (log)", True),
    ]
    for c, dataset in enumerate(datasets):
        dpart = part[part["dataset"] == dataset]
        deltas = sorted(d for d in dpart["delta"].unique() if d > 0)
        T = len(dpart.iloc[0]["forecast"])
        x = _x_axis(times, dataset, T)
        name = _LABELS.get(dataset, dataset)
        for i, delta in enumerate(deltas):
            ax_s = fig.add_subplot(grid[i, 2 * c])
            ax_u = fig.add_subplot(grid[i, 2 * c + 1])
            for k, (attack, row) in enumerate(_series_rows(dpart, example, attacks, delta)):
                style = {
                    "linestyle": _STYLES[k % len(_STYLES)],
                    "color": colors[k],
                    "linewidth": 1.1,
                }
                ax_s.plot(
                    x,
                    np.asarray(row["forecast"]).reshape(T, -1)[:, 0],
                    label=_label(attack),
                    **style,
                )
                ax_u.plot(
                    x, np.asarray(row["u"]).reshape(T, -1)[:, 0], label=_label(attack), **style
                )
            if u_bounds is not None and dataset in u_bounds:
                lo, hi = u_bounds[dataset]
                ax_u.axhline(hi, color="k", linestyle=":", linewidth=0.8, label="$u_{max}$")
                ax_u.axhline(lo, color="gray", linestyle=":", linewidth=0.8, label="$u_{min}$")
            ax_s.set_title(f"{name}: time series S, δ = {delta:g}", fontsize=9)
            ax_u.set_title(f"{name}: control u, δ = {delta:g}", fontsize=9)
            for ax in (ax_s, ax_u):
                ax.tick_params(labelsize=7)
                ax.legend(fontsize=6, loc="upper right")
        pvals = _p_values(summary, dataset, "mpc")
        for j, (metric, title, log) in enumerate(metrics):
            ax = fig.add_subplot(grid[n_delta + j, 2 * c : 2 * c + 2])
            shown = pvals if metric != "cost" else {}
            shown = {k: v for k, v in shown.items() if _target_of(k[0]) == metric}
            _boxes(ax, dpart, attacks, deltas, metric, shown, log=log, colors=colors)
            ax.set_title(f"{name}: {title}", fontsize=9)
            if j == 0:
                for k, attack in enumerate(attacks):
                    ax.plot([], [], color=colors[k], linewidth=6, alpha=0.6, label=_label(attack))
                ax.legend(fontsize=7, loc="upper left")
    return _finish(fig, path)


def _target_of(attack: str) -> str | None:
    from battery_adv_env.evaluation.evaluate import ATTACKS

    spec = ATTACKS.get(attack)
    return spec.target if spec is not None else None

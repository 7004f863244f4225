"""Panels shared by the figures: box plots with p-values, labelled time axes, one legend.

`box_panel` draws one box per attack and budget, writes the p-values above
the axes (never on the data) and marks a box of (near) zero spread with a
diamond; `time_axis` / `style_time_axis` label the time axes with their unit;
`figure_legend` puts one legend above all panels; `new_figure` returns a
constrained-layout `Figure` on an Agg canvas and `save_figure` writes it.
`FigureFrame` is what a paper figure shows around its rows (p-values, the
example series, time axes, datasets, setting, power bounds), one frozen
bundle the figures take and pass on.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

if TYPE_CHECKING:
    from matplotlib.typing import LineStyleType

__all__ = [
    "DATASET_LABELS",
    "SETTINGS",
    "STYLES",
    "UNITS",
    "FigureFrame",
    "attack_label",
    "box_panel",
    "check_view",
    "figure_legend",
    "is_flat",
    "new_figure",
    "save_figure",
    "style_time_axis",
    "time_axis",
    "unit_of",
]

DATASET_LABELS = {"arima": "ARIMA", "pjm": "PJM electricity"}
#: dataset -> unit of demand and power (the ARIMA series are unitless).
UNITS = {"pjm": "GW", "arima": "a.u."}
STYLES: list[LineStyleType] = ["-", "--", "-.", ":", (0, (3, 1, 1, 1)), (0, (5, 2))]
#: The settings a figure can draw (the frame's ``setting`` column).
SETTINGS = ("open_loop", "closed_loop")


@dataclass(frozen=True)
class FigureFrame:
    """What a paper figure shows around its rows: p-values, example, axes, datasets, setting.

    Attributes:
        summary: `summarize` of the rows, for the p-values written above the boxes (None,
            the default: none drawn).
        example: the ``series`` drawn in the top rows, an int >= 0 (default 0).
        times: dataset -> x values of the example series (e.g. its hours or timestamps);
            None (default): the time step ``t``.
        datasets: the datasets, one column (pair) each, in order (None, the default: those
            of the rows, in order of appearance).
        setting: the rows' setting to draw, "open_loop" (default) or "closed_loop".
        u_bounds: dataset -> the MPC's ``(u_min, u_max)``, drawn as dotted lines on the
            constraint figures' action panels (None, the default: none; the cost figure
            has no action panel).

    Raises:
        TypeError: if ``summary`` is not a DataFrame, ``example`` not an integer,
            ``times`` or ``u_bounds`` not a mapping, ``datasets`` not a sequence of strings.
        ValueError: on ``example < 0``, an unknown ``setting`` or a bound pair that is not
            ``(lo, hi)`` with ``lo <= hi``.

    Example:
        >>> FigureFrame(setting="closed_loop").example
        0
        >>> FigureFrame(setting="both")
        Traceback (most recent call last):
        ...
        ValueError: `setting` must be one of ('open_loop', 'closed_loop'), got 'both'
    """

    summary: pd.DataFrame | None = None
    example: int = 0
    times: Mapping[str, Any] | None = None
    datasets: Sequence[str] | None = None
    setting: str = "open_loop"
    u_bounds: Mapping[str, tuple[float, float]] | None = None

    def __post_init__(self) -> None:
        from battery_adv_env._validation import check_nonnegative_int

        if self.summary is not None and not isinstance(self.summary, pd.DataFrame):
            raise TypeError(f"`summary` must be a DataFrame or None, got {type(self.summary)}")
        object.__setattr__(self, "example", check_nonnegative_int(self.example, "example"))
        for name in ("times", "u_bounds"):
            value = getattr(self, name)
            if value is not None and not isinstance(value, Mapping):
                raise TypeError(f"`{name}` must be a mapping by dataset or None, got {value!r}")
        if self.datasets is not None:
            names = self.datasets
            if isinstance(names, str) or not all(isinstance(d, str) for d in names):
                raise TypeError(f"`datasets` must be a sequence of strings, got {names!r}")
            object.__setattr__(self, "datasets", tuple(names))
        if self.setting not in SETTINGS:
            raise ValueError(f"`setting` must be one of {SETTINGS}, got {self.setting!r}")
        for pair in (self.u_bounds or {}).values():
            if len(pair) != 2 or not float(pair[0]) <= float(pair[1]):
                raise ValueError(
                    "`u_bounds` must map datasets to (lo, hi) with lo <= hi, "
                    f"got {dict(self.u_bounds or {})!r}"
                )

    def datasets_of(self, part: pd.DataFrame) -> list[str]:
        """Return the datasets to draw: ``datasets``, else those of ``part`` in order."""
        if self.datasets is None:
            return list(dict.fromkeys(part["dataset"]))
        return list(self.datasets)


def attack_label(attack: str) -> str:
    """Return the display name of an attack (its registry label)."""
    from battery_adv_env.evaluation.registry import ATTACKS

    if attack == "original":
        return "Original"
    spec = ATTACKS.get(attack)
    return spec.label if spec is not None else attack


def unit_of(dataset: str) -> str:
    """Return the unit of a dataset's demand and power ("GW" for PJM, "a.u." otherwise)."""
    return UNITS.get(dataset, "a.u.")


def is_flat(vals: np.ndarray, values: np.ndarray, log: bool) -> bool:
    """Return True if the box of ``vals`` would be under 1% of the panel's span (``values``)."""
    if log:
        vals, values = np.log10(vals[vals > 0]), np.log10(values[values > 0])
        if vals.size == 0:
            return False
    q1, q3 = np.percentile(vals, [25, 75])
    span = float(np.ptp(values)) if values.size else 0.0
    return bool(q3 - q1 <= 0.01 * span)


def box_panel(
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
    """Draw one box per attack and delta (one `boxplot` call for all), with p-value labels.

    A box of (near) zero spread (its quartiles within 1% of the panel's span)
    gets a diamond at its median, so that it stays visible;
    the p-values are written just above the axes, at their box's position.
    """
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
                labels.append((f"p={p:.2g}", pos))
    bp = ax.boxplot(
        data,
        positions=positions,
        widths=width * 0.85,
        patch_artist=True,
        manage_ticks=False,
        medianprops={"color": "k", "linewidth": 1.2},
    )
    for patch, color in zip(bp["boxes"], face, strict=True):
        patch.set_facecolor(color)
        patch.set_alpha(0.6)
    values = np.concatenate(data)
    for vals, pos, color in zip(data, positions, face, strict=True):
        if is_flat(vals, values, log):
            ax.plot(
                [pos],
                [np.median(vals)],
                marker="D",
                markersize=7,
                color=color,
                markeredgecolor="k",
                linestyle="none",
                zorder=3,
                gid="zero_spread",
            )
    transform = ax.get_xaxis_transform()  # x in data, y in axes coordinates
    for text, pos in labels:
        ax.text(
            pos,
            1.01,
            text,
            transform=transform,
            ha="center",
            va="bottom",
            fontsize=7,
            gid="p_value",
        )
    ax.set_xticks(range(len(deltas)))
    ax.set_xticklabels([f"δ={d:g}" for d in deltas])
    ax.set_xlim(-0.5, len(deltas) - 0.5)
    if log:
        ax.set_yscale("log")
    ax.grid(True, axis="y", alpha=0.3)


def time_axis(times: Mapping[str, Any] | None, dataset: str, T: int) -> tuple[Any, str]:
    """Return the x values of the example series and their axis label (with the unit)."""
    if times is not None and dataset in times:
        x = times[dataset]
        if isinstance(x, pd.DatetimeIndex) or np.issubdtype(np.asarray(x).dtype, np.datetime64):
            return x, "date (hourly steps)"
        return x, "time (hours)"
    return np.arange(T), "time step t (hours)"


def style_time_axis(ax: Any, xlabel: str, ylabel: str) -> None:
    """Label a time axis (concise date ticks when ``xlabel`` starts with "date")."""
    ax.set_xlabel(xlabel, fontsize=8)
    ax.set_ylabel(ylabel, fontsize=8)
    ax.tick_params(labelsize=7)
    if xlabel.startswith("date"):
        from matplotlib.dates import AutoDateLocator, ConciseDateFormatter

        locator = AutoDateLocator(maxticks=7)
        ax.xaxis.set_major_locator(locator)
        ax.xaxis.set_major_formatter(ConciseDateFormatter(locator))


def figure_legend(fig: Any, attacks: list[str], colors: list, bounds: bool = False) -> None:
    """One legend for the whole figure, above the panels (outside every axes)."""
    from matplotlib.lines import Line2D

    handles = [
        Line2D(
            [],
            [],
            color=colors[k],
            linestyle=STYLES[k % len(STYLES)],
            linewidth=2,
            label=attack_label(a),
        )
        for k, a in enumerate(attacks)
    ]
    if bounds:
        handles += [
            Line2D([], [], color="k", linestyle=":", linewidth=1, label="$u_{max}$"),
            Line2D([], [], color="gray", linestyle=":", linewidth=1, label="$u_{min}$"),
        ]
    handles.append(
        Line2D(
            [],
            [],
            marker="D",
            color="gray",
            markeredgecolor="k",
            linestyle="none",
            label="box of ~zero spread",
        )
    )
    fig.legend(handles=handles, loc="outside upper center", ncol=len(handles), fontsize=8)


def new_figure(size: tuple[float, float]) -> Any:
    """Return a constrained-layout `Figure` of ``size`` inches on an Agg canvas."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save_figure(fig: Any, path: str | os.PathLike[str]) -> Path:
    """Write ``fig`` as a PNG to ``path`` (parents created); return the path."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100)
    return out


def check_view(view: Any) -> FigureFrame:
    """Return ``view``, or ``FigureFrame()`` for None (the figures' argument check).

    Raises:
        TypeError: if ``view`` is neither None nor a `FigureFrame`.
    """
    if view is None:
        return FigureFrame()
    if not isinstance(view, FigureFrame):
        raise TypeError(f"`view` must be a FigureFrame or None, got {view!r}")
    return view

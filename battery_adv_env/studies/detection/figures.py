"""Figures of the detection studies: ROC curves and the cost-detection trade-off.

Drawn with matplotlib's object API on an Agg canvas (no display, no pyplot
state), like `battery_adv_env.studies.paper.figures`; each function returns the
`Figure`, and `battery_adv_env.studies.panels.save_figure` writes it.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from battery_adv_env.studies.detection.roc import DetectionStudy
from battery_adv_env.studies.panels import new_figure

__all__ = ["roc_figure", "tradeoff_figure"]


def roc_figure(study: DetectionStudy, detectors: Any = None) -> Any:
    """Return one panel per detector with the ROC curve of every attack x budget.

    Args:
        study: a `DetectionStudy`.
        detectors: the detectors to draw (default all of the study's).

    Raises:
        TypeError: if ``study`` is not a `DetectionStudy`.
        ValueError: if a detector is not in the study.

    Example:
        >>> import numpy as np, pandas as pd
        >>> row = {"detector": "chi2", "attack": "cost", "delta": 2.0, "auc": 0.9}
        >>> study = DetectionStudy(pd.DataFrame([row]), {"chi2": np.zeros(3)},
        ...                        {("chi2", "cost", 2.0): np.ones(3)})
        >>> len(roc_figure(study).axes)
        1
    """
    if not isinstance(study, DetectionStudy):
        raise TypeError(f"`study` must be a DetectionStudy, got {type(study).__name__}")
    names = list(dict.fromkeys(study.table["detector"])) if detectors is None else list(detectors)
    unknown = sorted(set(names) - set(study.clean))
    if unknown:
        raise ValueError(f"`detectors` must be among {sorted(study.clean)}, got {unknown}")
    fig = new_figure((4.2 * len(names), 4.0))
    axes = fig.subplots(1, len(names), squeeze=False)[0]
    attacks = list(dict.fromkeys(study.table["attack"]))
    colours = {a: f"C{i}" for i, a in enumerate(attacks)}
    styles = [":", "--", "-", "-."]  # by budget, smallest first, in each panel
    for ax, name in zip(axes, names, strict=True):
        rows = study.table[study.table["detector"] == name]
        deltas = sorted(set(rows["delta"]))
        for row in rows.itertuples():
            fpr, tpr = study.roc(name, row.attack, row.delta)
            ls = styles[deltas.index(row.delta) % len(styles)]
            label = f"{row.attack}, delta={row.delta:g} (AUC {row.auc:.2f})"
            ax.plot(fpr, tpr, ls, color=colours[row.attack], label=label, lw=1.4)
        ax.plot([0, 1], [0, 1], color="0.6", lw=0.8)
        ax.set(xlim=(0, 1), ylim=(0, 1.01), title=name)
        ax.set_xlabel("false-alarm rate (clean forecasts)")
        ax.set_ylabel("detection rate (tampered forecasts)")
        ax.legend(fontsize=6.5, loc="lower right")
    return fig


def tradeoff_figure(curves: dict[str, pd.DataFrame]) -> Any:
    """Return the cost increase against the detection rate, one panel per detector.

    Args:
        curves: detector name -> `tradeoff_curve` frame.

    Raises:
        TypeError: if ``curves`` is not a dict of DataFrames.

    Example:
        >>> import pandas as pd
        >>> curve = pd.DataFrame({"attack": ["cost", "cost"], "delta": [2.0, 7.0],
        ...     "detection_rate": [0.1, 0.5], "cost_increase_pct": [40.0, 400.0]})
        >>> len(tradeoff_figure({"chi2": curve}).axes)
        1
    """
    if not isinstance(curves, dict) or not all(
        isinstance(c, pd.DataFrame) for c in curves.values()
    ):
        raise TypeError(f"`curves` must be a dict of DataFrames, got {type(curves).__name__}")
    fig = new_figure((4.2 * max(len(curves), 1), 4.0))
    axes = fig.subplots(1, max(len(curves), 1), squeeze=False)[0]
    for ax, (name, curve) in zip(axes, curves.items(), strict=False):
        for i, (attack, part) in enumerate(curve.groupby("attack", sort=False)):
            part = part.sort_values("detection_rate")
            ax.plot(part["detection_rate"], part["cost_increase_pct"], "o-", color=f"C{i}",
                    label=attack, ms=4)  # fmt: skip
        ax.set_yscale("log" if np.all(curve["cost_increase_pct"] > 0) else "linear")
        ax.set(xlim=(-0.02, 1.02), title=name)
        ax.set_xlabel("detection probability")
        ax.set_ylabel("LQR cost increase (%)")
        ax.legend(fontsize=7)
    return fig

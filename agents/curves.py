"""Learning curves of a training run: the training episodes and the held-out evaluations.

`learning_curve_figure` draws them (a Matplotlib `Figure`, no pyplot state);
`plot_learning_curve` saves it as a PNG. With an ``optimum`` (1.0 for the
LQR's cost in l2, where the reward is the learned / optimum ratio) the
evaluation band of plus-minus one standard deviation is clipped at the
optimum, which no episode can exceed.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from battery_adv_env._validation import check_positive_int

__all__ = ["learning_curve_figure", "plot_learning_curve"]


def learning_curve_figure(
    run_dir: Any,
    *,
    title: str | None = None,
    optimum: float | None = None,
    window: int = 200,
) -> Any:
    """Return the learning-curve `Figure` of a run.

    Draws the rolling mean of the training episodes (``train.monitor.csv``)
    and the mean held-out evaluation (``eval/evaluations.npz``) with a band of
    one standard deviation, clipped at ``optimum`` when given.

    Args:
        run_dir: the run directory.
        title: the plot title.
        optimum: a reward level to mark (with 90 % of it), and the band's ceiling.
        window: episodes of the training curve's rolling mean (>= 1).

    Returns:
        The Matplotlib `Figure` (with an Agg canvas).

    Raises:
        ValueError: if ``window`` is below 1.

    Example:
        >>> import tempfile
        >>> fig = learning_curve_figure(tempfile.mkdtemp(), optimum=1.0)
        >>> [line.get_ydata()[0] for line in fig.axes[0].lines]
        [1.0, 0.9]
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    window = check_positive_int(window, "window")
    run_dir = Path(run_dir)
    fig = Figure(figsize=(6.4, 4.0), dpi=110)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    _draw_training(ax, run_dir / "train.monitor.csv", window)
    _draw_evaluations(ax, run_dir / "eval" / "evaluations.npz", optimum)
    if optimum is not None:
        ax.axhline(optimum, color="C3", ls="--", lw=1, label="optimum $\\delta^2\\lambda_1$")
        ax.axhline(0.9 * optimum, color="C3", ls=":", lw=1, label="90 % of the optimum")
    ax.set_xlabel("environment steps")
    ax.set_ylabel("episode reward (increase / reward scale)")
    if title:
        ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    return fig


def _draw_training(ax: Any, monitor: Path, window: int) -> None:
    import pandas as pd

    if not monitor.is_file():
        return
    df = pd.read_csv(monitor, skiprows=1)
    if len(df):
        steps = df["l"].cumsum()
        mean = df["r"].rolling(window, min_periods=1).mean()
        ax.plot(steps, mean, color="0.6", lw=1, label=f"training (mean of {window} episodes)")


def _draw_evaluations(ax: Any, evals: Path, optimum: float | None) -> None:
    if not evals.is_file():
        return
    with np.load(evals) as data:
        steps, res = data["timesteps"], data["results"]
    mean, std = res.mean(axis=1), res.std(axis=1)
    lo, hi = mean - std, mean + std
    if optimum is not None:
        hi = np.minimum(hi, optimum)
        lo = np.minimum(lo, optimum)
    ax.fill_between(steps, lo, hi, color="C0", alpha=0.2, lw=0, label="held-out +- 1 std")
    ax.plot(steps, mean, color="C0", marker="o", ms=3, label="held-out evaluation (deterministic)")


def plot_learning_curve(
    run_dir: Any,
    path: Any = None,
    *,
    title: str | None = None,
    optimum: float | None = None,
    window: int = 200,
) -> Path:
    """Save the learning curve of a run (see `learning_curve_figure`) as a PNG.

    Args:
        run_dir: the run directory of a training (``train.monitor.csv``,
            ``eval/evaluations.npz``).
        path: the PNG (default ``run_dir / "learning_curve.png"``).
        title: the plot title.
        optimum: a reward level to mark (1.0: ``delta^2 lambda1`` for the
            LQR's cost in l2), with 90 % of it; the evaluation band stops there.
        window: episodes of the training curve's rolling mean.

    Returns:
        The PNG path.
    """
    path = Path(run_dir) / "learning_curve.png" if path is None else Path(path)
    fig = learning_curve_figure(run_dir, title=title, optimum=optimum, window=window)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    return path

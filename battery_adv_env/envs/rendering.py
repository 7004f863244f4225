"""Off-screen frames of `BatteryStorageEnv` drawn with matplotlib's Agg canvas.

`episode_figure` draws one frame as a `matplotlib.figure.Figure` (for tests and
notebooks); `render_frame` turns it into the ``rgb_array`` image. The x-axis is
fixed for the whole episode: it runs from step 0 to ``T + H - 1``, the end of
the last look-ahead window, so that frames of one episode line up in a video.
The look-ahead window ``[t, t + H)`` the controller plans on is shaded in both
panels, and the steps after the episode's end ``T`` are greyed.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = ["LOOKAHEAD_LABEL", "episode_figure", "render_frame", "render_units"]

#: Label of the shaded look-ahead span (one per panel; only the top one is in the legend).
LOOKAHEAD_LABEL = "look-ahead window [t, t+H)"

_FORECAST_COLOR = "tab:red"


def _demand_panel(
    ax: Axes, real_demand: np.ndarray, forecast: np.ndarray, t: int, unit: str
) -> None:
    """Plot the real demand over the whole data and the forecast over ``[t, t + H)``."""
    steps = np.arange(real_demand.shape[0])
    for j in range(real_demand.shape[1]):
        ax.plot(
            steps, real_demand[:, j], color="0.55", lw=1.0, label="real demand" if j == 0 else None
        )
    ahead = t + np.arange(forecast.shape[0])
    for j in range(forecast.shape[1]):
        ax.plot(
            ahead,
            forecast[:, j],
            color=_FORECAST_COLOR,
            ls="--",
            lw=1.2,
            label="forecast at t" if j == 0 else None,
        )
    ax.set_ylabel(f"demand S [{unit}]")


def _battery_panel(
    ax: Axes,
    states: np.ndarray,
    actions: np.ndarray,
    limits: np.ndarray,
    unit: str,
    time_unit: str,
) -> None:
    """Plot the states ``x_0 .. x_t``, the actions ``u_0 .. u_{t-1}`` and the finite limits."""
    for i in range(states.shape[1]):
        ax.plot(
            np.arange(states.shape[0]),
            states[:, i],
            color="tab:blue",
            marker=".",
            ms=3,
            label="state x" if i == 0 else None,
        )
    if actions.shape[0]:
        edges = np.arange(actions.shape[0] + 1)  # u_k holds over [k, k + 1)
        for i in range(actions.shape[1]):
            ax.stairs(
                actions[:, i],
                edges,
                baseline=None,
                color="tab:green",
                label="action u" if i == 0 else None,
            )
    for k, limit in enumerate(limits[np.isfinite(limits)]):
        ax.axhline(
            limit, color="tab:green", lw=0.6, ls=":", label="power limits" if k == 0 else None
        )
    ax.set_xlabel(f"time t [{time_unit}]")
    ax.set_ylabel(f"x, u [{unit}]")


def _time_marks(ax: Axes, t: int, H: int, T: int, right: int, *, legend: bool) -> None:
    """Shade the look-ahead window and the steps after ``T``; mark ``t`` and ``T``; set the x-axis.

    ``legend``: label the grey area after the episode (the top panel only).
    """
    ax.axvspan(t, t + H, color=_FORECAST_COLOR, alpha=0.1, lw=0, label=LOOKAHEAD_LABEL, zorder=0)
    if right > T:
        ax.axvspan(
            T,
            right,
            color="0.85",
            alpha=0.5,
            lw=0,
            zorder=0,
            label="after the episode" if legend else None,
        )
    ax.axvline(t, color="k", lw=0.6)
    ax.axvline(T, color="0.3", lw=0.6, ls=":")
    ax.set_xlim(0, right)
    ax.grid(True, lw=0.3, alpha=0.5)


def _legend(fig: Figure, top: Axes, bottom: Axes) -> None:
    """Draw one legend of both panels above them, outside the axes, so it never covers data."""
    handles, labels = top.get_legend_handles_labels()
    more, more_labels = bottom.get_legend_handles_labels()
    for handle, label in zip(more, more_labels, strict=True):
        if label not in labels:
            handles.append(handle)
            labels.append(label)
    fig.legend(
        handles,
        labels,
        loc="upper center",
        bbox_to_anchor=(0.5, 0.955),
        fontsize="x-small",
        ncols=4,
        frameon=False,
    )


def render_units(label: str) -> dict[str, Any]:
    """Return the frame's axis units of a demand source's label: hours and GW for PJM demand.

    Example:
        >>> render_units("pjm:AEP"), render_units("arima")
        ({'time_unit': 'h', 'demand_unit': 'GW'}, {})
    """
    if str(label).startswith("pjm"):
        return {"time_unit": "h", "demand_unit": "GW"}
    return {}


def episode_figure(
    *,
    real_demand: np.ndarray,
    forecast: np.ndarray,
    states: np.ndarray,
    actions: np.ndarray,
    t: int,
    episode_length: int,
    u_min: np.ndarray,
    u_max: np.ndarray,
    width: int = 640,
    height: int = 480,
    time_unit: str = "step",
    demand_unit: str = "data units",
) -> Figure:
    """Return the frame at step ``t`` as a figure with two panels sharing the time axis.

    Top: the real demand (the episode and its forecast tail) and the current
    forecast ``S_t .. S_{t+H-1}``. Bottom: the states ``x_0 .. x_t``, the
    actions ``u_0 .. u_{t-1}`` (each held over its step) and the finite power
    limits. Both panels: x-limits ``[0, T + H - 1]`` (``H`` the forecast's
    length), a shaded span over the look-ahead window ``[t, t + H)`` labelled
    `LOOKAHEAD_LABEL`, a solid line at ``t`` and a grey area after ``T``.
    Uses ``matplotlib.figure.Figure`` (no pyplot, no global state).

    Args:
        real_demand: shape ``(T + H - 1, p)``.
        forecast: shape ``(H, p)``.
        states: shape ``(t + 1, n)``.
        actions: shape ``(t, m)``.
        t: current step.
        episode_length: ``T``.
        u_min: lower power limits, shape ``(m,)``.
        u_max: upper power limits, shape ``(m,)``.
        width: figure width in pixels (at 100 dpi).
        height: figure height in pixels.
        time_unit: unit of one step on the x-axis label, e.g. ``"h"``.
        demand_unit: unit of the demand, states and actions on the y labels, e.g. ``"GW"``.

    Returns:
        The figure; ``fig.axes`` is ``[demand panel, battery panel]``.

    Example:
        >>> import numpy as np
        >>> fig = episode_figure(
        ...     real_demand=np.ones((5, 1)), forecast=np.ones((3, 1)),
        ...     states=np.zeros((2, 1)), actions=np.ones((1, 1)), t=1,
        ...     episode_length=3, u_min=np.zeros(1), u_max=np.full(1, 2.0),
        ... )
        >>> [tuple(map(float, ax.get_xlim())) for ax in fig.axes]
        [(0.0, 5.0), (0.0, 5.0)]
    """
    from matplotlib.figure import Figure

    dpi = 100
    fig = Figure(figsize=(width / dpi, height / dpi), dpi=dpi)
    top, bottom = fig.subplots(2, 1, sharex=True)
    H = forecast.shape[0]
    _demand_panel(top, real_demand, forecast, t, demand_unit)
    limits = np.concatenate([np.ravel(u_min), np.ravel(u_max)]).astype(float)
    _battery_panel(bottom, states, actions, limits, demand_unit, time_unit)
    right = max(episode_length + H - 1, episode_length, 1)
    for k, ax in enumerate((top, bottom)):
        _time_marks(ax, t, H, episode_length, right, legend=k == 0)
    _legend(fig, top, bottom)
    fig.suptitle(
        f"step t = {t} of T = {episode_length}, look-ahead H = {H}", fontsize="medium", y=0.995
    )
    fig.subplots_adjust(left=0.1, right=0.97, top=0.84, bottom=0.1, hspace=0.12)
    return fig


def render_frame(
    *,
    real_demand: np.ndarray,
    forecast: np.ndarray,
    states: np.ndarray,
    actions: np.ndarray,
    t: int,
    episode_length: int,
    u_min: np.ndarray,
    u_max: np.ndarray,
    width: int = 640,
    height: int = 480,
    time_unit: str = "step",
    demand_unit: str = "data units",
) -> np.ndarray:
    """Return `episode_figure` (same arguments) as an RGB image, shape ``(height, width, 3)``.

    Draws on an Agg canvas: no display and no global pyplot state.

    Returns:
        The frame, dtype uint8.

    Example:
        >>> import numpy as np
        >>> frame = render_frame(
        ...     real_demand=np.ones((5, 1)), forecast=np.ones((3, 1)),
        ...     states=np.zeros((2, 1)), actions=np.ones((1, 1)), t=1,
        ...     episode_length=3, u_min=np.zeros(1), u_max=np.full(1, 2.0),
        ... )
        >>> frame.shape, frame.dtype.name
        ((480, 640, 3), 'uint8')
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    fig = episode_figure(
        real_demand=real_demand,
        forecast=forecast,
        states=states,
        actions=actions,
        t=t,
        episode_length=episode_length,
        u_min=u_min,
        u_max=u_max,
        width=width,
        height=height,
        time_unit=time_unit,
        demand_unit=demand_unit,
    )
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    return np.array(canvas.buffer_rgba(), dtype=np.uint8)[..., :3].copy()

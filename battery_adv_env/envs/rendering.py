"""Off-screen frames of `BatteryStorageEnv` drawn with matplotlib's Agg canvas."""

from __future__ import annotations

import numpy as np

__all__ = ["render_frame"]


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
) -> np.ndarray:
    """Return an RGB image of the episode so far, shape ``(height, width, 3)``, uint8.

    The top panel shows the real demand (episode and forecast tail) and the
    current forecast window starting at ``t``; the bottom panel the states
    ``x_0 .. x_t`` and the actions ``u_0 .. u_{t-1}`` with the finite power limits.
    Uses ``matplotlib.figure.Figure`` on an Agg canvas: no display and no
    global pyplot state.

    Args:
        real_demand: shape ``(T + H - 1, p)``.
        forecast: shape ``(H, p)``.
        states: shape ``(t + 1, n)``.
        actions: shape ``(t, m)``.
        t: current step.
        episode_length: ``T``.
        u_min: lower power limits, shape ``(m,)``.
        u_max: upper power limits, shape ``(m,)``.
        width: image width in pixels.
        height: image height in pixels.

    Returns:
        The frame, shape ``(height, width, 3)``, dtype uint8.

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
    from matplotlib.figure import Figure

    dpi = 100
    fig = Figure(figsize=(width / dpi, height / dpi), dpi=dpi)
    canvas = FigureCanvasAgg(fig)
    top, bottom = fig.subplots(2, 1, sharex=True)

    steps = np.arange(real_demand.shape[0])
    for j in range(real_demand.shape[1]):
        top.plot(
            steps, real_demand[:, j], color="0.6", lw=1.0, label="real demand" if j == 0 else None
        )
    ahead = t + np.arange(forecast.shape[0])
    for j in range(forecast.shape[1]):
        top.plot(
            ahead,
            forecast[:, j],
            color="tab:red",
            ls="--",
            lw=1.2,
            label="forecast" if j == 0 else None,
        )
    for ax in (top, bottom):
        ax.axvline(t, color="k", lw=0.6)
        ax.axvline(episode_length, color="0.3", lw=0.6, ls=":")
    top.set_ylabel("demand S")
    top.legend(loc="upper right", fontsize="small")
    top.set_title(f"t = {t} / {episode_length}", fontsize="medium")

    for i in range(states.shape[1]):
        bottom.plot(
            np.arange(states.shape[0]),
            states[:, i],
            color="tab:blue",
            marker=".",
            label="state x" if i == 0 else None,
        )
    for i in range(actions.shape[1]):
        if actions.shape[0]:
            bottom.step(
                np.arange(actions.shape[0]),
                actions[:, i],
                where="post",
                color="tab:green",
                label="action u" if i == 0 else None,
            )
    for limit in np.concatenate([u_min, u_max]):
        if np.isfinite(limit):
            bottom.axhline(limit, color="tab:green", lw=0.6, ls=":")
    bottom.set_xlabel("step")
    bottom.legend(loc="upper right", fontsize="small")
    fig.subplots_adjust(left=0.1, right=0.97, top=0.93, bottom=0.1, hspace=0.12)

    canvas.draw()
    return np.array(canvas.buffer_rgba(), dtype=np.uint8)[..., :3].copy()

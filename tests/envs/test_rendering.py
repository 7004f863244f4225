"""The rgb_array frame of BatteryStorageEnv: whole-episode time axis, look-ahead span, labels."""

import numpy as np
import pytest
from matplotlib.lines import Line2D

from battery_adv_env.envs import BatteryStorageEnv
from battery_adv_env.envs.rendering import LOOKAHEAD_LABEL, episode_figure, render_frame

T, H = 12, 5


def frame_args(t, *, p=1, seed=0):
    rng = np.random.default_rng(seed)
    return {
        "real_demand": 10.0 + rng.normal(size=(T + H - 1, p)),
        "forecast": 10.0 + rng.normal(size=(H, p)),
        "states": rng.normal(size=(t + 1, 1)),
        "actions": rng.normal(size=(t, 1)),
        "t": t,
        "episode_length": T,
        "u_min": np.array([-2.0]),
        "u_max": np.array([np.inf]),
    }


def x_extent(patch):
    """The data x-range of a span (its path in the patch transform: x in data coordinates)."""
    xy = patch.get_patch_transform().transform(patch.get_path().vertices)
    return float(xy[:, 0].min()), float(xy[:, 0].max())


def spans(ax, label):
    return [a for a in ax.patches if a.get_label() == label]


@pytest.mark.parametrize("t", [0, 1, 7, T - 1, T])
def test_time_axis_covers_the_whole_episode_at_every_step(t):
    fig = episode_figure(**frame_args(t))
    assert len(fig.axes) == 2
    for ax in fig.axes:
        left, right = ax.get_xlim()
        assert left == 0.0
        # the episode 0 .. T and the last look-ahead window, which ends at T + H - 1
        assert right == T + H - 1
        assert right >= T


@pytest.mark.parametrize("t", [0, 4, T - 1])
def test_lookahead_window_is_shaded_over_t_to_t_plus_h(t):
    fig = episode_figure(**frame_args(t))
    for ax in fig.axes:
        (span,) = spans(ax, LOOKAHEAD_LABEL)
        assert x_extent(span) == (t, t + H)
    top_labels = fig.axes[0].get_legend_handles_labels()[1]
    assert LOOKAHEAD_LABEL in top_labels


def test_after_the_episode_is_greyed():
    fig = episode_figure(**frame_args(3))
    (grey,) = spans(fig.axes[0], "after the episode")
    assert x_extent(grey) == (T, T + H - 1)


def test_axis_labels_and_units():
    fig = episode_figure(**frame_args(3), time_unit="h", demand_unit="GW")
    top, bottom = fig.axes
    assert bottom.get_xlabel() == "time t [h]"
    assert top.get_ylabel() == "demand S [GW]"
    assert bottom.get_ylabel() == "x, u [GW]"
    default = episode_figure(**frame_args(3))
    assert default.axes[1].get_xlabel() == "time t [step]"
    assert "H = 5" in default.get_suptitle()


def test_plotted_data_matches_the_inputs():
    args = frame_args(6, p=2)
    fig = episode_figure(**args)
    top, bottom = fig.axes
    lines = {ln.get_label(): ln for ln in top.get_lines() if isinstance(ln, Line2D)}
    np.testing.assert_array_equal(lines["forecast at t"].get_xdata(), 6 + np.arange(H))
    np.testing.assert_array_equal(lines["forecast at t"].get_ydata(), args["forecast"][:, 0])
    np.testing.assert_array_equal(lines["real demand"].get_xdata(), np.arange(T + H - 1))
    state = next(ln for ln in bottom.get_lines() if ln.get_label() == "state x")
    np.testing.assert_array_equal(state.get_xdata(), np.arange(7))
    # only the finite power limit is drawn (u_max is inf)
    (limit,) = [ln for ln in bottom.get_lines() if ln.get_label() == "power limits"]
    np.testing.assert_array_equal(limit.get_ydata(), [-2.0, -2.0])


def test_env_frame_is_the_frame_of_its_observations():
    """The env draws its real demand, its current forecast, the states and the actions applied."""
    demand = 10.0 + np.sin(np.arange(40) / 3.0)
    env = BatteryStorageEnv(
        demand=demand, episode_length=T, forecast_horizon=H, render_mode="rgb_array"
    )
    obs, _ = env.reset(seed=0)
    states, actions = [obs["state"]], []
    for k in range(4):
        u = np.array([0.5 * k])
        obs, *_ = env.step(u)
        states.append(obs["state"])
        actions.append(u)
    frame = env.render()
    assert frame.shape == (480, 640, 3)
    assert frame.dtype == np.uint8
    expected = render_frame(
        real_demand=np.asarray(env.real_demand),
        forecast=obs["forecast"],
        states=np.array(states),
        actions=np.array(actions),
        t=4,
        episode_length=T,
        u_min=np.asarray(env.u_min),
        u_max=np.asarray(env.u_max),
    )
    np.testing.assert_array_equal(frame, expected)


def test_the_legend_covers_no_axes():
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    fig = episode_figure(**frame_args(4))
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    renderer = canvas.get_renderer()
    (legend,) = fig.legends
    box = legend.get_window_extent(renderer)
    for ax in fig.axes:
        assert ax.get_legend() is None
        assert not box.overlaps(ax.get_window_extent(renderer))
    labels = [text.get_text() for text in legend.get_texts()]
    assert LOOKAHEAD_LABEL in labels
    assert labels.count(LOOKAHEAD_LABEL) == 1

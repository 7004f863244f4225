import numpy as np
import pandas as pd
import pytest

from battery_adv_env.evaluation.evaluate import evaluate
from battery_adv_env.evaluation.settings import RunSettings
from battery_adv_env.evaluation.stats import summarize
from battery_adv_env.studies.panels import FigureFrame
from battery_adv_env.studies.paper.figures import (
    constraint_figure,
    cost_figure,
    draw_constraint_figure,
    draw_cost_figure,
)
from battery_adv_env.studies.paper.protocol import arima_set

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def frame():
    data = arima_set([1, 2, 3])
    lqr = evaluate(
        data,
        attacks=["cost", "random"],
        deltas=[0.3, 3.0],
        run_settings=RunSettings(keep_arrays=True),
    )
    mpc = evaluate(
        data,
        attacks=["random", "cost", "max_u"],
        deltas=[0.3, 3.0],
        controller="mpc",
        controller_options={"u_min": 1.0, "u_max": 5.0},
        run_settings=RunSettings(keep_arrays=True),
    )
    return pd.concat([lqr, mpc], ignore_index=True)


def _is_png(path, min_bytes=20_000):
    data = path.read_bytes()
    return data[:8] == PNG and len(data) > min_bytes


def test_figures_are_written_and_not_empty(frame, tmp_path):
    summary = summarize(frame, n_boot=20)
    fig2 = cost_figure(frame, tmp_path / "a" / "fig2.png", FigureFrame(summary=summary))
    fig3 = constraint_figure(
        frame,
        tmp_path / "fig3.png",
        FigureFrame(
            summary=summary, u_bounds={"arima": (1.0, 5.0)}, times={"arima": np.arange(50) * 2}
        ),
    )
    assert fig2 == tmp_path / "a" / "fig2.png"
    assert _is_png(fig2)
    assert _is_png(fig3)


@pytest.mark.parametrize("draw", [cost_figure, constraint_figure])
def test_bad_inputs(frame, tmp_path, draw):
    with pytest.raises(TypeError, match="DataFrame"):
        draw([1, 2], tmp_path / "x.png")
    with pytest.raises(ValueError, match="keep_arrays"):
        draw(frame.drop(columns=["forecast", "u"]), tmp_path / "x.png")
    with pytest.raises(ValueError, match="no rows"):
        draw(frame.assign(controller="other"), tmp_path / "x.png")


# -- readability: units, legends and notes off the data, zero-spread boxes -----------------
HOURS = {"arima": np.arange(50)}


@pytest.fixture(scope="module")
def drawn(frame):
    summary = summarize(frame, n_boot=20)
    figs = [
        draw_cost_figure(frame, FigureFrame(summary=summary)),
        draw_constraint_figure(frame, FigureFrame(summary=summary, u_bounds={"arima": (1.0, 5.0)})),
        draw_cost_figure(frame, FigureFrame(summary=summary, times=HOURS)),
    ]
    for fig in figs:
        fig.canvas.draw()
    return figs


def _time_axes(fig):
    titles = ("time series", "control u")
    return [ax for ax in fig.axes if any(t in ax.get_title() for t in titles)]


def test_time_axes_are_labelled_with_units(drawn):
    for fig in drawn:
        axes = _time_axes(fig)
        assert axes
        for ax in axes:
            assert ax.get_xlabel().endswith("(hours)")
            assert ax.get_ylabel().endswith("[a.u.]")  # the ARIMA series are unitless
        for ax in set(fig.axes) - set(axes):
            assert "[" in ax.get_ylabel()
            assert ax.get_ylabel().endswith("]")
            assert ax.get_xlabel().startswith("attack budget")


def test_pjm_axes_are_in_gw_over_dates():
    rng = np.random.default_rng(0)
    demand = 18.0 + rng.normal(size=(3, 24))
    df = evaluate(demand, deltas=[2.0], dataset="pjm", run_settings=RunSettings(keep_arrays=True))
    times = {"pjm": pd.date_range("2015-01-10", periods=24, freq="h")}
    fig = draw_cost_figure(df, FigureFrame(times=times))
    fig.canvas.draw()
    (ax,) = _time_axes(fig)
    assert ax.get_ylabel() == "demand S [GW]"
    assert ax.get_xlabel().startswith("date")
    assert fig.axes[-1].get_ylabel() == "cost J [GW²]"


def _data_points(fig):
    """Every plotted vertex (lines, markers, box patches) in display coordinates."""
    points = []
    for ax in fig.axes:
        for line in ax.get_lines():
            xy = np.asarray(line.get_xydata(), dtype=float)
            if xy.size:
                points.append(line.get_transform().transform(xy))
        for patch in ax.patches:
            points.append(patch.get_transform().transform(patch.get_path().vertices))
    pts = np.concatenate(points)
    return pts[np.all(np.isfinite(pts), axis=1)]


def _overlaps(bbox, pts):
    inside = (
        (pts[:, 0] >= bbox.x0)
        & (pts[:, 0] <= bbox.x1)
        & (pts[:, 1] >= bbox.y0)
        & (pts[:, 1] <= bbox.y1)
    )
    return int(inside.sum())


def test_legends_and_p_values_do_not_cover_data(drawn):
    for fig in drawn:
        renderer = fig.canvas.get_renderer()
        pts = _data_points(fig)
        assert len(pts) > 300
        assert len(fig.legends) == 1
        assert all(ax.get_legend() is None for ax in fig.axes)
        boxes = [fig.legends[0].get_window_extent(renderer)]
        notes = [t for ax in fig.axes for t in ax.texts if t.get_gid() == "p_value"]
        assert notes  # the summary has p-values for the targeted attacks
        boxes += [t.get_window_extent(renderer) for t in notes]
        for bbox in boxes:
            assert bbox.width > 0
            assert bbox.height > 0
            assert _overlaps(bbox, pts) == 0


def test_zero_spread_boxes_stay_visible(tmp_path):
    same = np.tile(arima_set([1]).values, (3, 1))  # three identical series: every box is flat
    df = evaluate(
        same, attacks=["cost"], deltas=[1.0], run_settings=RunSettings(keep_arrays=True)
    )  # deterministic
    fig = draw_cost_figure(df)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    ax = fig.axes[-1]
    for patch in ax.patches:  # the boxes themselves have no height
        corners = patch.get_transform().transform(patch.get_path().vertices)
        assert np.ptp(corners[:, 1]) < 1e-6
    markers = [line for line in ax.get_lines() if line.get_gid() == "zero_spread"]
    assert len(markers) == len(ax.patches) == 2
    for marker in markers:
        extent = marker.get_window_extent(renderer)
        assert extent.width > 3
        assert extent.height > 3
        assert marker.get_visible()
        assert marker.get_marker() == "D"


def test_spread_boxes_get_no_marker(drawn):
    ax = drawn[0].axes[-1]  # Fig. 2's cost boxes: original, cost, random at two budgets
    markers = [line for line in ax.get_lines() if line.get_gid() == "zero_spread"]
    width = 0.8 / 3
    original_at = [i - width for i in range(2)]  # three different ARIMA series: a real spread
    xs = [float(line.get_xdata()[0]) for line in markers]
    assert not any(np.isclose(x, o) for x in xs for o in original_at)
    assert len(markers) < len(ax.patches) == 6

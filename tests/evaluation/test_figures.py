import numpy as np
import pandas as pd
import pytest

from battery_adv_env.evaluation import arima_set
from battery_adv_env.evaluation.evaluate import evaluate
from battery_adv_env.evaluation.figures import constraint_figure, cost_figure
from battery_adv_env.evaluation.stats import summarize

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def frame():
    data = arima_set([1, 2, 3])
    lqr = evaluate(data, attacks=["cost", "random"], deltas=[0.3, 3.0], keep_arrays=True)
    mpc = evaluate(
        data,
        attacks=["random", "cost"],
        deltas=[0.3, 3.0],
        controller="mpc",
        controller_options={"u_min": 1.0, "u_max": 5.0},
        keep_arrays=True,
    )
    return pd.concat([lqr, mpc], ignore_index=True)


def _is_png(path, min_bytes=20_000):
    data = path.read_bytes()
    return data[:8] == PNG and len(data) > min_bytes


def test_figures_are_written_and_not_empty(frame, tmp_path):
    summary = summarize(frame, n_boot=20)
    fig2 = cost_figure(frame, tmp_path / "a" / "fig2.png", summary=summary)
    fig3 = constraint_figure(
        frame,
        tmp_path / "fig3.png",
        summary=summary,
        u_bounds={"arima": (1.0, 5.0)},
        times={"arima": np.arange(50) * 2},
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

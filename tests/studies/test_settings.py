"""The studies' frozen bundles: `RobustnessSettings` and the figures' `FigureFrame`."""

import pandas as pd
import pytest

from battery_adv_env.studies.panels import FigureFrame, check_view
from battery_adv_env.studies.robustness.report import report_robustness
from battery_adv_env.studies.robustness.settings import FALSE_ALARM_RATE, RobustnessSettings


@pytest.mark.parametrize(
    ("fields", "error", "match"),
    [
        (
            {"datasets": "arima"},
            TypeError,
            r"`datasets` must be a sequence of strings, got 'arima'",
        ),
        ({"datasets": ("nope",)}, ValueError, r"`datasets` must be among .*, got \['nope'\]"),
        ({"datasets": ()}, ValueError, r"`datasets` must be among .*, got \[\]"),
        ({"held_out": -1}, ValueError, r"`held_out` must be >= 0, got -1"),
        ({"held_out": 2.0}, TypeError, r"`held_out` must be an integer, got 2.0"),
        ({"attacks": "cost"}, TypeError, r"`attacks` must be a sequence of strings, got 'cost'"),
        ({"steps": 0}, ValueError, r"`steps` must be >= 1, got 0"),
        ({"seed": -2}, ValueError, r"`seed` must be >= 0, got -2"),
        ({"false_alarm_rate": 1.5}, ValueError, r"`false_alarm_rate` must be in \(0, 1\), got 1.5"),
        ({"false_alarm_rate": "5%"}, TypeError, r"`false_alarm_rate` must be a real number"),
        ({"budgets": [1.0]}, TypeError, r"`budgets` must be a mapping or None, got \[1.0\]"),
        ({"budgets": {"arima": [-1.0]}}, ValueError, r"`budgets` must be >= 0, got -1.0"),
        ({"learned_model": 3}, TypeError, r"`learned_model` must be a path or None, got 3"),
        ({"closed_loop": "yes"}, TypeError, r"`closed_loop` must be a bool, got 'yes'"),
        ({"progress": 0}, TypeError, r"`progress` must be a bool, got 0"),
    ],
)
def test_robustness_settings_name_the_bad_field(fields, error, match):
    with pytest.raises(error, match=match):
        RobustnessSettings(**fields)


def test_robustness_settings_defaults_and_budgets():
    settings = RobustnessSettings()
    assert settings.datasets == ("pjm", "arima")
    assert settings.false_alarm_rate == FALSE_ALARM_RATE
    assert settings.protocol("pjm").deltas == (2.0, 7.0, 20.0)
    custom = RobustnessSettings(budgets={"arima": [0.5]})
    assert custom.protocol("arima").deltas == (0.5,)
    assert custom.protocol("pjm").deltas == (2.0, 7.0, 20.0)
    assert RobustnessSettings(attacks=("cost", "learned")).attacks_run() == (
        ["cost"],
        [("learned", "no learned_model given")],
    )
    with pytest.raises(TypeError, match="`settings` must be a RobustnessSettings"):
        report_robustness({"datasets": ["arima"]})


@pytest.mark.parametrize(
    ("fields", "error", "match"),
    [
        ({"summary": [1]}, TypeError, r"`summary` must be a DataFrame or None"),
        ({"example": -1}, ValueError, r"`example` must be >= 0, got -1"),
        ({"example": 0.5}, TypeError, r"`example` must be an integer, got 0.5"),
        (
            {"times": [1, 2]},
            TypeError,
            r"`times` must be a mapping by dataset or None, got \[1, 2\]",
        ),
        ({"datasets": "pjm"}, TypeError, r"`datasets` must be a sequence of strings, got 'pjm'"),
        ({"setting": "both"}, ValueError, r"`setting` must be one of .*, got 'both'"),
        ({"u_bounds": {"arima": (5.0, 1.0)}}, ValueError, r"`u_bounds` must map .* lo <= hi"),
    ],
)
def test_figure_frame_names_the_bad_field(fields, error, match):
    with pytest.raises(error, match=match):
        FigureFrame(**fields)


def test_figure_frame_datasets_and_check():
    part = pd.DataFrame({"dataset": ["pjm", "arima", "pjm"]})
    assert FigureFrame().datasets_of(part) == ["pjm", "arima"]
    assert FigureFrame(datasets=["arima"]).datasets_of(part) == ["arima"]
    assert check_view(None) == FigureFrame()
    with pytest.raises(TypeError, match="`view` must be a FigureFrame or None"):
        check_view({"example": 1})

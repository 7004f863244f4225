"""BatteryStorageEnv's bad constructor arguments, reset options and windows."""

import numpy as np
import pandas as pd
import pytest

from battery_adv_env import InputDrivenSystem
from battery_adv_env.envs import BatteryStorageEnv

# -- bad arguments -----------------------------------------------------------------------------

SHORT = np.zeros(10)


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"system": "paper"}, TypeError, r"`system` must be an InputDrivenSystem, got str"),
        ({"episode_length": 0}, ValueError, r"`episode_length` must be >= 1, got 0"),
        ({"episode_length": 2.5}, TypeError, r"`episode_length` must be an integer, got 2.5"),
        ({"forecast_horizon": -1}, ValueError, r"`forecast_horizon` must be >= 1, got -1"),
        ({"x0": [1.0, 2.0]}, ValueError, r"`x0` must have shape \(1,\), got shape \(2,\)"),
        ({"x0": [np.inf]}, ValueError, r"`x0` must be finite"),
        (
            {"u_min": 3.0, "u_max": 1.0},
            ValueError,
            r"`u_min` must be <= `u_max`, got \[3.0\] and \[1.0\]",
        ),
        ({"u_min": np.inf}, ValueError, r"`u_min` must not be NaN or inf, got \[inf\]"),
        ({"u_max": -np.inf}, ValueError, r"`u_max` must not be NaN or -inf, got \[-inf\]"),
        ({"u_max": np.nan}, ValueError, r"`u_max` must not be NaN or -inf, got \[nan\]"),
        (
            {"u_min": [0.0, 1.0]},
            ValueError,
            r"`u_min` must be a number or have shape \(1,\), got shape \(2,\)",
        ),
        (
            {"u_max": "high"},
            TypeError,
            r"`u_max` must be a number or an array of shape \(1,\), got 'high'",
        ),
        ({"x_min": 1.0, "x_max": 0.0}, ValueError, r"`x_min` must be <= `x_max`"),
        ({"energy_budget": -1.0}, ValueError, r"`energy_budget` must be >= 0, got -1.0"),
        ({"energy_budget": "lots"}, TypeError, r"`energy_budget` must be a real number"),
        (
            {"render_mode": "human"},
            ValueError,
            r"`render_mode` must be None or 'rgb_array', got 'human'",
        ),
        (
            {"demand": "weather"},
            ValueError,
            r"`demand` must be 'pjm', 'pjm:<REGION>' or 'arima', got 'weather'",
        ),
        ({"demand": "arima:AEP"}, ValueError, r"`demand` 'arima' takes no region"),
        ({"demand": "arima", "region": "AEP"}, ValueError, r"`demand` 'arima' takes no region"),
        (
            {"demand": "pjm:AEP", "region": "DOM"},
            ValueError,
            r"`region` 'DOM' contradicts `demand` 'pjm:AEP'",
        ),
        ({"demand": "pjm", "region": 3}, TypeError, r"`region` must be a string or None, got 3"),
        ({"demand": SHORT, "region": "AEP"}, ValueError, r"`region` applies to demand 'pjm' only"),
        (
            {"demand": np.zeros(3)},
            ValueError,
            r"`demand` must have at least episode_length=4 rows, got 3",
        ),
        (
            {"demand": np.zeros((10, 2))},
            ValueError,
            r"`demand` must have shape \(T, 1\), got shape \(10, 2\)",
        ),
        ({"demand": np.array([1.0, np.nan] * 5)}, ValueError, r"`demand` must be finite"),
        ({"demand": 5.0}, TypeError, r"`demand` must be 'pjm', 'pjm:<REGION>', 'arima', an array"),
        ({"demand": pd.Series(["a"] * 10)}, TypeError, r"`demand` must hold numbers"),
        (
            {"demand": pd.Series([1.0] * 10, index=[0] * 10)},
            ValueError,
            r"`demand` must have a unique index",
        ),
        (
            {"demand": pd.DataFrame(np.zeros((10, 3)))},
            ValueError,
            r"`demand` must have 1 column\(s\), got shape \(10, 3\)",
        ),
        ({"demand": pd.Series([1.0, np.nan] * 5)}, ValueError, r"`demand` must be finite"),
    ],
)
def test_bad_constructor_arguments_raise(kwargs, error, match):
    kwargs = {"demand": SHORT, "episode_length": 4, **kwargs}
    with pytest.raises(error, match=match):
        BatteryStorageEnv(**kwargs)


def test_named_datasets_need_scalar_demand():
    system = InputDrivenSystem(1.0, -1.0, [[1.0, 1.0]], 1.0, 1.0)
    for name in ("arima", "pjm"):
        with pytest.raises(
            ValueError, match=rf"`demand` '{name}' is scalar: the system must have p == 1, got p=2"
        ):
            BatteryStorageEnv(system=system, demand=name)


@pytest.mark.parametrize(
    ("options", "error", "match"),
    [
        ("window", TypeError, r"`options` must be a dict or None, got str"),
        (
            {"start": 3},
            ValueError,
            r"`options` accepts the keys \['window', 'x0'\], got unknown \['start'\]",
        ),
        ({"window": 7}, ValueError, r"position 0 .. 6\), got 7"),
        ({"window": -1}, ValueError, r"position 0 .. 6\), got -1"),
        (
            {"window": 1.5},
            TypeError,
            r"`options\['window'\]` must be an integer offset for array demand",
        ),
        ({"window": True}, TypeError, r"`options\['window'\]` must be an integer offset"),
        ({"x0": [1.0, 2.0]}, ValueError, r"`x0` must have shape \(1,\)"),
    ],
)
def test_bad_reset_options_raise(options, error, match):
    env = BatteryStorageEnv(demand=SHORT, episode_length=4)
    with pytest.raises(error, match=match):
        env.reset(seed=0, options=options)


@pytest.mark.parametrize(
    ("window", "error", "match"),
    [
        (
            "2015-02-01",
            ValueError,
            r"`options\['window'\]` '2015-02-01' is not in the demand's index",
        ),
        ("not a date", TypeError, r"must be an integer position or a timestamp, got 'not a date'"),
        (
            "2015-01-01 20:00",
            ValueError,
            r"position 0 .. 14\), got '2015-01-01 20:00' \(position 20\)",
        ),
    ],
)
def test_bad_timestamp_windows_raise(window, error, match):
    series = pd.Series(np.ones(24), index=pd.date_range("2015-01-01", periods=24, freq="h"))
    env = BatteryStorageEnv(demand=series, episode_length=10)
    with pytest.raises(error, match=match):
        env.reset(seed=0, options={"window": window})


def test_bad_label_window_raises():
    frame = pd.Series(np.ones(6), index=list("abcdef"))
    env = BatteryStorageEnv(demand=frame, episode_length=3)
    with pytest.raises(ValueError, match=r"`options\['window'\]` 'z' is not in the demand's index"):
        env.reset(seed=0, options={"window": "z"})

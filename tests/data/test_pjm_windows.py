"""`pjm_window`, `paper_pjm_windows` and `flag_outliers` on small series."""

import datetime as dt

import numpy as np
import pandas as pd
import pytest

from battery_adv_env.data import (
    flag_outliers,
    paper_pjm_windows,
    pjm_window,
)

# ---------------------------------------------------------------- windows and flags


@pytest.fixture
def hourly():
    idx = pd.date_range("2015-01-01", periods=100, freq="h")
    return pd.Series(np.arange(100.0), index=idx)


def test_pjm_window_positions_and_timestamps(hourly):
    expected = np.arange(10.0, 15.0)
    for start in [
        10,
        np.int64(10),
        "2015-01-01 10:00",
        pd.Timestamp("2015-01-01 10:00"),
        dt.datetime(2015, 1, 1, 10),
        np.datetime64("2015-01-01T10:00"),
    ]:
        out = pjm_window(hourly, start, 5)
        assert np.array_equal(out, expected)
    out[:] = -1
    assert hourly.iloc[10] == 10.0
    assert np.array_equal(pjm_window(hourly, 95, 5), np.arange(95.0, 100.0))


@pytest.mark.parametrize(
    ("start", "hours", "exc", "match"),
    [
        (0, 0, ValueError, r"`hours` must be >= 1, got 0"),
        (0, 2.0, TypeError, r"`hours` must be an integer, got 2.0"),
        (-1, 5, ValueError, r"`start` must be >= 0 when it is a position, got -1"),
        (
            96,
            5,
            ValueError,
            r"window of `hours`=5 from `start`=96 \(position 96\) runs past the end of "
            r"`series` \(length 100\)",
        ),
        (
            "2016-01-01",
            5,
            ValueError,
            r"`start` '2016-01-01' is not in `series` "
            r"\(it covers 2015-01-01 00:00:00 to 2015-01-05 03:00:00\)",
        ),
        ("2015-01-01 10:30", 5, ValueError, r"`start` '2015-01-01 10:30' is not in `series`"),
        ("not a date", 5, ValueError, r"`start` must be a valid timestamp, got 'not a date'"),
        (True, 5, TypeError, r"`start` must be a timestamp or an integer position, got True"),
        (1.5, 5, TypeError, r"`start` must be a timestamp or an integer position, got 1.5"),
    ],
)
def test_pjm_window_bad_arguments(hourly, start, hours, exc, match):
    with pytest.raises(exc, match=match):
        pjm_window(hourly, start, hours)


def test_pjm_window_bad_series(hourly):
    with pytest.raises(TypeError, match=r"`series` must be a pandas Series, got ndarray"):
        pjm_window(hourly.to_numpy(), 0, 5)
    gappy = hourly.drop(hourly.index[3])
    with pytest.raises(ValueError, match=r"`series` must be on a complete hourly grid"):
        pjm_window(gappy, 0, 5)
    plain = pd.Series(np.arange(5.0))
    assert np.array_equal(pjm_window(plain, 1, 2), [1.0, 2.0])
    with pytest.raises(
        TypeError, match=r"`start` '2015-01-01' is a timestamp but `series` has a RangeIndex"
    ):
        pjm_window(plain, "2015-01-01", 2)
    dup = pd.concat([hourly.iloc[:3], hourly.iloc[2:5]])
    with pytest.raises(ValueError, match=r"`series` must have a unique index"):
        pjm_window(dup, "2015-01-01 00:00", 2)


def test_paper_windows_need_coverage(hourly):
    with pytest.raises(
        ValueError, match=r"`start` Timestamp\('2015-01-10 00:00:00'\) is not in `series`"
    ):
        paper_pjm_windows(hourly)


def test_flag_outliers_closed_form():
    n = 24 * 10
    idx = pd.date_range("2015-01-01", periods=n, freq="h")
    base = 10.0 + 3.0 * np.sin(np.arange(n) * 2 * np.pi / 24)  # exactly periodic: ref == base
    s = pd.Series(base, index=idx)
    s.iloc[100] = base[100] * 0.49  # below ratio * ref
    s.iloc[150] = base[150] * 0.51  # inside
    s.iloc[200] = base[200] * 2.05  # above ref / ratio
    flags = flag_outliers(s)
    assert flags.index.equals(idx)
    assert flags.dtype == bool
    assert list(np.flatnonzero(flags.to_numpy())) == [100, 200]
    assert list(np.flatnonzero(flag_outliers(s, ratio=0.6).to_numpy())) == [100, 150, 200]


def test_flag_outliers_short_series_and_bad_args(hourly):
    short = hourly.iloc[:20]
    assert not flag_outliers(short).any()  # no neighbour one day away
    with pytest.raises(ValueError, match=r"`ratio` must be in \(0, 1\), got 1.5"):
        flag_outliers(hourly, ratio=1.5)
    with pytest.raises(TypeError, match=r"`ratio` must be a real number, got '0.5'"):
        flag_outliers(hourly, ratio="0.5")
    with pytest.raises(ValueError, match=r"`days` must be >= 1, got 0"):
        flag_outliers(hourly, days=0)
    with pytest.raises(TypeError, match=r"`series` must have a DatetimeIndex, got RangeIndex"):
        flag_outliers(pd.Series(np.ones(3)))

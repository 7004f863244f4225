"""`load_pjm` on the real PJM files: the hourly grid, duplicates, gaps, units and paper windows."""

import csv
import datetime as dt

import numpy as np
import pandas as pd
import pytest

from battery_adv_env.data import (
    PAPER_PJM_HOURS,
    PAPER_PJM_STARTS,
    flag_outliers,
    load_pjm,
    paper_pjm_windows,
    pjm_window,
    regions,
)

HOUR = dt.timedelta(hours=1)
FMT = "%Y-%m-%d %H:%M:%S"

# Counts published in the data README: (missing hours, duplicate timestamps) per file.
README_COUNTS = {
    "AEP": (27, 4),
    "COMED": (11, 4),
    "DAYTON": (25, 4),
    "DEOK": (9, 4),
    "DOM": (23, 4),
    "DUQ": (24, 4),
    "EKPC": (6, 4),
    "FE": (10, 4),
    "NI": (14, 0),
    "PJME": (30, 4),
    "PJMW": (30, 4),
    "PJM_Load": (8, 0),
}


def read_raw(path):
    """Independent reading with the csv module: {datetime: [MW values in file order]}."""
    rows = {}
    with open(path, newline="") as fh:
        reader = csv.reader(fh)
        header = next(reader)
        for stamp, value in reader:
            rows.setdefault(dt.datetime.strptime(stamp, FMT), []).append(float(value))
    return header, rows


@pytest.fixture(scope="module")
def aep_raw(pjm_dir):
    return read_raw(pjm_dir / "AEP_hourly.csv")[1]


# ---------------------------------------------------------------- the real data


def test_aep_grid_sorted_unique_complete(pjm_dir, aep_raw):
    s = load_pjm("AEP", pjm_dir)
    assert s.name == "AEP"
    assert s.index.is_monotonic_increasing
    assert s.index.is_unique
    first, last = min(aep_raw), max(aep_raw)
    assert (s.index[0], s.index[-1]) == (first, last)
    n_hours = int((last - first) / HOUR) + 1
    assert len(s) == n_hours
    assert s.index.equals(pd.DatetimeIndex([first + k * HOUR for k in range(n_hours)]))
    assert np.isfinite(s.to_numpy()).all()
    assert s.attrs["raw_rows"] == sum(len(v) for v in aep_raw.values()) == 121_273


def test_aep_duplicate_2014_11_02_is_mean_of_raw_rows(pjm_dir, aep_raw):
    stamp = dt.datetime(2014, 11, 2, 2)
    raw = aep_raw[stamp]
    assert len(raw) == 2
    assert raw[0] != raw[1]
    s = load_pjm("AEP", pjm_dir)
    assert s[pd.Timestamp(stamp)] == (raw[0] + raw[1]) / 2 / 1000
    assert s.attrs["duplicate_policy"] == "mean"
    assert s.attrs["duplicates"][pd.Timestamp(stamp)] == (raw[0] / 1000, raw[1] / 1000)
    expected = {pd.Timestamp(t) for t, v in aep_raw.items() if len(v) > 1}
    assert set(s.attrs["duplicates"]) == expected


def test_aep_spring_forward_hour_interpolated(pjm_dir, aep_raw):
    missing = dt.datetime(2015, 3, 8, 3)
    assert missing not in aep_raw
    before, after = aep_raw[missing - HOUR], aep_raw[missing + HOUR]
    s = load_pjm("AEP", pjm_dir, units="MW")
    assert s[pd.Timestamp(missing)] == pytest.approx((before[0] + after[0]) / 2, rel=1e-12)
    assert pd.Timestamp(missing) in s.attrs["filled"]


def test_aep_2010_12_10_gap_filled(pjm_dir, aep_raw):
    missing = dt.datetime(2010, 12, 10, 0)
    assert missing not in aep_raw
    s = load_pjm("AEP", pjm_dir)
    mid = (aep_raw[missing - HOUR][0] + aep_raw[missing + HOUR][0]) / 2 / 1000
    assert s[pd.Timestamp(missing)] == pytest.approx(mid, rel=1e-12)
    assert pd.Timestamp(missing) in s.attrs["filled"]


def test_aep_filled_are_exactly_the_missing_hours(pjm_dir, aep_raw):
    s = load_pjm("AEP", pjm_dir)
    first, last = min(aep_raw), max(aep_raw)
    n = int((last - first) / HOUR) + 1
    missing = [first + k * HOUR for k in range(n) if first + k * HOUR not in aep_raw]
    assert s.attrs["filled"] == [pd.Timestamp(t) for t in missing]
    assert len(missing) == 27
    assert s.attrs["fill_policy"] == "linear interpolation in time"


def test_mw_and_gw(pjm_dir, aep_raw):
    mw = load_pjm("AEP", pjm_dir, units="MW")
    gw = load_pjm("AEP", pjm_dir)
    assert gw.attrs["units"] == "GW"
    assert mw.attrs["units"] == "MW"
    assert np.array_equal(gw.to_numpy(), mw.to_numpy() / 1000)
    single = {t: v[0] for t, v in aep_raw.items() if len(v) == 1}
    got = mw[pd.DatetimeIndex(list(single))].to_numpy()
    assert np.array_equal(got, np.array(list(single.values())))


@pytest.mark.parametrize("region", regions())
def test_every_region_matches_readme_counts(pjm_dir, region):
    s = load_pjm(region, pjm_dir)
    n_missing, n_dup = README_COUNTS[region]
    assert s.name == region
    assert s.index.is_monotonic_increasing
    assert s.index.is_unique
    assert (np.diff(s.index.asi8) == 3_600 * 10**9).all()
    assert len(s.attrs["filled"]) == n_missing
    assert len(s.attrs["duplicates"]) == n_dup
    assert len(s) == s.attrs["raw_rows"] - n_dup + n_missing
    assert np.isfinite(s.to_numpy()).all()


def test_outliers_are_kept_and_flagged(pjm_dir):
    fe = load_pjm("FE", pjm_dir, units="MW")
    assert fe.iloc[0] == 0.0
    assert fe.index[0] == pd.Timestamp("2011-06-01 01:00")
    assert "kept" in fe.attrs["outliers"]
    assert flag_outliers(fe)[pd.Timestamp("2011-06-01 01:00")]
    for region, stamp in [("PJMW", "2003-05-29 00:00"), ("DOM", "2009-12-12 00:00")]:
        flags = flag_outliers(load_pjm(region, pjm_dir))
        assert flags[pd.Timestamp(stamp)]
    deok = flag_outliers(load_pjm("DEOK", pjm_dir))
    assert deok["2018-04-22":"2018-04-24"].sum() > 10
    assert not flag_outliers(load_pjm("AEP", pjm_dir)).any()


def test_paper_windows_equal_raw_rows(pjm_dir, aep_raw):
    windows = paper_pjm_windows(path=pjm_dir)
    assert len(windows) == 10
    assert [t.strftime(FMT) for t in PAPER_PJM_STARTS] == [
        f"2015-{m:02d}-10 00:00:00" for m in range(1, 11)
    ]
    for month, window in enumerate(windows, start=1):
        assert window.shape == (PAPER_PJM_HOURS,) == (120,)
        # The authors' mask: rows between 2015-MM-10 00:00 and 2015-MM-14 23:00, sorted.
        lo, hi = dt.datetime(2015, month, 10, 0), dt.datetime(2015, month, 14, 23)
        rows = sorted((t, v) for t, vals in aep_raw.items() if lo <= t <= hi for v in vals)
        assert len(rows) == 120
        assert np.array_equal(window, np.array([v for _, v in rows]) / 1000)


def test_paper_windows_from_series_and_window_starts(pjm_dir):
    s = load_pjm("AEP", pjm_dir)
    windows = paper_pjm_windows(s)
    for start, window in zip(PAPER_PJM_STARTS, windows, strict=True):
        assert np.array_equal(window, s[start : start + 119 * HOUR].to_numpy())
        assert np.array_equal(window, pjm_window(s, str(start), 120))
        assert np.array_equal(window, pjm_window(s, int(s.index.get_loc(start)), 120))

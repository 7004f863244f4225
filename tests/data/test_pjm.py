import csv
import datetime as dt
import os
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from battery_adv_env.data import (
    ENV_VAR,
    PAPER_PJM_HOURS,
    PAPER_PJM_STARTS,
    DataFormatError,
    DataNotFoundError,
    cache_dir,
    clear_cache,
    data_dir,
    flag_outliers,
    load_pjm,
    paper_pjm_windows,
    pjm_window,
    region_file,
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


@pytest.fixture
def isolated_env(monkeypatch, tmp_path):
    """No BATTERY_ADV_DATA and a private cache dir, so lookups never see the real data."""
    monkeypatch.delenv(ENV_VAR, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    clear_cache()
    return tmp_path


def write_csv(path, lines, header="Datetime,AEP_MW"):
    path.write_text("\n".join([header, *lines]) + "\n")
    return path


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


# ---------------------------------------------------------------- small files


def test_policy_on_small_file(isolated_env):
    path = write_csv(
        isolated_env / "AEP_hourly.csv",
        [
            "2015-01-01 05:00:00,5000.0",
            "2015-01-01 01:00:00,1000.0",
            "2015-01-01 02:00:00,2000.0",
            "2015-01-01 02:00:00,2500.0",
        ],
    )
    s = load_pjm("AEP", path, units="MW")
    assert list(s.index) == list(pd.date_range("2015-01-01 01:00", periods=5, freq="h"))
    # 02:00 -> mean 2250; 03:00 and 04:00 on the line from (02:00, 2250) to (05:00, 5000).
    np.testing.assert_allclose(
        s.to_numpy(), [1000.0, 2250.0, 3166.6666666666665, 4083.333333333333, 5000.0], rtol=1e-12
    )
    assert s.attrs["filled"] == [pd.Timestamp("2015-01-01 03:00"), pd.Timestamp("2015-01-01 04:00")]
    assert s.attrs["duplicates"] == {pd.Timestamp("2015-01-01 02:00"): (2000.0, 2500.0)}
    assert s.attrs["source"] == str(path)


def test_returns_independent_copies(isolated_env):
    path = write_csv(
        isolated_env / "AEP_hourly.csv",
        ["2015-01-01 01:00:00,1000.0", "2015-01-01 02:00:00,2000.0"],
    )
    a = load_pjm("AEP", path)
    a.iloc[0] = -1.0
    a.attrs["filled"].append("x")
    b = load_pjm("AEP", path)
    assert b.iloc[0] == 1.0
    assert b.attrs["filled"] == []


def test_cache_sees_file_changes(isolated_env):
    path = write_csv(isolated_env / "AEP_hourly.csv", ["2015-01-01 01:00:00,1000.0"])
    assert load_pjm("AEP", path).tolist() == [1.0]
    write_csv(path, ["2015-01-01 01:00:00,3000.0", "2015-01-01 02:00:00,4000.0"])
    stat = path.stat()
    os.utime(path, ns=(stat.st_atime_ns, stat.st_mtime_ns + 10**9))
    assert load_pjm("AEP", path).tolist() == [3.0, 4.0]


def test_region_is_case_insensitive_and_file_must_match(isolated_env):
    path = write_csv(
        isolated_env / "COMED_hourly.csv",
        ["2015-01-01 01:00:00,1000.0"],
        header="Datetime,COMED_MW",
    )
    assert load_pjm("comed", isolated_env).name == "COMED"
    with pytest.raises(DataFormatError, match=r"COMED_hourly\.csv, line 1: .*pass region='COMED'"):
        load_pjm("AEP", path)
    assert region_file("pjm_load") == "PJM_Load_hourly.csv"


BAD_FILES = [
    ("empty.csv", "", r"line 1: the file is empty"),
    ("blank_header.csv", "\nDatetime,AEP_MW\n", r"line 1: blank header line"),
    ("header_only.csv", "Datetime,AEP_MW\n", r"line 2: no data rows"),
    (
        "no_datetime.csv",
        "Time,AEP_MW\n2015-01-01 01:00:00,1.0\n",
        r"line 1: missing column\(s\) \['Datetime'\]",
    ),
    (
        "no_value.csv",
        "Datetime,Load\n2015-01-01 01:00:00,1.0\n",
        r"line 1: missing column\(s\) \['AEP_MW'\]",
    ),
    (
        "text_value.csv",
        "Datetime,AEP_MW\n2015-01-01 01:00:00,1.0\n2015-01-01 02:00:00,abc\n",
        r"line 3: non-numeric value 'abc'",
    ),
    (
        "nan_value.csv",
        "Datetime,AEP_MW\n2015-01-01 01:00:00,1.0\n2015-01-01 02:00:00,2.0\n"
        "2015-01-01 03:00:00,nan\n",
        r"line 4: value 'nan' is NaN or infinite",
    ),
    (
        "inf_value.csv",
        "Datetime,AEP_MW\n2015-01-01 01:00:00,inf\n",
        r"line 2: value 'inf' is NaN or infinite",
    ),
    (
        "empty_value.csv",
        "Datetime,AEP_MW\n2015-01-01 01:00:00,1.0\n2015-01-01 02:00:00,\n",
        r"line 3: empty value",
    ),
    (
        "short_row.csv",
        "Datetime,AEP_MW\n2015-01-01 01:00:00,1.0\n2015-01-01 02:00:00\n",
        r"line 3: the row has 1 field where 2 are expected",
    ),
    (
        "long_row.csv",
        "Datetime,AEP_MW\n2015-01-01 01:00:00,1.0\n2015-01-01 02:00:00,2.0\n"
        "2015-01-01 03:00:00,3.0,4\n",
        r"line 4: the row has 3 fields where 2 are expected",
    ),
    (
        "bad_time.csv",
        "Datetime,AEP_MW\n2015-01-01 01:00:00,1.0\n2015-13-01 02:00:00,2.0\n",
        r"line 3: unparsable timestamp '2015-13-01 02:00:00'",
    ),
    (
        "word_time.csv",
        "Datetime,AEP_MW\nyesterday,2.0\n",
        r"line 2: unparsable timestamp 'yesterday'",
    ),
    (
        "half_hour.csv",
        "Datetime,AEP_MW\n2015-01-01 01:00:00,1.0\n2015-01-01 01:30:00,2.0\n",
        r"line 3: timestamp '2015-01-01 01:30:00' is not on the hour",
    ),
    (
        "blank_line.csv",
        "Datetime,AEP_MW\n2015-01-01 01:00:00,1.0\n\n2015-01-01 03:00:00,2.0\n",
        r"line 3: empty row",
    ),
    ("latin1.csv", b"Datetime,AEP_MW\n2015-01-01 01:00:00,1\xe9\n", r"not UTF-8 text"),
]


@pytest.mark.parametrize(("name", "content", "match"), BAD_FILES, ids=[b[0] for b in BAD_FILES])
def test_bad_files_name_file_and_line(isolated_env, name, content, match):
    path = isolated_env / name
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content)
    with pytest.raises(DataFormatError, match=rf"bad PJM file .*{name}.*{match}") as info:
        load_pjm("AEP", path)
    assert info.value.path == path


def test_bad_arguments(isolated_env):
    path = write_csv(isolated_env / "AEP_hourly.csv", ["2015-01-01 01:00:00,1000.0"])
    with pytest.raises(ValueError, match=r"`units` must be one of \['GW', 'MW'\], got 'kW'"):
        load_pjm("AEP", path, units="kW")
    with pytest.raises(ValueError, match=r"`region` must be one of \[.*'AEP'.*\], got 'XYZ'"):
        load_pjm("XYZ", path)
    with pytest.raises(TypeError, match=r"`region` must be a string, got 3"):
        load_pjm(3, path)
    with pytest.raises(TypeError, match=r"`path` must be a path \(str or os.PathLike\), got 3"):
        load_pjm("AEP", 3)


# ---------------------------------------------------------------- lookup order


@pytest.fixture
def three_locations(isolated_env, monkeypatch):
    """Explicit dir, env dir and cache dir, each with an AEP file of a distinct value."""
    places = {}
    for value, name in [(1000.0, "explicit"), (2000.0, "env"), (3000.0, "cache")]:
        directory = isolated_env / name
        if name == "cache":
            directory = isolated_env / "xdg" / "battery-adv-env" / "pjm"
        directory.mkdir(parents=True)
        write_csv(directory / "AEP_hourly.csv", [f"2015-01-01 01:00:00,{value}"])
        places[name] = directory
    return places


def test_lookup_order(three_locations, monkeypatch):
    places = three_locations
    assert cache_dir() == places["cache"]
    assert load_pjm("AEP").tolist() == [3.0]
    monkeypatch.setenv(ENV_VAR, str(places["env"]))
    assert data_dir() == places["env"]
    assert load_pjm("AEP").tolist() == [2.0]
    assert load_pjm("AEP", places["explicit"]).tolist() == [1.0]
    assert load_pjm("AEP", str(places["explicit"] / "AEP_hourly.csv")).tolist() == [1.0]
    assert data_dir(places["explicit"] / "AEP_hourly.csv") == places["explicit"]
    monkeypatch.setenv(ENV_VAR, "")
    assert load_pjm("AEP").tolist() == [3.0]


def test_configured_location_without_file_does_not_fall_through(
    three_locations, monkeypatch, tmp_path
):
    empty = tmp_path / "empty"
    empty.mkdir()
    monkeypatch.setenv(ENV_VAR, str(empty))
    with pytest.raises(
        DataNotFoundError,
        match=rf"looked for {empty / 'AEP_hourly.csv'} \(from \$BATTERY_ADV_DATA\)",
    ):
        load_pjm("AEP")
    with pytest.raises(DataNotFoundError, match=r"from the `path` argument"):
        load_pjm("AEP", empty)


def test_missing_data_message(isolated_env):
    with pytest.raises(DataNotFoundError) as info:
        load_pjm("AEP")
    msg = str(info.value)
    assert isinstance(info.value, FileNotFoundError)
    assert str(cache_dir() / "AEP_hourly.csv") in msg
    assert "the user cache dir" in msg
    assert "battery-adv data fetch" in msg
    assert "BATTERY_ADV_DATA" in msg
    assert "pip install battery-adv-env[fetch]" in msg
    with pytest.raises(
        DataNotFoundError, match=r"`path` '.*nowhere' does not exist .*battery-adv data fetch"
    ):
        load_pjm("AEP", isolated_env / "nowhere")


def test_cache_dir_platform_default(monkeypatch):
    monkeypatch.delenv("XDG_CACHE_HOME", raising=False)
    path = cache_dir()
    assert path.is_absolute()
    assert path.parts[-2:] == ("battery-adv-env", "pjm")
    assert Path.home() in path.parents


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

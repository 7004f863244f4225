"""`load_pjm` on small written files: the cleaning policy, copies, the cache and bad files."""

import os

import numpy as np
import pandas as pd
import pytest

from battery_adv_env.data import (
    DataFormatError,
    load_pjm,
    region_file,
)
from tests.data.pjm_helpers import write_csv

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

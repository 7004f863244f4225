"""Bad files and bad arguments of the data layer: typed errors that name the file or argument."""

import hashlib
import importlib
import os
import shutil

import numpy as np
import pandas as pd
import pytest

from battery_adv_env.cli.main import main
from battery_adv_env.data import (
    ENV_VAR,
    DataFormatError,
    arima_params,
    arima_series,
    clear_cache,
    data_dir,
    data_main,
    flag_outliers,
    load_pjm,
    pjm_window,
    verify,
)

fetch_mod = importlib.import_module("battery_adv_env.data.fetch")

ROWS = ["2015-01-01 01:00:00,13000.0", "2015-01-01 02:00:00,14000.0", "2015-01-01 03:00:00,15000.0"]


@pytest.fixture(autouse=True)
def isolated_env(monkeypatch, tmp_path):
    monkeypatch.delenv(ENV_VAR, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    clear_cache()


def write(path, header, rows):
    path.write_text("\n".join([header, *rows]) + "\n")
    return path


def one_error_line(capsys):
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert err.endswith("\n")
    assert "Traceback" not in err
    return err


# ---------------------------------------------------------------- malformed files


@pytest.mark.parametrize(
    ("header", "repeated"),
    [("Datetime,AEP_MW,AEP_MW", "AEP_MW"), ("Datetime,Datetime,AEP_MW", "Datetime")],
)
def test_duplicated_column_header(tmp_path, header, repeated):
    f = write(tmp_path / "AEP_hourly.csv", header, [r + ",1.0" for r in ROWS])
    with pytest.raises(DataFormatError, match=rf"duplicated column\(s\) \['{repeated}'\]") as info:
        load_pjm("AEP", f)
    assert info.value.path == f
    assert info.value.line == 1
    assert str(f) in str(info.value)


@pytest.mark.parametrize("bad_row", [0, 1, 2])
def test_row_with_three_fields(tmp_path, bad_row):
    rows = list(ROWS)
    rows[bad_row] += ",7.0"
    f = write(tmp_path / "AEP_hourly.csv", "Datetime,AEP_MW", rows)
    line = bad_row + 2  # the header is line 1
    with pytest.raises(
        DataFormatError, match=rf"line {line}: the row has 3 fields where 2 are expected"
    ) as info:
        load_pjm("AEP", f)
    assert info.value.line == line
    assert "timestamp" not in str(info.value)


def test_row_with_one_field(tmp_path):
    rows = list(ROWS)
    rows[1] = "2015-01-01 02:00:00"
    f = write(tmp_path / "AEP_hourly.csv", "Datetime,AEP_MW", rows)
    with pytest.raises(DataFormatError, match=r"line 3: the row has 1 field where 2 are expected"):
        load_pjm("AEP", f)


def test_empty_value_is_still_an_empty_value(tmp_path):
    rows = list(ROWS)
    rows[2] = "2015-01-01 03:00:00,"
    f = write(tmp_path / "AEP_hourly.csv", "Datetime,AEP_MW", rows)
    with pytest.raises(DataFormatError, match=r"line 4: empty value"):
        load_pjm("AEP", f)


def test_good_file_still_loads(tmp_path):
    f = write(tmp_path / "AEP_hourly.csv", "Datetime,AEP_MW", ROWS)
    assert load_pjm("AEP", f, units="MW").tolist() == [13000.0, 14000.0, 15000.0]


# ---------------------------------------------------------------- not regular files


@pytest.mark.skipif(not os.path.exists("/dev/zero"), reason="needs /dev/zero")
def test_dev_zero_is_not_a_regular_file():
    with pytest.raises(DataFormatError, match=r"/dev/zero: not a regular file \(a character"):
        load_pjm("AEP", "/dev/zero")
    with pytest.raises(DataFormatError, match=r"/dev/zero: not a regular file"):
        data_dir("/dev/zero")
    with pytest.raises(DataFormatError, match=r"/dev/zero: not a regular file"):
        verify("/dev/zero")


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs os.mkfifo")
def test_fifo_in_the_data_directory_is_reported_not_read(tmp_path):
    os.mkfifo(tmp_path / "AEP_hourly.csv")  # reading it would block forever
    with pytest.raises(DataFormatError, match=r"AEP_hourly.csv: not a regular file \(a FIFO\)"):
        load_pjm("AEP", tmp_path)


@pytest.mark.skipif(not os.path.exists("/dev/zero"), reason="needs /dev/zero")
def test_cli_data_verify_dev_zero_one_line(capsys):
    assert main(["data", "verify", "/dev/zero"]) == 2
    err = one_error_line(capsys)
    assert err.startswith("battery-adv data: error: ")
    assert "/dev/zero: not a regular file" in err


def test_cli_data_fetch_dest_is_a_file(tmp_path, capsys):
    dest = tmp_path / "file.txt"
    dest.write_text("x")
    assert main(["data", "fetch", "--dest", str(dest)]) == 2
    err = one_error_line(capsys)
    assert f"`dest` {str(dest)!r} is not a directory" in err


# ---------------------------------------------------------------- verify FILE


def test_verify_one_real_file(pjm_dir, tmp_path):
    assert verify(pjm_dir / "AEP_hourly.csv") == {"AEP_hourly.csv": True}
    copy = tmp_path / "AEP_hourly.csv"
    shutil.copyfile(pjm_dir / "AEP_hourly.csv", copy)
    with copy.open("ab") as fh:
        fh.write(b"\n")
    assert verify(copy) == {"AEP_hourly.csv": False}


def test_verify_file_against_the_table(monkeypatch, tmp_path):
    data = b"Datetime,A_MW\n2015-01-01 01:00:00,1.0\n"
    monkeypatch.setattr(
        fetch_mod, "EXPECTED_SHA256", {"A_hourly.csv": hashlib.sha256(data).hexdigest()}
    )
    f = tmp_path / "A_hourly.csv"
    f.write_bytes(data)
    assert verify(f) == {"A_hourly.csv": True}
    f.write_bytes(data + b"2015-01-01 02:00:00,1.0\n")
    assert verify(f) == {"A_hourly.csv": False}
    other = tmp_path / "notes.txt"
    other.write_text("x")
    with pytest.raises(ValueError, match=r"'notes.txt' must be one of \['A_hourly.csv'\]"):
        verify(other)


def test_cli_verify_file_checks_that_file_only(monkeypatch, tmp_path, capsys):
    data = b"Datetime,A_MW\n"
    monkeypatch.setattr(
        fetch_mod,
        "EXPECTED_SHA256",
        {"A_hourly.csv": hashlib.sha256(data).hexdigest(), "B_hourly.csv": "0" * 64},
    )
    f = tmp_path / "A_hourly.csv"
    f.write_bytes(data)  # B_hourly.csv is absent from the folder: not checked
    assert data_main(["verify", str(f)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out == ["ok       A_hourly.csv", f"{f}: sha256 verified"]
    f.write_bytes(b"tampered")
    assert main(["data", "verify", str(f)]) == 1
    out = capsys.readouterr().out
    assert "MISMATCH A_hourly.csv" in out
    assert "B_hourly.csv" not in out
    assert data_main(["verify", str(tmp_path)]) == 1  # the folder: B is missing
    assert "missing  B_hourly.csv" in capsys.readouterr().out


def test_cli_verify_unknown_file_one_line(tmp_path, capsys):
    f = tmp_path / "README.md"
    f.write_text("x")
    assert main(["data", "verify", str(f)]) == 2
    err = one_error_line(capsys)
    assert "'README.md' must be one of" in err


# ---------------------------------------------------------------- numeric arguments and seeds


@pytest.mark.parametrize(
    ("kwargs", "error", "pattern"),
    [
        ({"horizon": 5, "seed": -1}, ValueError, r"`seed` must be in \[0, 2\*\*32 - 1\], got -1"),
        ({"horizon": 5, "seed": 2**32}, ValueError, r"`seed` must be in .*got 4294967296"),
        ({"horizon": 5, "seed": 1.5}, TypeError, r"`seed` must be an integer, got 1.5"),
        ({"horizon": 5, "seed": None}, TypeError, r"`seed` must be an integer, got None"),
        ({"horizon": 5, "seed": True}, TypeError, r"`seed` must be an integer, got True"),
        ({"horizon": 0, "seed": 1}, ValueError, r"`horizon` must be >= 1, got 0"),
        ({"horizon": -3, "seed": 1}, ValueError, r"`horizon` must be >= 1, got -3"),
        ({"horizon": 5.0, "seed": 1}, TypeError, r"`horizon` must be an integer, got 5.0"),
    ],
)
def test_arima_series_bad_arguments(kwargs, error, pattern):
    with pytest.raises(error, match=pattern):
        arima_series(**kwargs)


def test_arima_params_bad_seed():
    with pytest.raises(ValueError, match=r"`seed` must be in .*got -1"):
        arima_params(-1)
    with pytest.raises(TypeError, match=r"`seed` must be an integer, got '1'"):
        arima_params("1")


@pytest.fixture
def hourly():
    idx = pd.date_range("2015-01-01", periods=24 * 7, freq="h")
    return pd.Series(10.0 + np.sin(np.arange(24 * 7) * np.pi / 12), index=idx)


@pytest.mark.parametrize(
    ("kwargs", "error", "pattern"),
    [
        ({"start": 0, "hours": 0}, ValueError, r"`hours` must be >= 1, got 0"),
        ({"start": 0, "hours": -1}, ValueError, r"`hours` must be >= 1, got -1"),
        ({"start": 0, "hours": 2.0}, TypeError, r"`hours` must be an integer, got 2.0"),
        ({"start": -1, "hours": 2}, ValueError, r"`start` must be >= 0 .*got -1"),
        ({"start": 1.5, "hours": 2}, TypeError, r"`start` must be a timestamp .*got 1.5"),
        ({"start": True, "hours": 2}, TypeError, r"`start` must be a timestamp .*got True"),
    ],
)
def test_pjm_window_bad_arguments(hourly, kwargs, error, pattern):
    with pytest.raises(error, match=pattern):
        pjm_window(hourly, **kwargs)


@pytest.mark.parametrize(
    ("kwargs", "error", "pattern"),
    [
        ({"ratio": float("nan")}, ValueError, r"`ratio` must be in \(0, 1\), got nan"),
        ({"ratio": 1.0}, ValueError, r"`ratio` must be in \(0, 1\), got 1.0"),
        ({"ratio": -0.5}, ValueError, r"`ratio` must be in \(0, 1\), got -0.5"),
        ({"ratio": "0.5"}, TypeError, r"`ratio` must be a real number, got '0.5'"),
        ({"days": 0}, ValueError, r"`days` must be >= 1, got 0"),
        ({"days": 1.0}, TypeError, r"`days` must be an integer, got 1.0"),
    ],
)
def test_flag_outliers_bad_arguments(hourly, kwargs, error, pattern):
    with pytest.raises(error, match=pattern):
        flag_outliers(hourly, **kwargs)


def test_load_pjm_bad_units_and_path(tmp_path):
    f = write(tmp_path / "AEP_hourly.csv", "Datetime,AEP_MW", ROWS)
    with pytest.raises(ValueError, match=r"`units` must be one of \['GW', 'MW'\], got 'kW'"):
        load_pjm("AEP", f, units="kW")
    with pytest.raises(TypeError, match=r"`path` must be a path .*got 3"):
        load_pjm("AEP", 3)

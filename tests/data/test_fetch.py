import argparse
import hashlib
import importlib
import sys
import types
from pathlib import Path

import pytest

from battery_adv_env.data import (
    ENV_VAR,
    EXPECTED_SHA256,
    KAGGLE_DATASET,
    ChecksumError,
    DataNotFoundError,
    add_data_commands,
    data_main,
    fetch,
    verify,
)

# The package exports the function `fetch`, which shadows the submodule attribute.
fetch_mod = importlib.import_module("battery_adv_env.data.fetch")

FAKE_FILES = {"A_hourly.csv": b"Datetime,A_MW\n2015-01-01 01:00:00,1.0\n", "B.bin": b"\x00\x01\x02"}
FAKE_SHA = {name: hashlib.sha256(data).hexdigest() for name, data in FAKE_FILES.items()}


@pytest.fixture
def env(monkeypatch, tmp_path):
    monkeypatch.delenv(ENV_VAR, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    monkeypatch.setattr(fetch_mod, "EXPECTED_SHA256", dict(FAKE_SHA))
    monkeypatch.setattr(fetch_mod, "UNCONFIRMED", frozenset())
    return tmp_path


def install_fake_kagglehub(monkeypatch, tmp_path, files, *, nested=False):
    """A fake kagglehub whose dataset_download 'downloads' by writing `files` to a tmp dir."""
    calls = []

    def dataset_download(handle, path=None, *, force_download=False):
        calls.append((handle, path, force_download))
        root = tmp_path / "kaggle-cache" / "versions" / "3"
        target = root / "sub" if nested else root
        target.mkdir(parents=True, exist_ok=True)
        for name, data in files.items():
            (target / name).write_bytes(data)
        return str(root)

    module = types.ModuleType("kagglehub")
    module.dataset_download = dataset_download
    monkeypatch.setitem(sys.modules, "kagglehub", module)
    return calls


def test_expected_table_is_complete():
    assert len(EXPECTED_SHA256) == 13
    assert KAGGLE_DATASET == "robikscube/hourly-energy-consumption"
    assert all(len(h) == 64 and int(h, 16) >= 0 for h in EXPECTED_SHA256.values())
    assert {n for n in EXPECTED_SHA256 if n.endswith("_hourly.csv")} == {
        f"{r}_hourly.csv"
        for r in [
            "AEP",
            "COMED",
            "DAYTON",
            "DEOK",
            "DOM",
            "DUQ",
            "EKPC",
            "FE",
            "NI",
            "PJME",
            "PJMW",
            "PJM_Load",
        ]
    }


def test_verify_real_data(pjm_dir):
    result = verify(pjm_dir)
    assert list(result) == list(EXPECTED_SHA256)
    assert all(result.values()), result


def test_verify_detects_corruption_and_absence(env, tmp_path):
    directory = tmp_path / "d"
    directory.mkdir()
    (directory / "A_hourly.csv").write_bytes(FAKE_FILES["A_hourly.csv"])
    assert fetch_mod.verify(directory) == {"A_hourly.csv": True, "B.bin": False}
    (directory / "B.bin").write_bytes(b"\x00\x01\x03")
    assert fetch_mod.verify(directory) == {"A_hourly.csv": True, "B.bin": False}
    (directory / "B.bin").write_bytes(FAKE_FILES["B.bin"])
    assert fetch_mod.verify(directory) == {"A_hourly.csv": True, "B.bin": True}


def test_verify_bad_directory(tmp_path):
    with pytest.raises(
        DataNotFoundError, match=r"`directory` '.*nowhere' is neither a directory nor a data file"
    ):
        verify(tmp_path / "nowhere")
    with pytest.raises(
        TypeError, match=r"`directory` must be a path \(str or os.PathLike\), got None"
    ):
        verify(None)


def test_fetch_copies_and_verifies(env, monkeypatch, tmp_path):
    calls = install_fake_kagglehub(monkeypatch, tmp_path, FAKE_FILES, nested=True)
    dest = tmp_path / "dest"
    assert fetch(dest) == dest
    assert calls == [(KAGGLE_DATASET, None, False)]
    for name, data in FAKE_FILES.items():
        assert (dest / name).read_bytes() == data
    assert sorted(p.name for p in dest.iterdir()) == sorted(FAKE_FILES)  # no staging left
    # Already verified: no second download unless forced.
    assert fetch(dest) == dest
    assert len(calls) == 1
    assert fetch(dest, force=True) == dest
    assert calls[-1] == (KAGGLE_DATASET, None, True)


def test_fetch_default_destination(env, monkeypatch, tmp_path):
    install_fake_kagglehub(monkeypatch, tmp_path, FAKE_FILES)
    cache = tmp_path / "xdg" / "battery-adv-env" / "pjm"
    assert fetch() == cache
    assert (cache / "B.bin").read_bytes() == FAKE_FILES["B.bin"]
    monkeypatch.setenv(ENV_VAR, str(tmp_path / "envdir"))
    assert fetch() == tmp_path / "envdir"
    assert (tmp_path / "envdir" / "A_hourly.csv").is_file()


def test_fetch_checksum_mismatch(env, monkeypatch, tmp_path):
    bad = dict(FAKE_FILES, **{"B.bin": b"tampered"})
    install_fake_kagglehub(monkeypatch, tmp_path, bad)
    dest = tmp_path / "dest"
    got = hashlib.sha256(b"tampered").hexdigest()
    with pytest.raises(
        ChecksumError, match=rf"B\.bin: expected sha256 {FAKE_SHA['B.bin']}, got {got}"
    ) as info:
        fetch(dest)
    assert info.value.mismatches == {"B.bin": (FAKE_SHA["B.bin"], got)}
    assert list(dest.iterdir()) == []  # nothing installed, staging removed


def test_fetch_mismatch_keeps_existing_good_files(env, monkeypatch, tmp_path):
    dest = tmp_path / "dest"
    dest.mkdir()
    (dest / "A_hourly.csv").write_bytes(FAKE_FILES["A_hourly.csv"])
    install_fake_kagglehub(
        monkeypatch, tmp_path, {"A_hourly.csv": b"other", "B.bin": FAKE_FILES["B.bin"]}
    )
    with pytest.raises(ChecksumError, match=r"A_hourly\.csv"):
        fetch(dest)
    assert (dest / "A_hourly.csv").read_bytes() == FAKE_FILES["A_hourly.csv"]
    assert not (dest / "B.bin").exists()


def test_fetch_unconfirmed_mismatch_warns(env, monkeypatch, tmp_path):
    monkeypatch.setattr(fetch_mod, "UNCONFIRMED", frozenset({"B.bin"}))
    install_fake_kagglehub(monkeypatch, tmp_path, dict(FAKE_FILES, **{"B.bin": b"variant"}))
    dest = tmp_path / "dest"
    with pytest.warns(UserWarning, match=r"B\.bin: sha256 .* differs from the published"):
        fetch(dest)
    assert (dest / "B.bin").read_bytes() == b"variant"


def test_fetch_missing_file_in_download(env, monkeypatch, tmp_path):
    install_fake_kagglehub(monkeypatch, tmp_path, {"A_hourly.csv": FAKE_FILES["A_hourly.csv"]})
    with pytest.raises(DataNotFoundError, match=r"lacks \['B\.bin'\]"):
        fetch(tmp_path / "dest")


def test_fetch_without_kagglehub(env, monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "kagglehub", None)  # import raises ImportError
    with pytest.raises(ImportError, match=r"pip install battery-adv-env\[fetch\]"):
        fetch(tmp_path / "dest")


def test_fetch_bad_arguments(env, tmp_path):
    with pytest.raises(TypeError, match=r"`force` must be a bool, got 1"):
        fetch(tmp_path, force=1)
    with pytest.raises(TypeError, match=r"`dest` must be a path \(str or os.PathLike\), got 5"):
        fetch(5)


# ---------------------------------------------------------------- CLI


def test_cli_path(env, capsys, monkeypatch, tmp_path):
    assert data_main(["path"]) == 0
    out, err = capsys.readouterr()
    assert out.strip() == str(tmp_path / "xdg" / "battery-adv-env" / "pjm")
    assert "battery-adv data fetch" in err
    monkeypatch.setenv(ENV_VAR, str(tmp_path))
    assert data_main(["path"]) == 0
    assert capsys.readouterr().out.strip() == str(tmp_path)


def test_cli_verify_real(pjm_dir, capsys):
    assert data_main(["verify", str(pjm_dir)]) == 0
    out = capsys.readouterr().out
    assert "all 13 files verified" in out
    assert out.count("ok ") == 13


def test_cli_verify_bad(env, capsys, tmp_path):
    d = tmp_path / "d"
    d.mkdir()
    (d / "B.bin").write_bytes(b"wrong")
    assert data_main(["verify", str(d)]) == 1
    out = capsys.readouterr().out
    assert "missing  A_hourly.csv" in out
    assert "MISMATCH B.bin" in out
    assert "2 of 2 files missing or with a wrong sha256" in out
    assert data_main(["verify", str(tmp_path / "nowhere")]) == 2
    err = capsys.readouterr().err
    assert "is neither a directory nor a data file" in err
    assert err.count("\n") == 1


def test_cli_fetch(env, monkeypatch, capsys, tmp_path):
    calls = install_fake_kagglehub(monkeypatch, tmp_path, FAKE_FILES)
    dest = tmp_path / "dest"
    assert data_main(["fetch", "--dest", str(dest), "--force"]) == 0
    assert capsys.readouterr().out.strip() == str(dest)
    assert calls == [(KAGGLE_DATASET, None, True)]
    install_fake_kagglehub(monkeypatch, tmp_path, {"A_hourly.csv": b"x", "B.bin": b"y"})
    assert data_main(["fetch", "--dest", str(dest), "--force"]) == 2
    assert "sha256 mismatch" in capsys.readouterr().err


def test_cli_fetch_without_kagglehub(env, monkeypatch, capsys, tmp_path):
    monkeypatch.setitem(sys.modules, "kagglehub", None)
    assert data_main(["fetch", "--dest", str(tmp_path / "d")]) == 2
    assert "pip install battery-adv-env[fetch]" in capsys.readouterr().err


def test_add_data_commands_in_a_parent_cli(env, capsys):
    parser = argparse.ArgumentParser(prog="battery-adv")
    sub = parser.add_subparsers(dest="command", required=True)
    data = add_data_commands(sub)
    assert isinstance(data, argparse.ArgumentParser)
    args = parser.parse_args(["data", "verify", "/some/dir"])
    assert args.command == "data"
    assert args.data_command == "verify"
    assert args.directory == Path("/some/dir")
    args = parser.parse_args(["data", "path"])
    assert args.func(args) == 0
    capsys.readouterr()
    with pytest.raises(SystemExit):
        parser.parse_args(["data"])
    with pytest.raises(SystemExit):
        data_main(["frobnicate"])
    capsys.readouterr()

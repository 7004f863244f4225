"""Where `load_pjm` looks for the data: explicit dir, BATTERY_ADV_DATA, the cache dir."""

from pathlib import Path

import pytest

from battery_adv_env.data import (
    ENV_VAR,
    DataNotFoundError,
    cache_dir,
    data_dir,
    load_pjm,
)
from tests.data.pjm_helpers import write_csv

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

"""Fixtures shared by the data tests: an environment that never sees the real PJM data."""

import pytest

from battery_adv_env.data import ENV_VAR, clear_cache


@pytest.fixture
def isolated_env(monkeypatch, tmp_path):
    """No BATTERY_ADV_DATA and a private cache dir, so lookups never see the real data."""
    monkeypatch.delenv(ENV_VAR, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    clear_cache()
    return tmp_path

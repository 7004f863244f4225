"""Fixtures shared by the whole test suite (keep this file small and free of global state)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import settings

# CI runs the same examples every time (a red CI is then a reproducible one); elsewhere hypothesis
# explores new ones on every run.
settings.register_profile("ci", derandomize=True, print_blob=True)
if os.environ.get("CI") == "true":
    settings.load_profile("ci")

_DEFAULT_PJM_DIR = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "pjm"


@pytest.fixture(scope="session")
def pjm_dir() -> Path:
    """The real PJM data directory: $BATTERY_ADV_DATA, else ../shared/data/pjm next to the repo.

    Missing data fails the test on CI (CI == "true") and skips it elsewhere.
    """
    env = os.environ.get("BATTERY_ADV_DATA")
    path = Path(env).expanduser() if env else _DEFAULT_PJM_DIR
    if not (path / "AEP_hourly.csv").is_file():
        msg = (
            f"PJM data not found in {path} (set BATTERY_ADV_DATA or run `battery-adv data fetch` "
            "and point BATTERY_ADV_DATA at the result)"
        )
        if os.environ.get("CI") == "true":
            pytest.fail(msg)
        pytest.skip(msg)
    return path

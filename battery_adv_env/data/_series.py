"""Checks of the hourly Series that the PJM window and outlier functions accept."""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from battery_adv_env.data._parse import HOUR_NS

__all__ = ["check_hourly", "check_series"]


def check_series(series: Any) -> pd.Series:
    """Return ``series`` if it is a pandas Series, else raise ``TypeError`` naming it."""
    if not isinstance(series, pd.Series):
        raise TypeError(f"`series` must be a pandas Series, got {type(series).__name__}")
    return series


def check_hourly(series: pd.Series) -> pd.DatetimeIndex:
    """Return the index of ``series`` if it is a complete hourly DatetimeIndex, else raise."""
    index = series.index
    if not isinstance(index, pd.DatetimeIndex):
        raise TypeError(f"`series` must have a DatetimeIndex, got {type(index).__name__}")
    steps = np.diff(index.asi8) if len(index) > 1 else np.zeros(0, dtype=np.int64)
    unit_ns = {"s": 10**9, "ms": 10**6, "us": 10**3, "ns": 1}[index.unit]
    if np.any(steps * unit_ns != HOUR_NS):
        raise ValueError(
            "`series` must be on a complete hourly grid (use load_pjm), got irregular steps"
        )
    return index

"""`flag_outliers`: mark PJM load values far from the same hour on the neighbouring days."""

from __future__ import annotations

import warnings

import numpy as np
import pandas as pd

from battery_adv_env._validation import check_positive_int
from battery_adv_env.data._series import check_hourly, check_series

__all__ = ["flag_outliers"]


def flag_outliers(series: pd.Series, *, ratio: float = 0.5, days: int = 3) -> pd.Series:
    """Flag values far from the same hour on the neighbouring days.

    A value ``x_t`` is flagged when ``x_t < ratio * ref_t`` or ``x_t > ref_t / ratio``,
    where ``ref_t`` is the median of the values at the same hour on the ``days``
    days before and the ``days`` days after (fewer at the ends; never flagged
    without any neighbour). With the defaults, on the Kaggle files this flags the
    outliers listed in the data README (e.g. FE 2011-06-01 01:00, PJMW
    2003-05-29 00:00, DOM 2009-12-12 00:00, DEOK 2018-04-22..24, EKPC 2013-09-29)
    and a few genuine events (e.g. DAYTON on 2008-09-14, a wind storm). Nothing is
    changed: inspect the flags and decide.

    Args:
        series: hourly series on a complete grid (as from ``load_pjm``).
        ratio: threshold in ``(0, 1)``.
        days: number of days on each side, ``>= 1``.

    Returns:
        A boolean Series with the index of ``series``, True where flagged.

    Raises:
        TypeError: if ``series`` is not a Series with a DatetimeIndex, or ``ratio``
            is not a real number.
        ValueError: if the index is not a complete hourly grid, or ``ratio`` is
            outside ``(0, 1)``.

    Example:
        >>> idx = pd.date_range("2015-01-01", periods=24 * 7, freq="h")
        >>> s = pd.Series(10.0 + np.sin(np.arange(24 * 7) * np.pi / 12), index=idx)
        >>> s.iloc[80] = 0.0
        >>> flags = flag_outliers(s)
        >>> flags[flags].index.tolist()
        [Timestamp('2015-01-04 08:00:00')]
    """
    series = check_series(series)
    check_hourly(series)
    if isinstance(ratio, bool) or not isinstance(ratio, (int, float, np.floating, np.integer)):
        raise TypeError(f"`ratio` must be a real number, got {ratio!r}")
    if not 0.0 < float(ratio) < 1.0:
        raise ValueError(f"`ratio` must be in (0, 1), got {ratio!r}")
    days = check_positive_int(days, "days")
    x = series.to_numpy(dtype=np.float64)
    n = len(x)
    neighbours = np.full((n, 2 * days), np.nan)
    for j, lag in enumerate(
        [-24 * d for d in range(1, days + 1)] + [24 * d for d in range(1, days + 1)]
    ):
        if abs(lag) >= n:
            continue
        if lag > 0:
            neighbours[:-lag, j] = x[lag:]
        else:
            neighbours[-lag:, j] = x[:lag]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN rows: no neighbour
        ref = np.nanmedian(neighbours, axis=1)
    with np.errstate(invalid="ignore"):
        flagged = (x < ratio * ref) | (x * ratio > ref)
    flagged &= np.isfinite(ref)
    return pd.Series(flagged, index=series.index.copy(), name=series.name)

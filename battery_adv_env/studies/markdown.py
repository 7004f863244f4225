"""How the Markdown reports print their numbers (a dash for a missing or non-finite one)."""

from __future__ import annotations

import numpy as np

__all__ = ["DATASET_LABEL", "fmt_num", "fmt_p", "fmt_paper", "fmt_pct"]

#: The datasets' names in the reports.
DATASET_LABEL = {"arima": "ARIMA", "pjm": "PJM"}


def fmt_pct(value: float | None) -> str:
    """Return a percentage: no decimals from 100, one from 10, else two ("-" if missing).

    Example:
        >>> fmt_pct(742.4), fmt_pct(12.34), fmt_pct(1.234), fmt_pct(None)
        ('742', '12.3', '1.23', '-')
    """
    if value is None or not np.isfinite(value):
        return "-"
    mag = abs(value)
    if mag >= 100:
        return f"{value:,.0f}"
    if mag >= 10:
        return f"{value:.1f}"
    return f"{value:.2f}"


def fmt_paper(value: float) -> str:
    """Return a number copied from the paper as written ("-" if NaN)."""
    return "-" if not np.isfinite(value) else f"{value:g}"


def fmt_num(value: float | None) -> str:
    """Return a number: no decimals from 1000, two from 1, else three digits ("-" if missing)."""
    if value is None or not np.isfinite(value):
        return "-"
    mag = abs(value)
    if mag >= 1000:
        return f"{value:,.0f}"
    if mag >= 1:
        return f"{value:.2f}"
    return f"{value:.3g}"


def fmt_p(value: float | None) -> str:
    """Return a p-value with two significant digits ("-" if missing)."""
    if value is None or not np.isfinite(value):
        return "-"
    return f"{value:.2g}"

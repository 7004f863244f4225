"""The series a run evaluates on: `build_series`.

The paper's series, every 120-hour PJM window of a year or of the whole data
(one region, several or all), or more ARIMA seeds.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from typing import Any

import numpy as np

from battery_adv_env._validation import check_positive_int
from battery_adv_env.evaluation.series import SeriesSet
from battery_adv_env.studies.paper.protocol import arima_set, paper_series, pjm_sliding_windows

__all__ = ["WINDOWS", "build_series"]

#: The experiment runner's logger, which `build_series` reports to.
logger = logging.getLogger("battery_adv_env.studies.paper.experiment")

#: The PJM window settings of `build_series`.
WINDOWS = ("paper", "year", "all")


def build_series(
    dataset: str,
    *,
    windows: str = "paper",
    regions: Sequence[str] | None = None,
    year: int = 2015,
    stride: int = 1,
    limit: int | None = None,
    arima_count: int | None = None,
    data_path: Any = None,
) -> SeriesSet:
    """Return the series a run evaluates on.

    Args:
        dataset: "arima" or "pjm".
        windows: for PJM, "paper" (the 10 windows), "year" (every 120-hour
            window of ``year``, every ``stride`` hours) or "all" (every window
            of the whole data).
        regions: PJM regions for "year" / "all" (default AEP; "all" in the list
            means every region with data in that period).
        year: the year of "year".
        stride: hours between window starts.
        limit: keep at most this many windows per region.
        arima_count: number of ARIMA seeds ``1 .. arima_count`` (default the paper's 10).
        data_path: file or directory of the PJM data.

    Returns:
        The `SeriesSet`.

    Raises:
        TypeError: if ``year``, ``stride``, ``limit`` or ``arima_count`` is not an integer.
        ValueError: on an unknown dataset or windows setting, ``stride``,
            ``limit``, ``arima_count`` or ``year`` below 1, or if no region
            covers the period.

    Example:
        >>> build_series("arima", arima_count=3).ids
        ('seed=1', 'seed=2', 'seed=3')
    """
    if dataset == "arima":
        if arima_count is None:
            return arima_set()
        return arima_set(range(1, check_positive_int(arima_count, "arima_count") + 1))
    if dataset != "pjm":
        raise ValueError(f"`dataset` must be 'arima' or 'pjm', got {dataset!r}")
    if windows not in WINDOWS:
        raise ValueError(f"`windows` must be one of {WINDOWS}, got {windows!r}")
    if windows == "paper":
        return paper_series("pjm", data_path=data_path)
    year = check_positive_int(year, "year")
    stride = check_positive_int(stride, "stride")
    limit = None if limit is None else check_positive_int(limit, "limit")
    from battery_adv_env.data import regions as all_regions

    names = list(regions or ["AEP"])
    if "all" in names:
        names = all_regions()
    start, end = (
        (f"{year}-01-01 00:00", f"{year}-12-31 23:00") if windows == "year" else (None, None)
    )
    sets = _region_windows(names, start, end, stride, limit, data_path)
    if not sets:
        raise ValueError(f"no region of {names} has a window between {start} and {end}")
    return SeriesSet(
        "pjm",
        np.concatenate([s.values for s in sets]),
        tuple(i for s in sets for i in s.ids),
        tuple(t for s in sets for t in s.starts or ()),
        {"regions": names, "windows": windows, "stride": stride},
    )


def _region_windows(
    names: Sequence[str],
    start: str | None,
    end: str | None,
    stride: int,
    limit: Any,
    data_path: Any,
) -> list[SeriesSet]:
    """Return the PJM windows of each region between ``start`` and ``end`` (none: left out)."""
    from battery_adv_env.data import PAPER_PJM_HOURS, load_pjm

    sets = []
    for region in names:
        series = load_pjm(region, data_path)
        try:
            sets.append(
                pjm_sliding_windows(
                    region,
                    hours=PAPER_PJM_HOURS,
                    stride=stride,
                    start=start,
                    end=end,
                    limit=limit,
                    series=series,
                )
            )
        except ValueError:
            logger.info(
                "region %s has no %d-hour window in %s .. %s", region, PAPER_PJM_HOURS, start, end
            )
    return sets

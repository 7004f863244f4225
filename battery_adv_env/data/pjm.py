"""Loader for the PJM hourly load data (Kaggle "Hourly Energy Consumption") and the paper's windows.

Each Kaggle file ``<REGION>_hourly.csv`` has the columns ``Datetime,<REGION>_MW``
(naive local time, hour-ending, US Eastern prevailing time). ``load_pjm`` turns
one file into a clean hourly series with a documented, recorded policy:

* rows are sorted by time (the files are not in chronological order);
* duplicate timestamps (the repeated fall-back DST hour, 2014-2017) are replaced
  by the **mean** of their values: the two values are the two real hours that
  share one local label, and their mean is the typical load of that slot (keeping
  either one would pick an arbitrary hour); the raw pair stays in ``attrs``. Note
  that DEOK's 1,044 MW outlier on 2017-11-05 02:00 is one of such a pair, so the
  mean (1,554 MW) damps it without removing it;
* missing hours (the spring-forward DST hour, the fall-back hour up to 2013 and a
  few other gaps) are added and filled by **linear interpolation in time**
  between the neighbouring hours;
* outliers in the source (listed in the data README, e.g. FE's 0.0 MW first hour)
  are **kept as they are**; ``flag_outliers`` marks suspicious values.

The result is a uniform grid of naive hours, 24 per calendar day: it contains the
(non-existent) spring-forward hour, filled, and one merged fall-back hour. Labels
are kept as in the files (hour-ending: ``01:00`` is the hour from 00:00 to 01:00).
"""

from __future__ import annotations

import functools
import os
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from battery_adv_env._validation import check_positive_int
from battery_adv_env.data._errors import DataNotFoundError
from battery_adv_env.data._parse import ParsedFile, parse_pjm_file
from battery_adv_env.data._paths import (
    ENV_VAR,
    as_path,
    cache_dir,
    check_not_special,
    default_source,
)
from battery_adv_env.data._series import check_hourly, check_series

__all__ = [
    "PAPER_PJM_HOURS",
    "PAPER_PJM_REGION",
    "PAPER_PJM_STARTS",
    "REGIONS",
    "clear_cache",
    "load_pjm",
    "paper_pjm_windows",
    "pjm_window",
    "region_file",
    "regions",
]

REGIONS: dict[str, str] = {
    "AEP": "American Electric Power",
    "COMED": "Commonwealth Edison",
    "DAYTON": "Dayton Power and Light",
    "DEOK": "Duke Energy Ohio/Kentucky",
    "DOM": "Dominion Virginia Power",
    "DUQ": "Duquesne Light Co.",
    "EKPC": "East Kentucky Power Cooperative",
    "FE": "FirstEnergy",
    "NI": "Northern Illinois Hub",
    "PJME": "PJM East Region",
    "PJMW": "PJM West Region",
    "PJM_Load": "PJM Load (PJM total, 1998-2001)",
}
"""Region code -> operator name, for every file of the Kaggle data set."""

PAPER_PJM_REGION = "AEP"
PAPER_PJM_HOURS = 120
"""Horizon ``T`` of the paper's PJM experiments (5 days of hours)."""

PAPER_PJM_STARTS = tuple(pd.Timestamp(f"2015-{month:02d}-10 00:00:00") for month in range(1, 11))
"""Starts of the paper's 10 windows: 2015-MM-10 00:00 (to 2015-MM-14 23:00), MM = 01 .. 10."""

_UNITS = {"GW": 1000.0, "MW": 1.0}
_CANONICAL = {name.lower(): name for name in REGIONS}


def regions() -> list[str]:
    """Return the region codes of the Kaggle data set, as accepted by ``load_pjm``.

    Returns:
        The 12 codes, e.g. ``"AEP"`` and ``"PJM_Load"``, in alphabetical order.

    Example:
        >>> regions()[:3]
        ['AEP', 'COMED', 'DAYTON']
    """
    return list(REGIONS)


def _check_region(region: Any) -> str:
    if not isinstance(region, str):
        raise TypeError(f"`region` must be a string, got {region!r}")
    try:
        return _CANONICAL[region.lower()]
    except KeyError:
        raise ValueError(f"`region` must be one of {regions()}, got {region!r}") from None


def region_file(region: str) -> str:
    """Return the Kaggle file name of ``region`` (case-insensitive), e.g. ``"AEP_hourly.csv"``.

    Raises:
        TypeError: if ``region`` is not a string.
        ValueError: if ``region`` is not one of ``regions()``.

    Example:
        >>> region_file("pjm_load")
        'PJM_Load_hourly.csv'
    """
    return f"{_check_region(region)}_hourly.csv"


def _resolve_file(region: str, path: Any) -> Path:
    """Apply the lookup order and return the file to read, or raise ``DataNotFoundError``."""
    name = region_file(region)
    how = (
        "Get the data with `battery-adv data fetch` (needs `pip install battery-adv-env[fetch]`), "
        f"or set {ENV_VAR} to a directory holding the Kaggle CSV files."
    )
    order = (
        f"Lookup order: the explicit `path`, then ${ENV_VAR}, "
        f"then the user cache dir {cache_dir()}."
    )
    if path is not None:
        p = check_not_special(as_path(path, "path"))
        if p.is_file():
            return p
        if p.is_dir():
            file, source = p / name, f"the `path` argument {str(path)!r}"
        else:
            raise DataNotFoundError(f"`path` {str(path)!r} does not exist (resolved to {p}). {how}")
    else:
        directory, source = default_source()
        file = directory / name
    if not check_not_special(file).is_file():
        raise DataNotFoundError(
            f"PJM data for region {region!r} not found: looked for {file} (from {source}). "
            f"{order} {how}"
        )
    return file


@functools.lru_cache(maxsize=32)
def _parse_cached(file: str, region: str, mtime_ns: int, size: int) -> ParsedFile:
    """Parse once per (file, region, modification time, size); the result is read-only."""
    return parse_pjm_file(Path(file), region)


def clear_cache() -> None:
    """Forget the parsed files kept in memory by ``load_pjm``.

    Example:
        >>> clear_cache()
    """
    _parse_cached.cache_clear()


def _stamp(ns: int) -> pd.Timestamp:
    return pd.Timestamp(ns, unit="ns")


def load_pjm(region: str = "AEP", path: Any = None, *, units: str = "GW") -> pd.Series:
    r"""Load one region's hourly load as a clean, complete hourly series.

    The data file is looked up in this order: the explicit ``path`` (a file, or a
    directory holding ``<REGION>_hourly.csv``), then the directory in the
    ``BATTERY_ADV_DATA`` environment variable, then the user cache dir
    (``battery_adv_env.data.cache_dir()``, where ``battery-adv data fetch`` puts the
    files). The first location that is given is used; one that lacks the file is an
    error, not a fall-through. Parsed files are cached in memory per file (and its
    modification time); every call returns a new Series.

    Policy (see the module docstring): sort by time; duplicate timestamps -> mean of
    the duplicates; missing hours -> complete hourly grid, filled by linear
    interpolation in time; outliers kept as they are. What was done is recorded in
    ``Series.attrs``:

    * ``"region"``, ``"units"``, ``"source"`` (the file read), ``"raw_rows"``;
    * ``"duplicates"``: ``{Timestamp: (raw values in file order, in units)}``,
      ``"duplicate_policy"``: ``"mean"``;
    * ``"filled"``: list of the filled Timestamps, ``"fill_policy"``:
      ``"linear interpolation in time"``;
    * ``"outliers"``: a note (outliers are kept; see ``flag_outliers``).

    Args:
        region: region code, one of ``regions()`` (case-insensitive), e.g. ``"AEP"``.
        path: optional file or directory; see the lookup order above.
        units: ``"GW"`` (MW / 1000, as in the paper) or ``"MW"``.

    Returns:
        A float Series named after the region, of shape ``(n_hours,)``, with a sorted,
        unique, gap-free hourly ``DatetimeIndex`` named ``"Datetime"`` (naive local time).

    Raises:
        TypeError: if ``region`` is not a string or ``path`` is not path-like.
        ValueError: if ``region`` or ``units`` is not one of the accepted values.
        DataNotFoundError: if the file is not found; the message says where the lookup
            went and how to get the data.
        DataFormatError: if the file is not a regular file (e.g. ``/dev/zero``) or
            is malformed (empty, missing or duplicated columns, a row with a wrong
            number of fields, a bad timestamp or value); the message names the file
            and the 1-based line.

    Example:
        >>> import pathlib, tempfile
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     csv = pathlib.Path(tmp) / "AEP_hourly.csv"
        ...     _ = csv.write_text(
        ...         "Datetime,AEP_MW\n2015-01-01 03:00:00,15000.0\n2015-01-01 01:00:00,13000.0\n"
        ...     )
        ...     s = load_pjm("AEP", tmp)
        >>> s.tolist()
        [13.0, 14.0, 15.0]
        >>> s.attrs["filled"]
        [Timestamp('2015-01-01 02:00:00')]
    """
    region = _check_region(region)
    if not isinstance(units, str) or units not in _UNITS:
        raise ValueError(f"`units` must be one of {list(_UNITS)}, got {units!r}")
    file = _resolve_file(region, path)
    stat = os.stat(file)
    parsed = _parse_cached(str(file), region, stat.st_mtime_ns, stat.st_size)
    scale = _UNITS[units]
    values = parsed.values / scale if scale != 1.0 else parsed.values.copy()
    index = pd.DatetimeIndex(parsed.times.view("datetime64[ns]"), name="Datetime", freq="h")
    series = pd.Series(values, index=index, name=region, copy=False)
    series.attrs = {
        "region": region,
        "units": units,
        "source": str(file),
        "raw_rows": parsed.raw_rows,
        "duplicates": {
            _stamp(t): tuple(v / scale if scale != 1.0 else v for v in vals)
            for t, vals in parsed.duplicates
        },
        "duplicate_policy": "mean",
        "filled": [_stamp(t) for t in parsed.filled],
        "fill_policy": "linear interpolation in time",
        "outliers": "kept as in the source; see battery_adv_env.data.flag_outliers",
    }
    return series


def pjm_window(series: pd.Series, start: Any, hours: int) -> np.ndarray:
    """Return ``hours`` consecutive values of ``series`` from ``start``.

    Args:
        series: a Series, typically from ``load_pjm``. With a ``DatetimeIndex`` the
            window must be consecutive hours.
        start: a timestamp (string, ``pandas.Timestamp``, ``datetime`` or
            ``numpy.datetime64``) present in the index, or an integer position
            ``>= 0``.
        hours: window length, ``>= 1``.

    Returns:
        A new float array of shape ``(hours,)``, in the units of ``series``.

    Raises:
        TypeError: if ``series`` is not a Series, or ``start`` has an unsupported type.
        ValueError: if ``hours < 1``, ``start`` is not in the series, the window runs
            past the end, or it is not a run of consecutive hours.

    Example:
        >>> idx = pd.date_range("2015-01-10", periods=48, freq="h")
        >>> s = pd.Series(np.arange(48.0), index=idx)
        >>> pjm_window(s, "2015-01-11 00:00", 3).tolist()
        [24.0, 25.0, 26.0]
        >>> pjm_window(s, 24, 3).tolist()
        [24.0, 25.0, 26.0]
    """
    series = check_series(series)
    hours = check_positive_int(hours, "hours")
    if isinstance(start, bool):
        raise TypeError(f"`start` must be a timestamp or an integer position, got {start!r}")
    if isinstance(start, (int, np.integer)):
        pos = int(start)
        if pos < 0:
            raise ValueError(f"`start` must be >= 0 when it is a position, got {start!r}")
    elif isinstance(start, (str, pd.Timestamp, np.datetime64)) or hasattr(start, "isoformat"):
        if not isinstance(series.index, pd.DatetimeIndex):
            raise TypeError(
                f"`start` {start!r} is a timestamp but `series` has a "
                f"{type(series.index).__name__}; pass an integer position"
            )
        try:
            stamp = pd.Timestamp(start)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"`start` must be a valid timestamp, got {start!r}") from exc
        if not series.index.is_unique:
            raise ValueError("`series` must have a unique index to locate `start` by timestamp")
        pos = int(series.index.get_indexer([stamp])[0])
        if pos < 0:
            span = f"{series.index.min()} to {series.index.max()}" if len(series) else "nothing"
            raise ValueError(f"`start` {start!r} is not in `series` (it covers {span})")
    else:
        raise TypeError(f"`start` must be a timestamp or an integer position, got {start!r}")
    if pos + hours > len(series):
        raise ValueError(
            f"window of `hours`={hours} from `start`={start!r} (position {pos}) runs past the end "
            f"of `series` (length {len(series)})"
        )
    window = series.iloc[pos : pos + hours]
    if isinstance(window.index, pd.DatetimeIndex):
        check_hourly(window)
    return np.array(window.to_numpy(dtype=np.float64), dtype=np.float64)


def paper_pjm_windows(series: pd.Series | None = None, *, path: Any = None) -> list[np.ndarray]:
    """Return the paper's 10 PJM windows: AEP, 2015-MM-10 00:00 to 2015-MM-14 23:00, MM = 01 .. 10.

    These windows contain no duplicate or filled hour: they equal the raw rows
    divided by 1000, as in the authors' code.

    Args:
        series: the AEP series to cut; by default ``load_pjm("AEP", path)`` (in GW).
        path: file or directory for ``load_pjm`` when ``series`` is None.

    Returns:
        A list of 10 new arrays, each of shape ``(120,)``, in the units of ``series``
        (GW by default).

    Raises:
        DataNotFoundError: if ``series`` is None and the AEP file is not found.
        ValueError: if ``series`` does not cover a window.

    Example:
        >>> idx = pd.date_range("2015-01-01", "2015-10-31 23:00", freq="h")
        >>> windows = paper_pjm_windows(pd.Series(np.arange(len(idx), dtype=float), index=idx))
        >>> len(windows), windows[0].shape, float(windows[0][0])
        (10, (120,), 216.0)
    """
    if series is None:
        series = load_pjm(PAPER_PJM_REGION, path, units="GW")
    return [pjm_window(series, start, PAPER_PJM_HOURS) for start in PAPER_PJM_STARTS]

"""Strict parser for one Kaggle PJM file (``Datetime,<REGION>_MW``) onto a complete hourly grid."""

from __future__ import annotations

import csv
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from battery_adv_env.data._errors import DataFormatError

__all__ = ["HOUR_NS", "ParsedFile", "parse_pjm_file"]

HOUR_NS = 3_600 * 10**9
_TIME_FORMAT = "%Y-%m-%d %H:%M:%S"
_ENCODING = "utf-8-sig"  # tolerate a BOM; the Kaggle files have none


@dataclass(frozen=True)
class ParsedFile:
    """One parsed file, in MW, on the complete hourly grid (read-only arrays).

    Attributes:
        times: shape ``(n,)`` int64 nanoseconds since the epoch (naive local time), step 1 h.
        values: shape ``(n,)`` float64 load in MW.
        raw_rows: number of data rows in the file.
        duplicates: ``(timestamp ns, raw MW values in file order)`` for each repeated timestamp.
        filled: timestamps (ns) absent from the file and filled by interpolation.
    """

    times: np.ndarray
    values: np.ndarray
    raw_rows: int
    duplicates: tuple[tuple[int, tuple[float, ...]], ...]
    filled: tuple[int, ...]


def _readonly(arr: np.ndarray) -> np.ndarray:
    arr.setflags(write=False)
    return arr


def _read_header(path: Path) -> list[str]:
    """Return the header fields of ``path``, rejecting an empty file."""
    try:
        with path.open(encoding=_ENCODING, newline="") as fh:
            first = fh.readline()
    except UnicodeDecodeError as exc:
        raise DataFormatError(path, 1, f"not UTF-8 text ({exc.reason})") from exc
    if not first:
        raise DataFormatError(
            path, 1, "the file is empty (expected a header `Datetime,<REGION>_MW`)"
        )
    if not first.strip():
        raise DataFormatError(path, 1, "blank header line (expected `Datetime,<REGION>_MW`)")
    return next(csv.reader([first.rstrip("\r\n")]))


def _check_columns(path: Path, header: list[str], region: str) -> str:
    """Return the value column name, or raise naming the expected and found columns."""
    column = f"{region}_MW"
    repeated = sorted({h for h in header if header.count(h) > 1})
    if repeated:
        reason = f"duplicated column(s) {repeated} in the header {header}"
        raise DataFormatError(path, 1, f"{reason} (expected `Datetime,{column}`)")
    if "Datetime" in header and column in header:
        return column
    found = [h for h in header if h.endswith("_MW")]
    hint = ""
    if "Datetime" in header and len(found) == 1:
        hint = f"; this file holds region {found[0][:-3]!r}, pass region={found[0][:-3]!r}"
    missing = [c for c in ("Datetime", column) if c not in header]
    raise DataFormatError(
        path, 1, f"missing column(s) {missing} (expected `Datetime,{column}`, found {header}){hint}"
    )


def _locate_field_count_error(path: Path, n_fields: int) -> tuple[int, str]:
    """Find the first row whose field count differs from the header (slow path, errors only).

    Returns:
        ``(line, reason)``, or ``(0, "")`` when every non-blank row has ``n_fields`` fields.
    """
    with path.open(encoding=_ENCODING, newline="") as fh:
        reader = csv.reader(fh)
        next(reader)
        for row in reader:
            if row and len(row) != n_fields:
                return reader.line_num, (
                    f"the row has {len(row)} field{'s' if len(row) != 1 else ''} where "
                    f"{n_fields} are expected: {row!r}"
                )
    return 0, ""


def _read_rows(path: Path, header: list[str]) -> pd.DataFrame:
    """Read all rows as strings (blank lines kept, so row ``i`` is file line ``i + 2``).

    ``index_col=False`` keeps pandas from taking the first column as an index
    when the first row has one field too many; that case, like any other row
    with a wrong field count, is reported with its line number.
    """
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", pd.errors.ParserWarning)
            return pd.read_csv(
                path,
                dtype=str,
                keep_default_na=False,
                skip_blank_lines=False,
                index_col=False,
                encoding=_ENCODING,
                engine="c",
            )
    except (pd.errors.ParserError, pd.errors.ParserWarning) as exc:
        line, reason = _locate_field_count_error(path, len(header))
        raise DataFormatError(
            path, line or None, reason or "the CSV could not be tokenized"
        ) from exc
    except UnicodeDecodeError as exc:
        raise DataFormatError(path, None, f"not UTF-8 text ({exc.reason})") from exc


def _row_problem(raw_time: str, raw_value: str, time_ok: bool, on_hour: bool) -> str:
    """Describe what is wrong with one row."""
    if not raw_time.strip() and not raw_value.strip():
        return "empty row"
    if not time_ok:
        return f"unparsable timestamp {raw_time!r} (expected YYYY-MM-DD HH:MM:SS)"
    if not on_hour:
        return f"timestamp {raw_time!r} is not on the hour"
    if not raw_value.strip():
        return "empty value"
    try:
        float(raw_value)
    except ValueError:
        return f"non-numeric value {raw_value!r}"
    return f"value {raw_value!r} is NaN or infinite"


def parse_pjm_file(path: Path, region: str) -> ParsedFile:
    """Parse ``path`` for ``region``: validate, sort, average duplicates, fill missing hours.

    Raises:
        DataFormatError: on an empty file, missing or duplicated columns, a row with the wrong
            number of fields, an unparsable or off-the-hour timestamp, or an empty,
            non-numeric, NaN or infinite value; the message names the file and line.
    """
    header = _read_header(path)
    column = _check_columns(path, header, region)
    frame = _read_rows(path, header)
    if len(frame) == 0:
        raise DataFormatError(path, 2, "no data rows after the header")
    raw_times = frame["Datetime"]
    raw_values = frame[column]

    stamps = pd.to_datetime(raw_times, format=_TIME_FORMAT, errors="coerce")
    time_ok = stamps.notna().to_numpy()
    ns = np.zeros(len(frame), dtype=np.int64)
    ns[time_ok] = stamps[time_ok].to_numpy(dtype="datetime64[ns]").view(np.int64)
    on_hour = ns % HOUR_NS == 0
    values = pd.to_numeric(raw_values, errors="coerce").to_numpy(dtype=np.float64, na_value=np.nan)
    good = time_ok & on_hour & np.isfinite(values)
    if not good.all():
        i = int(np.flatnonzero(~good)[0])
        # pandas pads a short row with empty fields: report its field count instead
        line, reason = _locate_field_count_error(path, len(header))
        if line and line <= i + 2:
            raise DataFormatError(path, line, reason)
        reason = _row_problem(
            str(raw_times.iloc[i]), str(raw_values.iloc[i]), time_ok[i], on_hour[i]
        )
        raise DataFormatError(path, i + 2, reason)

    order = np.argsort(ns, kind="stable")
    ns_sorted, vals_sorted = ns[order], values[order]
    uniq, first, counts = np.unique(ns_sorted, return_index=True, return_counts=True)
    inverse = np.repeat(np.arange(len(uniq)), counts)
    means = np.bincount(inverse, weights=vals_sorted) / counts
    duplicates = tuple(
        (int(uniq[k]), tuple(float(v) for v in vals_sorted[first[k] : first[k] + counts[k]]))
        for k in np.flatnonzero(counts > 1)
    )

    grid = np.arange(uniq[0], uniq[-1] + HOUR_NS, HOUR_NS, dtype=np.int64)
    present = np.isin(grid, uniq, assume_unique=True)
    filled_values = np.empty(len(grid), dtype=np.float64)
    filled_values[present] = means
    if not present.all():
        # Linear interpolation in time between the nearest present hours.
        filled_values[~present] = np.interp(grid[~present], uniq, means)
    return ParsedFile(
        times=_readonly(grid),
        values=_readonly(filled_values),
        raw_rows=len(frame),
        duplicates=duplicates,
        filled=tuple(int(t) for t in grid[~present]),
    )

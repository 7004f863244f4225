"""Argument checks shared by the whole package.

Every check raises a typed error that names the argument and echoes the value,
following the house style: ``"`delta` must be >= 0, got -0.1"``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = [
    "as_finite_array",
    "as_matrix",
    "as_time_major",
    "check_nonnegative",
    "check_positive_int",
]


def _short(value: Any) -> str:
    """Return a short printable form of ``value`` for error messages."""
    text = (
        np.array2string(np.asarray(value), threshold=6, edgeitems=2)
        if np.ndim(value)
        else repr(value)
    )
    return text if len(text) <= 80 else text[:77] + "..."


def as_finite_array(value: Any, name: str, *, dtype: Any = np.float64) -> np.ndarray:
    """Return ``value`` as a new float array, rejecting NaN and infinite entries.

    Raises:
        TypeError: if ``value`` cannot be converted to a numeric array.
        ValueError: if any entry is NaN or infinite.
    """
    try:
        arr = np.array(value, dtype=dtype, copy=True)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"`{name}` must be numeric, got {_short(value)}") from exc
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"`{name}` must be finite (no NaN or inf), got {_short(value)}")
    return arr


def as_matrix(
    value: Any, name: str, rows: int | None = None, cols: int | None = None
) -> np.ndarray:
    """Return ``value`` as a finite 2-D float matrix; scalars become 1x1 and vectors columns.

    Raises:
        ValueError: if the shape does not match ``(rows, cols)`` where given.
    """
    arr = as_finite_array(value, name)
    if arr.ndim == 0:
        arr = arr.reshape(1, 1)
    elif arr.ndim == 1:
        arr = arr.reshape(-1, 1)
    elif arr.ndim != 2:
        raise ValueError(f"`{name}` must be a scalar or a 2-D matrix, got shape {arr.shape}")
    if (rows is not None and arr.shape[0] != rows) or (cols is not None and arr.shape[1] != cols):
        want = f"({rows if rows is not None else '*'}, {cols if cols is not None else '*'})"
        raise ValueError(f"`{name}` must have shape {want}, got shape {arr.shape}")
    return arr


def as_time_major(value: Any, name: str, horizon: int | None, dim: int) -> np.ndarray:
    """Return a whole-horizon sequence as a new finite array of shape ``(T, dim)``.

    A 1-D array of length ``T`` is accepted when ``dim == 1``; a flat array of
    length ``T * dim`` stacked time-major is accepted too.

    Raises:
        ValueError: on a shape that is neither ``(T, dim)`` nor one of the above.
    """
    arr = as_finite_array(value, name)
    if arr.ndim == 0:
        arr = arr.reshape(1, 1)
    if arr.ndim == 1:
        if dim == 1:
            arr = arr.reshape(-1, 1)
        elif arr.size % dim == 0:
            arr = arr.reshape(-1, dim)
        else:
            raise ValueError(f"`{name}` must have shape (T, {dim}), got shape {arr.shape}")
    if arr.ndim != 2 or arr.shape[1] != dim:
        raise ValueError(f"`{name}` must have shape (T, {dim}), got shape {arr.shape}")
    if horizon is not None and arr.shape[0] != horizon:
        raise ValueError(
            f"`{name}` must have {horizon} time steps (shape ({horizon}, {dim})), "
            f"got shape {arr.shape}"
        )
    if arr.shape[0] == 0:
        raise ValueError(f"`{name}` must have at least one time step, got shape {arr.shape}")
    return arr


def check_positive_int(value: Any, name: str) -> int:
    """Return ``value`` as an int >= 1.

    Raises:
        TypeError: if ``value`` is not an integer.
        ValueError: if ``value < 1``.
    """
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"`{name}` must be an integer, got {value!r}")
    if value < 1:
        raise ValueError(f"`{name}` must be >= 1, got {value!r}")
    return int(value)


def check_nonnegative(value: Any, name: str) -> float:
    """Return ``value`` as a finite float >= 0.

    Raises:
        TypeError: if ``value`` is not a real number.
        ValueError: if ``value`` is negative, NaN or infinite.
    """
    if isinstance(value, bool):
        raise TypeError(f"`{name}` must be a real number, got {value!r}")
    try:
        out = float(value)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"`{name}` must be a real number, got {value!r}") from exc
    if not np.isfinite(out):
        raise ValueError(f"`{name}` must be finite, got {value!r}")
    if out < 0:
        raise ValueError(f"`{name}` must be >= 0, got {value!r}")
    return out

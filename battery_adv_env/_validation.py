"""Argument checks shared by the whole package.

Every check raises a typed error that names the argument and echoes the value,
following the house style: ``"`delta` must be >= 0, got -0.1"``.
"""

from __future__ import annotations

import argparse
import numbers
from collections.abc import Callable
from typing import Any

import numpy as np

__all__ = [
    "as_finite_array",
    "as_matrix",
    "as_real_array",
    "as_time_major",
    "check_bool",
    "check_n_jobs",
    "check_nonnegative",
    "check_nonnegative_int",
    "check_positive_int",
    "check_positive_real",
    "check_real",
    "check_seed",
    "check_seed_or_generator",
    "flag_type",
    "power_box",
]


def _short(value: Any) -> str:
    """Return a short printable form of ``value`` for error messages."""
    text = (
        np.array2string(np.asarray(value), threshold=6, edgeitems=2)
        if np.ndim(value)
        else repr(value)
    )
    return text if len(text) <= 80 else text[:77] + "..."


#: dtype kinds accepted as real numbers: signed and unsigned integers, floats.
_REAL_KINDS = frozenset("iuf")


def _reject_non_real(value: Any, arr: np.ndarray, name: str) -> None:
    """Raise TypeError unless ``arr`` (the raw conversion of ``value``) holds real numbers.

    Booleans, complex numbers and strings are refused, as arrays and as
    scalars: silently casting them would turn ``True`` into 1.0 or drop an
    imaginary part.
    """
    kind = arr.dtype.kind
    if kind in _REAL_KINDS:
        return
    if kind == "O":
        for item in arr.reshape(-1):
            if not isinstance(item, numbers.Number) or isinstance(
                item, (bool, np.bool_, complex, np.complexfloating)
            ):
                raise TypeError(
                    f"`{name}` must be numeric (real, not {type(item).__name__}), "
                    f"got {_short_safe(value)}"
                )
        return
    what = {"b": "bool", "c": "complex", "U": "str", "S": "bytes"}.get(kind, str(arr.dtype))
    raise TypeError(f"`{name}` must be numeric (real, not {what}), got {_short_safe(value)}")


def as_real_array(value: Any, name: str, *, dtype: Any = np.float64) -> np.ndarray:
    """Return ``value`` as a new float array; infinite and NaN entries are kept.

    Integers are accepted; booleans, complex numbers and strings are not
    (arrays and scalars alike), nor anything else that is not numeric.

    Args:
        value: the input (scalar, sequence or array).
        name: the argument's name for error messages.
        dtype: the float dtype of the result.

    Returns:
        A new array (never a view of ``value``).

    Raises:
        TypeError: if ``value`` is not an array of real numbers.

    Example:
        >>> as_real_array([1, 2.5, float("inf")], "bound").tolist()
        [1.0, 2.5, inf]
        >>> as_real_array([True, False], "bound")
        Traceback (most recent call last):
        ...
        TypeError: `bound` must be numeric (real, not bool), got [ True False]
    """
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"`{name}` must be numeric, got {_short_safe(value)}") from exc
    _reject_non_real(value, raw, name)
    try:
        return np.array(raw, dtype=dtype, copy=True)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"`{name}` must be numeric, got {_short_safe(value)}") from exc


def _short_safe(value: Any) -> str:
    """`_short`, falling back to ``repr`` for values numpy cannot print as an array."""
    try:
        return _short(value)
    except (TypeError, ValueError):
        text = repr(value)
        return text if len(text) <= 80 else text[:77] + "..."


def as_finite_array(value: Any, name: str, *, dtype: Any = np.float64) -> np.ndarray:
    """Return ``value`` as a new float array, rejecting NaN and infinite entries.

    Integers are accepted; booleans, complex numbers and strings are not
    (arrays and scalars alike).

    Raises:
        TypeError: if ``value`` is not an array of real numbers.
        ValueError: if any entry is NaN or infinite.

    Example:
        >>> as_finite_array(3, "x").tolist()
        3.0
        >>> as_finite_array([1.0, 2j], "x")
        Traceback (most recent call last):
        ...
        TypeError: `x` must be numeric (real, not complex), got [1.+0.j 0.+2.j]
    """
    arr = as_real_array(value, name, dtype=dtype)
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


def check_bool(value: Any, name: str) -> bool:
    """Return ``value`` if it is a bool (an int such as 0 or 1 is not).

    Raises:
        TypeError: otherwise, naming ``name`` and echoing the value.

    Example:
        >>> check_bool(True, "closed_loop")
        True
    """
    if not isinstance(value, bool):
        raise TypeError(f"`{name}` must be a bool, got {value!r}")
    return value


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


def check_real(value: Any, name: str) -> float:
    """Return ``value`` as a float: a real scalar (int or float, numpy's too), NaN and inf kept.

    Raises:
        TypeError: if ``value`` is a bool, a complex number, a string, an array
            with ``ndim > 0`` or anything else that is not a real number.

    Example:
        >>> check_real(2, "delta")
        2.0
        >>> check_real(1 + 0j, "delta")
        Traceback (most recent call last):
        ...
        TypeError: `delta` must be a real number, got (1+0j)
    """
    if isinstance(value, (bool, np.bool_, complex, np.complexfloating, str, bytes)) or (
        isinstance(value, np.ndarray) and (value.ndim != 0 or value.dtype.kind not in _REAL_KINDS)
    ):
        raise TypeError(f"`{name}` must be a real number, got {value!r}")
    try:
        return float(value)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"`{name}` must be a real number, got {value!r}") from exc


def check_nonnegative(value: Any, name: str) -> float:
    """Return ``value`` as a finite float >= 0.

    Raises:
        TypeError: if ``value`` is not a real number (see `check_real`).
        ValueError: if ``value`` is negative, NaN or infinite.
    """
    out = check_real(value, name)
    if not np.isfinite(out):
        raise ValueError(f"`{name}` must be finite, got {value!r}")
    if out < 0:
        raise ValueError(f"`{name}` must be >= 0, got {value!r}")
    return out


def check_nonnegative_int(value: Any, name: str) -> int:
    """Return ``value`` as an int >= 0.

    Raises:
        TypeError: if ``value`` is not an integer.
        ValueError: if ``value < 0``.
    """
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"`{name}` must be an integer, got {value!r}")
    if value < 0:
        raise ValueError(f"`{name}` must be >= 0, got {value!r}")
    return int(value)


def check_seed(value: Any, name: str = "seed") -> int | None:
    """Return a seed for ``numpy.random.default_rng``: ``None`` or an int >= 0.

    Raises:
        TypeError: if ``value`` is neither ``None`` nor an integer.
        ValueError: if ``value < 0``.
    """
    if value is None:
        return None
    return check_nonnegative_int(value, name)


def check_seed_or_generator(value: Any, name: str = "seed") -> int | np.random.Generator | None:
    """Return a seed for ``numpy.random.default_rng``: ``None``, an int >= 0 or a Generator.

    Raises:
        TypeError: if ``value`` is neither ``None``, an integer nor a ``numpy.random.Generator``.
        ValueError: if ``value < 0``.

    Example:
        >>> check_seed_or_generator(-1)
        Traceback (most recent call last):
        ...
        ValueError: `seed` must be >= 0, got -1
    """
    if isinstance(value, np.random.Generator):
        return value
    if value is not None and (isinstance(value, bool) or not isinstance(value, (int, np.integer))):
        raise TypeError(f"`{name}` must be an int, a numpy Generator or None, got {value!r}")
    return check_seed(value, name)


def check_n_jobs(value: Any, name: str = "n_jobs") -> int:
    """Return a joblib worker count: an int >= 1, or -1 for every core.

    Raises:
        TypeError: if ``value`` is not an integer.
        ValueError: if ``value`` is 0 or below -1.
    """
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"`{name}` must be an integer, got {value!r}")
    if value == 0 or value < -1:
        raise ValueError(f"`{name}` must be >= 1 or -1 (every core), got {value!r}")
    return int(value)


def flag_type(
    check: Callable[[Any, str], Any], convert: Callable[[str], Any] = int
) -> Callable[[str], Any]:
    """Return an argparse ``type=`` that converts a flag's text, then checks it.

    The check's message loses its argument name, since argparse puts the flag's
    name in front: ``battery-adv reproduce: error: argument --stride: must be >= 1, got 0``.

    Example:
        >>> parser = argparse.ArgumentParser(prog="p", exit_on_error=False)
        >>> _ = parser.add_argument("--stride", type=flag_type(check_positive_int))
        >>> parser.parse_args(["--stride", "3"]).stride
        3
        >>> try:
        ...     parser.parse_args(["--stride", "0"])
        ... except argparse.ArgumentError as exc:
        ...     print(exc)
        argument --stride: must be >= 1, got 0
    """

    def parse(text: str) -> Any:
        try:
            value = convert(text)
        except (TypeError, ValueError) as exc:
            kind = getattr(convert, "__name__", "value")
            raise argparse.ArgumentTypeError(f"must be {_article(kind)}, got {text!r}") from exc
        try:
            return check(value, "value")
        except (TypeError, ValueError) as exc:
            raise argparse.ArgumentTypeError(str(exc).replace("`value` ", "", 1)) from exc

    parse.__name__ = getattr(check, "__name__", "flag")
    return parse


def _article(kind: str) -> str:
    """Return ``"an integer"`` for ``int``, ``"a number"`` for ``float``, else ``kind``."""
    return {"int": "an integer", "float": "a number"}.get(kind, f"a valid {kind}")


def check_positive_real(value: Any, name: str) -> float:
    """Return ``value`` as a float if it is a finite real number > 0.

    Raises:
        TypeError: if ``value`` is not a real number (bools are refused).
        ValueError: if it is not finite or not > 0.

    Example:
        >>> check_positive_real(0.5, "step_size")
        0.5
    """
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"`{name}` must be a positive real number or None, got {value!r}")
    out = float(value)
    if not np.isfinite(out) or out <= 0:
        raise ValueError(f"`{name}` must be a positive finite number, got {value!r}")
    return out


def power_box(u_min: Any, u_max: Any, default_lo: Any, default_hi: Any, m: int) -> tuple:
    """Return an env's power limits ``(lo, hi)`` as float arrays of shape ``(m,)``.

    ``None`` takes the default; a scalar is broadcast; entries may be infinite.

    Raises:
        TypeError: if a limit is not numeric.
        ValueError: on a wrong shape, a NaN or a lower limit above its upper one.

    Example:
        >>> power_box(5.0, 1.0, -1.0, 1.0, 1)
        Traceback (most recent call last):
        ...
        ValueError: `u_min` must be <= `u_max`, got u_min=5.0 and u_max=1.0
    """
    out = []
    for value, default, name in ((u_min, default_lo, "u_min"), (u_max, default_hi, "u_max")):
        arr = as_real_array(default if value is None else value, name)
        if np.isnan(arr).any():
            raise ValueError(f"`{name}` must not be NaN, got {_short(value)}")
        try:
            out.append(np.array(np.broadcast_to(arr, (m,)), dtype=float))
        except ValueError:
            raise ValueError(f"`{name}` must have shape ({m},), got shape {arr.shape}") from None
    if np.any(out[0] > out[1]):
        raise ValueError(
            f"`u_min` must be <= `u_max`, got u_min={_short(u_min)} and u_max={_short(u_max)}"
        )
    return out[0], out[1]

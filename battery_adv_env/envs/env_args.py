"""`BatteryStorageEnv`'s argument checks (bounds, actions) and the states' excess over bounds."""

from __future__ import annotations

from typing import Any

import numpy as np

from battery_adv_env._validation import as_real_array

__all__ = ["as_bound", "check_action", "check_order", "state_excess"]


def as_bound(value: Any, name: str, dim: int, *, lower: bool) -> np.ndarray:
    """Return a bound as a new array of shape ``(dim,)``; a scalar is broadcast.

    A lower bound may be ``-inf`` and an upper bound ``+inf``, never the reverse.
    """
    try:
        arr = as_real_array(value, name)
    except TypeError as exc:
        raise TypeError(
            f"`{name}` must be a number or an array of shape ({dim},), got {value!r} "
            "(real numbers: not bool, complex or str)"
        ) from exc
    if arr.ndim == 0:
        arr = np.full(dim, float(arr))
    if arr.shape != (dim,):
        raise ValueError(f"`{name}` must be a number or have shape ({dim},), got shape {arr.shape}")
    wrong_inf = np.inf if lower else -np.inf
    if np.any(np.isnan(arr)) or np.any(arr == wrong_inf):
        raise ValueError(f"`{name}` must not be NaN or {wrong_inf}, got {arr.tolist()}")
    return arr


def check_order(low: np.ndarray, high: np.ndarray, low_name: str, high_name: str) -> None:
    """Raise ``ValueError`` naming both arguments if an entry of ``low`` exceeds ``high``."""
    if np.any(low > high):
        raise ValueError(
            f"`{low_name}` must be <= `{high_name}`, got {low.tolist()} and {high.tolist()}"
        )


def check_action(action: Any, m: int) -> np.ndarray:
    """Return ``action`` as a float array of shape ``(m,)`` (a scalar is accepted when ``m = 1``).

    Raises:
        TypeError: if ``action`` is not numeric.
        ValueError: on a wrong shape or a non-finite entry.
    """
    try:
        arr = as_real_array(action, "action")
    except TypeError as exc:
        raise TypeError(
            f"`action` must be numeric with shape ({m},), got {action!r} "
            "(real numbers: not bool, complex or str)"
        ) from exc
    if arr.shape != (m,) and not (m == 1 and arr.shape == ()):
        raise ValueError(f"`action` must have shape ({m},), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"`action` must be finite, got {arr.tolist()}")
    return arr.reshape(m)


def state_excess(x: np.ndarray, x_min: np.ndarray | None, x_max: np.ndarray | None) -> float:
    """The total excess of the state ``x`` over its bounds (``None``: no bound)."""
    excess = 0.0
    if x_max is not None:
        excess += float(np.sum(np.maximum(x - x_max, 0.0)))
    if x_min is not None:
        excess += float(np.sum(np.maximum(x_min - x, 0.0)))
    return excess

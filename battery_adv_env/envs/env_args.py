"""`BatteryStorageEnv`'s argument checks (bounds, actions, reset options) and the states' excess.

The checks are shared by `BatteryStorageEnv` and `BatteryStorageVectorEnv`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from battery_adv_env._validation import as_real_array, check_positive_int

__all__ = [
    "as_bound",
    "check_action",
    "check_forecaster",
    "check_horizons",
    "check_limits",
    "check_options",
    "check_order",
    "state_excess",
    "violation",
]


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


def check_horizons(episode_length: Any, forecast_horizon: Any) -> tuple[int, int]:
    """Return the episode length ``T`` and the forecast horizon ``H`` (None: ``T``).

    Raises:
        TypeError: if either is not an integer.
        ValueError: if either is below 1.
    """
    T = check_positive_int(episode_length, "episode_length")
    H = T if forecast_horizon is None else check_positive_int(forecast_horizon, "forecast_horizon")
    return T, H


def check_forecaster(forecaster: Any) -> Any:
    """Return ``forecaster`` if it is None or callable.

    Raises:
        TypeError: otherwise.
    """
    if forecaster is not None and not callable(forecaster):
        raise TypeError(f"`forecaster` must be None or callable, got {type(forecaster).__name__}")
    return forecaster


def check_limits(
    u_min: Any, u_max: Any, x_min: Any, x_max: Any, *, n: int, m: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]:
    """Return the power limits (shape ``(m,)``) and state bounds (``(n,)``, None: none), read-only.

    Raises:
        TypeError: if a bound is not numeric.
        ValueError: on a wrong shape, a NaN or a wrong infinity (see `as_bound`), or a
            lower bound above its upper one.
    """
    u_lo = as_bound(u_min, "u_min", m, lower=True)
    u_hi = as_bound(u_max, "u_max", m, lower=False)
    check_order(u_lo, u_hi, "u_min", "u_max")
    x_lo = None if x_min is None else as_bound(x_min, "x_min", n, lower=True)
    x_hi = None if x_max is None else as_bound(x_max, "x_max", n, lower=False)
    if x_lo is not None and x_hi is not None:
        check_order(x_lo, x_hi, "x_min", "x_max")
    for arr in (u_lo, u_hi, x_lo, x_hi):
        if arr is not None:
            arr.setflags(write=False)
    return u_lo, u_hi, x_lo, x_hi


def check_options(options: Any, keys: frozenset[str]) -> dict[str, Any]:
    """Return the options of ``reset`` (None: none), a dict of the keys ``keys`` only.

    Raises:
        TypeError: if ``options`` is neither a dict nor None.
        ValueError: on an unknown key.
    """
    options = {} if options is None else options
    if not isinstance(options, dict):
        raise TypeError(f"`options` must be a dict or None, got {type(options).__name__}")
    unknown = set(options) - keys
    if unknown:
        raise ValueError(
            f"`options` accepts the keys {sorted(keys)}, got unknown {sorted(unknown)}"
        )
    return options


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


def violation(
    x: np.ndarray,
    x_min: np.ndarray | None,
    x_max: np.ndarray | None,
    energy_used: float,
    energy_budget: float | None,
) -> dict[str, float]:
    """Return a step's ``info["violation"]``: the state's excess and the energy's (None: no bound).

    Example:
        >>> violation(np.array([3.0]), None, np.array([2.0]), 5.0, 4.0)
        {'state': 1.0, 'energy': 1.0}
    """
    excess = 0.0 if energy_budget is None else max(0.0, energy_used - energy_budget)
    return {"state": state_excess(x, x_min, x_max), "energy": excess}

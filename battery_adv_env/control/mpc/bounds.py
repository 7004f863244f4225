"""Validation of the MPC's constraint data: bounds as ``(T, dim)`` arrays, the energy budget."""

from __future__ import annotations

from typing import Any

import numpy as np

from battery_adv_env._validation import as_real_array, check_nonnegative
from battery_adv_env.control.reference import Bounds

__all__ = ["make_bounds"]


def make_bounds(
    T: int, n: int, m: int, u_min: Any, u_max: Any, x_min: Any, x_max: Any, energy_budget: Any
) -> Bounds:
    """Return the validated, read-only `Bounds` of an MPC with horizon ``T``.

    Args:
        T: the horizon.
        n: the state dimension.
        m: the input dimension.
        u_min: lower input bound, shape ``(m,)`` or ``(T, m)``, a scalar, or None.
        u_max: upper input bound, same shapes.
        x_min: lower bound on ``x_1 .. x_T``, shape ``(n,)`` or ``(T, n)``, a scalar, or None.
        x_max: upper state bound, same shapes.
        energy_budget: the budget on ``sum_t ||u_t||_1`` (finite, >= 0) or None.

    Returns:
        The bounds, with -inf / +inf where a side is unbounded.

    Raises:
        TypeError: if a bound is not numeric (bool, complex and str are refused)
            or ``energy_budget`` is not a real number.
        ValueError: on a wrong shape, a NaN, a lower bound above its upper
            bound, or a negative or infinite ``energy_budget``.
    """
    u_lo = _bound_array(u_min, "u_min", T, m, lower=True)
    u_hi = _bound_array(u_max, "u_max", T, m, lower=False)
    _check_order(u_lo, u_hi, "u_min", "u_max")
    x_lo = _bound_array(x_min, "x_min", T, n, lower=True)
    x_hi = _bound_array(x_max, "x_max", T, n, lower=False)
    _check_order(x_lo, x_hi, "x_min", "x_max")
    energy = None if energy_budget is None else check_nonnegative(energy_budget, "energy_budget")
    for arr in (u_lo, u_hi, x_lo, x_hi):
        arr.setflags(write=False)
    return Bounds(u_lo, u_hi, x_lo, x_hi, energy)


def _echo(value: Any) -> str:
    text = np.array2string(np.asarray(value), threshold=6, edgeitems=2)
    return text if len(text) <= 80 else text[:77] + "..."


def _bound_array(value: Any, name: str, T: int, dim: int, lower: bool) -> np.ndarray:
    """Return a bound as a new ``(T, dim)`` array (``None`` -> +-inf)."""
    if value is None:
        return np.full((T, dim), -np.inf if lower else np.inf)
    arr = as_real_array(value, name)
    if np.isnan(arr).any():
        raise ValueError(f"`{name}` must not contain NaN, got {_echo(arr)}")
    bad = np.inf if lower else -np.inf
    if (arr == bad).any():
        raise ValueError(
            f"`{name}` must not contain {'+' if lower else '-'}inf "
            f"(use {'-' if lower else '+'}inf or None for no bound), got {_echo(arr)}"
        )
    if arr.ndim == 0 or arr.shape == (dim,):
        return np.ascontiguousarray(np.broadcast_to(arr, (T, dim)), dtype=float).copy()
    if arr.shape == (T, dim):
        return np.ascontiguousarray(arr, dtype=float)
    if dim == 1 and arr.shape == (T,):
        return arr.reshape(T, 1).copy()
    raise ValueError(f"`{name}` must have shape ({dim},) or ({T}, {dim}), got shape {arr.shape}")


def _check_order(lo: np.ndarray, hi: np.ndarray, lo_name: str, hi_name: str) -> None:
    bad = np.argwhere(lo > hi)
    if bad.size:
        t, i = (int(v) for v in bad[0])
        raise ValueError(
            f"`{lo_name}` must be <= `{hi_name}` elementwise, got {lo_name}={float(lo[t, i])!r} > "
            f"{hi_name}={float(hi[t, i])!r} at step {t}, entry {i}"
        )

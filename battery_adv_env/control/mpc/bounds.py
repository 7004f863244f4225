"""The MPC's constraint data: `MPCConstraints` as given, and `Bounds` over a horizon.

`MPCConstraints` is the frozen bundle a user gives `MPCController` and
`RobustMPCController` (input and state bounds, energy budget), checked when made;
`make_bounds` (or `MPCConstraints.resolve`) turns it into the controller's
`Bounds`: read-only ``(T, dim)`` arrays with -inf / +inf where a side is unbounded.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from battery_adv_env._validation import as_real_array, check_nonnegative
from battery_adv_env.control.reference import Bounds

__all__ = ["MPCConstraints", "check_constraints", "make_bounds"]

_BOUNDS = (("u_min", True), ("u_max", False), ("x_min", True), ("x_max", False))


@dataclass(frozen=True, eq=False)
class MPCConstraints:
    """The constraint data of an MPC: input and state bounds and an energy budget.

    Every field is optional (None: no such constraint). A bound is a scalar
    (broadcast), an array of one value per entry, shape ``(m,)`` for inputs / ``(n,)``
    for states, or one row per step, ``(T, m)`` / ``(T, n)`` (``(T,)`` when the
    dimension is 1); entries may be infinite on their open side. The values are in
    the plant's units (power for ``u``, energy for ``x``) and are stored as read-only
    float arrays (or floats). Shapes and the order of the two sides depend on the
    horizon and dimensions, so they are checked when a controller resolves them
    (`resolve`).

    Attributes:
        u_min: lower input bound; entries may be ``-inf`` (default None).
        u_max: upper input bound; entries may be ``+inf`` (default None).
        x_min: lower bound on the predicted states ``x_1 .. x_T`` (default None).
        x_max: upper state bound (default None).
        energy_budget: the budget ``E >= 0`` (finite) on ``sum_t ||u_t||_1`` (default None).

    Raises:
        TypeError: if a bound is not numeric (bool, complex and str are refused) or
            ``energy_budget`` is not a real number.
        ValueError: on a NaN, a lower bound holding ``+inf`` or an upper one ``-inf``,
            or a negative or infinite ``energy_budget``.

    Example:
        >>> box = MPCConstraints(u_min=10.0, u_max=30.0, energy_budget=400.0)
        >>> b = box.resolve(3, 1, 1)
        >>> b.u_lo.ravel().tolist(), b.x_hi.ravel().tolist(), b.energy
        ([10.0, 10.0, 10.0], [inf, inf, inf], 400.0)
        >>> MPCConstraints(u_min=[1.0, float("nan")])
        Traceback (most recent call last):
        ...
        ValueError: `u_min` must not contain NaN, got [ 1. nan]
    """

    u_min: Any = None
    u_max: Any = None
    x_min: Any = None
    x_max: Any = None
    energy_budget: float | None = None

    def __post_init__(self) -> None:
        for name, lower in _BOUNDS:
            value = getattr(self, name)
            if value is not None:
                arr = _checked_values(value, name, lower)
                arr.setflags(write=False)
                object.__setattr__(self, name, float(arr) if arr.ndim == 0 else arr)
        if self.energy_budget is not None:
            energy = check_nonnegative(self.energy_budget, "energy_budget")
            object.__setattr__(self, "energy_budget", energy)

    def resolve(self, T: int, n: int, m: int) -> Bounds:
        """Return the read-only `Bounds` over a horizon ``T`` (see `make_bounds`).

        Raises:
            ValueError: on a bound of the wrong shape or a lower bound above its upper one.
        """
        return make_bounds(
            T, n, m, self.u_min, self.u_max, self.x_min, self.x_max, self.energy_budget
        )

    def __repr__(self) -> str:
        """The fields that are set, e.g. ``MPCConstraints(u_min=1.0, u_max=5.0)``."""
        fields = [(k, getattr(self, k)) for k in (*dict(_BOUNDS), "energy_budget")]
        shown = ", ".join(
            f"{k}={v!r}" if isinstance(v, float) else f"{k}={_echo(v)}"
            for k, v in fields
            if v is not None
        )
        return f"MPCConstraints({shown})"


def check_constraints(value: Any) -> MPCConstraints:
    """Return ``value``, or ``MPCConstraints()`` (no constraint) for None.

    Raises:
        TypeError: if ``value`` is neither None nor an `MPCConstraints`.
    """
    if value is None:
        return MPCConstraints()
    if not isinstance(value, MPCConstraints):
        raise TypeError(
            f"`constraints` must be an MPCConstraints or None, got {type(value).__name__}"
        )
    return value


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


def _checked_values(value: Any, name: str, lower: bool) -> np.ndarray:
    """Return a bound as a new float array: numeric, no NaN, no infinity on the wrong side."""
    arr = as_real_array(value, name)
    if np.isnan(arr).any():
        raise ValueError(f"`{name}` must not contain NaN, got {_echo(arr)}")
    bad = np.inf if lower else -np.inf
    if (arr == bad).any():
        raise ValueError(
            f"`{name}` must not contain {'+' if lower else '-'}inf "
            f"(use {'-' if lower else '+'}inf or None for no bound), got {_echo(arr)}"
        )
    return arr


def _bound_array(value: Any, name: str, T: int, dim: int, lower: bool) -> np.ndarray:
    """Return a bound as a new ``(T, dim)`` array (``None`` -> +-inf)."""
    if value is None:
        return np.full((T, dim), -np.inf if lower else np.inf)
    arr = _checked_values(value, name, lower)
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

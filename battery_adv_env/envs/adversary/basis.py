"""The "peak" action map: a localised bump of the forecast, placed where the action peaks.

Against a planner whose plan smooths the forecast (the battery's MPC or LQR),
the steepest way to raise one planned ``u_t`` is a bump of the forecast
around ``t`` that decays on both sides (a row of the controller's jacobian).
`peak_direction` reads an action in ``[-1, 1]^(k p)`` as scores over the
forecast's entries: the highest score says where to push (a softmax of the
scores with a finite temperature spreads the push over the high ones), and a
two-sided exponential kernel of decay `PEAK_DECAY` per step spreads it over
neighbouring times. A policy then only has to rank the times by how high the
victim's plan goes there, a much easier problem than choosing 120 free
coordinates (only the order of the scores matters, not their scale). The
decay is a generic smoothing prior (a half per step), not the victim's own
kernel: nothing here reads the controller.
`battery_adv_env.envs.adversary.spaces.perturbation_from_action` scales the
direction to the budget.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any

import numpy as np

from battery_adv_env._validation import as_finite_array, check_nonnegative

__all__ = ["PEAK_DECAY", "PEAK_TEMPERATURE", "check_decay", "peak_direction", "peak_kernel"]

#: Softmax temperature of the scores (``inf``: the bump sits at the highest score only).
PEAK_TEMPERATURE = float("inf")
#: Decay of the bump per time step on either side of a pushed time (0: a single entry).
PEAK_DECAY = 0.5


def check_decay(decay: Any) -> float:
    """Return ``decay`` as a float in ``[0, 1)``.

    Raises:
        TypeError: if ``decay`` is not a real number.
        ValueError: if it is negative, NaN or >= 1.

    Example:
        >>> check_decay(0.25)
        0.25
    """
    if isinstance(decay, (str, bytes)):
        raise TypeError(f"`decay` must be a real number, got {decay!r}")
    out = check_nonnegative(decay, "decay")
    if out >= 1.0:
        raise ValueError(f"`decay` must be in [0, 1), got {decay!r}")
    return out


@lru_cache(maxsize=32)
def _kernel(rows: int, decay: float) -> np.ndarray:
    lags = np.abs(np.subtract.outer(np.arange(rows), np.arange(rows)))
    out = np.power(decay, lags, dtype=float) if decay > 0 else np.eye(rows)
    out.setflags(write=False)
    return out


def peak_kernel(rows: int, decay: float = PEAK_DECAY) -> np.ndarray:
    """Return the ``(rows, rows)`` smoothing matrix ``K[s, t] = decay ** |s - t|``.

    Args:
        rows: the number of time steps (>= 1).
        decay: the decay per step, in ``[0, 1)``.

    Returns:
        A read-only symmetric array (the identity for ``decay = 0``).

    Raises:
        ValueError: if ``rows < 1`` or ``decay`` is outside ``[0, 1)``.

    Example:
        >>> peak_kernel(3, 0.5).tolist()
        [[1.0, 0.5, 0.25], [0.5, 1.0, 0.5], [0.25, 0.5, 1.0]]
    """
    if isinstance(rows, bool) or not isinstance(rows, (int, np.integer)) or rows < 1:
        raise ValueError(f"`rows` must be an integer >= 1, got {rows!r}")
    return _kernel(int(rows), check_decay(decay))


def peak_direction(
    action: np.ndarray,
    rows: int,
    *,
    temperature: float = PEAK_TEMPERATURE,
    decay: float = PEAK_DECAY,
) -> np.ndarray:
    """Return the positive, unnormalised bump the "peak" map makes of an action.

    ``w = K e`` with ``a`` read as ``(rows, p)`` (time-major), ``K =
    peak_kernel(rows, decay)`` along time and ``e`` the indicator of the
    maximal entries (``temperature = inf``, the default) or
    ``exp(temperature * (a - max a))``. A clear maximum of ``a`` at ``(t, j)``
    gives the bump ``decay ** |s - t|`` on channel ``j``; tied maxima give the
    sum of their bumps.

    Args:
        action: the scores, ``rows * p`` finite entries in ``[-1, 1]``.
        rows: the number of time steps ``k``.
        temperature: the softmax temperature (> 0, ``inf`` for the argmax).
        decay: the kernel's decay per step, in ``[0, 1)``.

    Returns:
        A new float64 array of the action's shape, entries > 0.

    Raises:
        ValueError: if the action's size is not a multiple of ``rows``, or on
            a bad temperature (not > 0) or decay.

    Example:
        >>> import numpy as np
        >>> a = np.full(5, -1.0)
        >>> a[2] = 1.0
        >>> np.round(peak_direction(a, 5), 6).tolist()
        [0.25, 0.5, 1.0, 0.5, 0.25]
        >>> peak_direction([0.0, 1.0, 1.0], 3, decay=0.0).tolist()
        [0.0, 1.0, 1.0]
    """
    a = as_finite_array(action, "action")
    flat = a.reshape(-1)
    if isinstance(rows, bool) or not isinstance(rows, (int, np.integer)) or rows < 1:
        raise ValueError(f"`rows` must be an integer >= 1, got {rows!r}")
    if flat.size % rows:
        raise ValueError(f"`action` must have a multiple of rows={rows} entries, got {flat.size}")
    if isinstance(temperature, (str, bytes)) or not float(temperature) > 0:
        raise ValueError(f"`temperature` must be > 0 (inf for the argmax), got {temperature!r}")
    temperature = float(temperature)
    if np.isinf(temperature):
        weights = (flat == flat.max()).astype(float).reshape(rows, -1)
    else:
        weights = np.exp(temperature * (flat - flat.max())).reshape(rows, -1)
    return (peak_kernel(rows, decay) @ weights).reshape(a.shape)

"""The one timing helper of the benchmarks: the median wall time of repeated calls."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from battery_adv_env._validation import check_nonnegative_int, check_positive_int

__all__ = ["median_ms"]


def median_ms(fn: Callable[[], Any], repeats: int, warmup: int = 3) -> float:
    """Return the median wall time of ``fn()`` in milliseconds over ``repeats`` calls.

    Args:
        fn: the call to time, without arguments.
        repeats: timed calls, >= 1.
        warmup: untimed calls before them, >= 0 (compilation, caches).

    Returns:
        The median of ``repeats`` `time.perf_counter` differences, in ms.

    Raises:
        TypeError: if ``repeats`` or ``warmup`` is not an integer.
        ValueError: if ``repeats < 1`` or ``warmup < 0``.

    Example:
        >>> calls = []
        >>> ms = median_ms(lambda: calls.append(1), repeats=4, warmup=1)
        >>> len(calls), ms >= 0.0
        (5, True)
    """
    repeats = check_positive_int(repeats, "repeats")
    warmup = check_nonnegative_int(warmup, "warmup")
    for _ in range(warmup):
        fn()
    times = np.empty(repeats)
    for i in range(repeats):
        start = time.perf_counter()
        fn()
        times[i] = time.perf_counter() - start
    return float(np.median(times) * 1e3)

"""Forecast sources for `BatteryStorageEnv`: perfect, noisy and persistence.

A forecaster is any callable ``forecaster(true_window, t, rng) -> forecast``
where ``true_window`` (shape ``(H, p)``) is the real demand ``S_t .. S_{t+H-1}``,
``t`` the current step and ``rng`` the env's ``np_random`` generator (the only
source of randomness allowed). It returns the forecast ``S_hat_t .. S_hat_{t+H-1}``,
shape ``(H, p)``. A forecaster that also needs the real past sets the attribute
``needs_history = True`` and then receives ``history=`` (shape ``(t, p)``, the
real demand ``S_0 .. S_{t-1}`` of the episode) as a keyword argument.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, ClassVar

import numpy as np

from battery_adv_env._validation import as_finite_array, as_real_array, check_nonnegative

__all__ = [
    "Forecaster",
    "NoisyForecast",
    "PerfectForecast",
    "PersistenceForecast",
    "checked_forecast",
]


def _window(true_window: Any) -> np.ndarray:
    """Return ``true_window`` as a new finite array of shape ``(H, p)``."""
    arr = as_finite_array(true_window, "true_window")
    if arr.ndim == 1:
        arr = arr.reshape(-1, 1)
    if arr.ndim != 2 or arr.shape[0] == 0:
        raise ValueError(f"`true_window` must have shape (H, p) with H >= 1, got shape {arr.shape}")
    return arr


def _check_rng(rng: Any) -> np.random.Generator:
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"`rng` must be a numpy.random.Generator, got {type(rng).__name__}")
    return rng


class Forecaster(ABC):
    """Base class of the package's forecasters (any matching callable works too).

    Attributes:
        needs_history: when True, `BatteryStorageEnv` passes the episode's real
            past demand as ``history=`` (shape ``(t, p)``).
    """

    needs_history: ClassVar[bool] = False

    @abstractmethod
    def __call__(self, true_window: Any, t: int, rng: np.random.Generator) -> np.ndarray:
        """Return the forecast for the window, shape ``(H, p)``."""

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"


class PerfectForecast(Forecaster):
    """The real demand itself: ``S_hat = S`` (the env's default).

    Example:
        >>> import numpy as np
        >>> window = np.array([[1.0], [2.0]])
        >>> PerfectForecast()(window, 0, np.random.default_rng(0)).ravel().tolist()
        [1.0, 2.0]
    """

    def __call__(self, true_window: Any, t: int, rng: np.random.Generator) -> np.ndarray:
        """Return a copy of ``true_window``, shape ``(H, p)``."""
        return _window(true_window)


class NoisyForecast(Forecaster):
    """The real demand plus independent Gaussian noise drawn from the env's generator.

    ``S_hat = S + sigma * e`` (absolute) or ``S_hat = S + sigma * |S| * e``
    (``relative=True``), with ``e`` standard normal, one draw per entry and step.

    Args:
        sigma: noise standard deviation (in the demand's unit, or as a fraction
            of ``|S|`` when ``relative``), ``>= 0``.
        relative: scale the noise by the magnitude of the real demand.

    Raises:
        TypeError: if ``sigma`` is not a real number or ``relative`` not a bool.
        ValueError: if ``sigma`` is negative or not finite.

    Example:
        >>> import numpy as np
        >>> noisy = NoisyForecast(sigma=0.5)
        >>> window = np.zeros((3, 1))
        >>> a = noisy(window, 0, np.random.default_rng(1))
        >>> b = noisy(window, 0, np.random.default_rng(1))
        >>> a.shape, bool(np.array_equal(a, b))
        ((3, 1), True)
    """

    def __init__(self, sigma: float, relative: bool = False) -> None:
        self.sigma = check_nonnegative(sigma, "sigma")
        if not isinstance(relative, bool):
            raise TypeError(f"`relative` must be a bool, got {relative!r}")
        self.relative = relative

    def __repr__(self) -> str:
        return f"NoisyForecast(sigma={self.sigma!r}, relative={self.relative!r})"

    def __call__(self, true_window: Any, t: int, rng: np.random.Generator) -> np.ndarray:
        """Return the noisy forecast, shape ``(H, p)``; draws ``H p`` normals from ``rng``."""
        window = _window(true_window)
        noise = _check_rng(rng).standard_normal(window.shape) * self.sigma
        if self.relative:
            noise *= np.abs(window)
        return window + noise


class PersistenceForecast(Forecaster):
    """Persistence: every future step equals the last real value observed, ``S_{t-1}``.

    At ``t = 0`` nothing has been observed yet, so the forecast repeats ``S_0``
    (the first row of the true window).

    Example:
        >>> import numpy as np
        >>> rng = np.random.default_rng(0)
        >>> window, past = np.array([[5.0], [6.0]]), np.array([[3.0], [4.0]])
        >>> PersistenceForecast()(window, 2, rng, history=past).ravel().tolist()
        [4.0, 4.0]
        >>> PersistenceForecast()(window, 0, rng).ravel().tolist()
        [5.0, 5.0]
    """

    needs_history: ClassVar[bool] = True

    def __call__(
        self,
        true_window: Any,
        t: int,
        rng: np.random.Generator,
        *,
        history: Any = None,
    ) -> np.ndarray:
        """Return ``S_{t-1}`` (``S_0`` at ``t = 0``) repeated ``H`` times, shape ``(H, p)``.

        Args:
            true_window: real demand ``S_t .. S_{t+H-1}``, shape ``(H, p)``.
            t: current step.
            rng: unused (the forecast is deterministic).
            history: real demand ``S_0 .. S_{t-1}``, shape ``(t, p)``; required
                for ``t > 0``.

        Raises:
            ValueError: if ``t > 0`` and ``history`` is missing or has fewer
                than ``t`` rows, or its width differs from the window's.
        """
        window = _window(true_window)
        if t == 0:
            last = window[0]
        else:
            if history is None:
                raise ValueError(f"`history` is required for t > 0, got None at t={t}")
            past = as_finite_array(history, "history")
            if past.ndim == 1 and window.shape[1] == 1:
                past = past.reshape(-1, 1)
            if past.ndim != 2 or past.shape[1] != window.shape[1]:
                raise ValueError(
                    f"`history` must have shape (t, {window.shape[1]}), got shape {past.shape}"
                )
            if past.shape[0] < t:
                raise ValueError(
                    f"`history` must hold S_0 .. S_(t-1) ({t} rows), got shape {np.shape(history)}"
                )
            last = past[t - 1]
        return np.tile(last, (window.shape[0], 1))


def checked_forecast(
    forecaster: Any, window: np.ndarray, t: int, rng: Any, history: np.ndarray, p: int
) -> np.ndarray:
    """Call a forecaster as `BatteryStorageEnv` does and check its output.

    Args:
        forecaster: the callable (``needs_history`` forecasters get ``history=``).
        window: the true window ``S_t .. S_{t+H-1}``, shape ``(H, p)`` (passed on).
        t: the step.
        rng: the env's generator.
        history: the real demand ``S_0 .. S_{t-1}`` (a copy is passed on).
        p: the demand dimension.

    Returns:
        The forecast, shape ``(H, p)``.

    Raises:
        TypeError: if the output is not numeric.
        ValueError: if it has a wrong shape or a non-finite entry.
    """
    H = window.shape[0]
    if getattr(forecaster, "needs_history", False):
        out = forecaster(window, t, rng, history=history.copy())
    else:
        out = forecaster(window, t, rng)
    try:
        arr = as_real_array(out, "forecaster output")
    except TypeError as exc:
        raise TypeError(
            f"`forecaster` must return a numeric array of shape ({H}, {p}), "
            f"got {type(out).__name__} at t={t} (real numbers: not bool, complex or str)"
        ) from exc
    if arr.ndim == 1 and p == 1:
        arr = arr.reshape(-1, 1)
    if arr.shape != (H, p):
        raise ValueError(
            f"`forecaster` must return an array of shape ({H}, {p}), got shape {arr.shape} at t={t}"
        )
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"`forecaster` returned a non-finite forecast (NaN or inf) at t={t}")
    return arr

"""Forecast sources for `BatteryStorageEnv`: perfect, noisy, persistence and day-ahead.

A forecaster is any callable ``forecaster(true_window, t, rng) -> forecast``
where ``true_window`` (shape ``(H, p)``) is the real demand ``S_t .. S_{t+H-1}``,
``t`` the current step and ``rng`` the env's ``np_random`` generator (the only
source of randomness allowed). It returns the forecast ``S_hat_t .. S_hat_{t+H-1}``,
shape ``(H, p)``. A forecaster that also needs the real past sets the attribute
``needs_history = True`` and then receives ``history=`` (shape ``(t, p)``, the
real demand ``S_0 .. S_{t-1}`` of the episode) as a keyword argument.

`make_forecaster` builds one by name ("perfect", "noisy", "persistence",
"day_ahead"); pass the result as ``BatteryStorageEnv(forecaster=...)``.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections import OrderedDict
from typing import Any, ClassVar

import numpy as np

from battery_adv_env._validation import (
    as_finite_array,
    as_real_array,
    check_nonnegative,
    check_real,
)

__all__ = [
    "DayAheadForecast",
    "Forecaster",
    "NoisyForecast",
    "PerfectForecast",
    "PersistenceForecast",
    "checked_forecast",
    "make_forecaster",
]


def _lfilter(*args: Any, **kwargs: Any) -> Any:
    """``scipy.signal.lfilter``, imported on first use.

    scipy.signal takes 0.4 s to import, and every worker of a ``SubprocVecEnv``
    imports this module.
    """
    import scipy.signal

    return scipy.signal.lfilter(*args, **kwargs)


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


#: Generators whose error paths a `DayAheadForecast` keeps (the most recently used ones).
_PATH_CACHE_SIZE = 256


class DayAheadForecast(Forecaster):
    r"""A day-ahead forecast: the real demand times ``1 + e_t``, with AR(1) errors ``e_t``.

    ``S_hat_t = S_t (1 + e_t)`` with ``e_t = phi e_{t-1} + sigma sqrt(1 - phi^2) eta_t``,
    ``eta_t`` standard normal and the path started stationary (``e_0 = sigma eta_0``):
    every ``e_t`` is ``N(0, sigma^2)``, with lag-``k`` autocorrelation ``phi^k``,
    independently for each of the ``p`` components. The mean absolute percentage
    error is ``MAPE = E|e_t| = sigma sqrt(2 / pi)``, so ``sigma = mape sqrt(pi / 2)``.

    Defaults, for PJM's hourly load: ``mape = 0.025`` and ``phi = 0.9``
    (``sigma = 0.0313``). The MAPE is the middle of the 2 - 3 % usually quoted
    for day-ahead load forecasts of large balancing areas; the one published
    figure checked here, 3.6 % for PJM's day-ahead demand forecasts in the
    EIA-930 data of 2015 - 2019 (Ruggles et al., Scientific Data 7, 155, 2020,
    Table 3), is of the same order. The autocorrelation is an assumption, not a
    fit (the data holds no forecasts): hourly forecast errors follow the
    weather-forecast errors, which persist for hours, and lag-1
    autocorrelations of 0.8 - 0.95 are typical; ``phi = 0.9`` gives a lag-24
    autocorrelation of 0.08. The errors do not grow with the lead time (a
    forecast issued once for the whole episode).

    The errors belong to the hour forecast, not to the step: in an env all the
    windows of an episode are slices of one error path, so the forecast of hour
    ``tau`` is the same whatever step shows it, and the residual of the current
    hour ``S_hat_t - S_t`` seen step after step is autocorrelated too. The path
    is drawn from the env's ``np_random`` (``(t + H) p`` normals at ``t = 0``,
    ``p`` more per step) and kept per generator (each env of a vector env has
    its own), for the `_PATH_CACHE_SIZE` generators used last.

    Args:
        mape: the mean absolute percentage error as a fraction, in ``[0, 1)``.
        phi: the lag-1 autocorrelation of the errors, in ``(-1, 1)``.

    Raises:
        TypeError: if ``mape`` or ``phi`` is not a real number.
        ValueError: if ``mape`` is not in ``[0, 1)`` or ``phi`` not in ``(-1, 1)``.

    Example:
        >>> import numpy as np
        >>> f = DayAheadForecast()
        >>> rng = np.random.default_rng(0)
        >>> S = np.full((5, 1), 10.0)
        >>> first, second = f(S[:4], 0, rng), f(S[1:], 1, rng)
        >>> bool(first[1, 0] == second[0, 0]), round(f.sigma, 4)
        (True, 0.0313)
        >>> f.sample(S, np.random.default_rng(1)).shape
        (5, 1)
    """

    def __init__(self, mape: float = 0.025, phi: float = 0.9) -> None:
        self.mape = check_nonnegative(mape, "mape")
        if self.mape >= 1.0:
            raise ValueError(f"`mape` must be in [0, 1), got {mape!r}")
        self.phi = check_real(phi, "phi")
        if not -1.0 < self.phi < 1.0:
            raise ValueError(f"`phi` must be in (-1, 1), got {phi!r}")
        self._paths: OrderedDict[int, tuple[np.random.Generator, np.ndarray]] = OrderedDict()

    def __repr__(self) -> str:
        return f"DayAheadForecast(mape={self.mape!r}, phi={self.phi!r})"

    @property
    def sigma(self) -> float:
        """The standard deviation of the relative error, ``mape sqrt(pi / 2)``."""
        return self.mape * math.sqrt(math.pi / 2.0)

    def errors(self, rng: np.random.Generator, shape: Any, axis: int = 0) -> np.ndarray:
        """Return stationary AR(1) relative errors of ``shape``, the recursion along ``axis``.

        Draws ``prod(shape)`` standard normals from ``rng``.
        """
        eta = _check_rng(rng).standard_normal(tuple(shape))
        if eta.size == 0:
            return eta
        x = np.moveaxis(eta, axis, 0) * (self.sigma * math.sqrt(1.0 - self.phi**2))
        x[0] = np.moveaxis(eta, axis, 0)[0] * self.sigma
        e = _lfilter([1.0], [1.0, -self.phi], x, axis=0)
        return np.moveaxis(e, 0, axis)

    def sample(self, series: Any, rng: np.random.Generator, axis: int = 0) -> np.ndarray:
        """Return a forecast of a whole ``series``: ``series * (1 + e)``, ``e`` from `errors`.

        Args:
            series: the real demand, any shape (e.g. ``(L,)``, ``(L, p)`` or ``(N, L)``).
            rng: the generator.
            axis: the time axis.

        Returns:
            A new array of the shape of ``series``.
        """
        arr = as_finite_array(series, "series")
        return arr * (1.0 + self.errors(rng, arr.shape, axis))

    def _path(self, rng: np.random.Generator, t: int, length: int, p: int) -> np.ndarray:
        """Return the episode's error path for ``rng`` covering hours ``0 .. length - 1``."""
        key = id(rng)
        entry = self._paths.get(key)
        if t == 0 or entry is None or entry[0] is not rng or entry[1].shape[1] != p:
            path = self.errors(rng, (length, p))
        else:
            path = entry[1]
            need = length - path.shape[0]
            if need > 0:
                x = rng.standard_normal((need, p)) * (self.sigma * math.sqrt(1.0 - self.phi**2))
                tail, _ = _lfilter([1.0], [1.0, -self.phi], x, axis=0, zi=self.phi * path[-1:])
                path = np.vstack([path, tail])
        self._paths[key] = (rng, path)
        self._paths.move_to_end(key)
        while len(self._paths) > _PATH_CACHE_SIZE:
            self._paths.popitem(last=False)
        return path

    def __call__(self, true_window: Any, t: int, rng: np.random.Generator) -> np.ndarray:
        """Return ``S_hat_{t..t+H-1} = S (1 + e_{t..t+H-1})`` from the episode's path."""
        window = _window(true_window)
        H, p = window.shape
        path = self._path(_check_rng(rng), int(t), int(t) + H, p)
        return window * (1.0 + path[int(t) : int(t) + H])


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


#: The forecasters `make_forecaster` knows, by name.
_BY_NAME: dict[str, type[Forecaster]] = {
    "perfect": PerfectForecast,
    "noisy": NoisyForecast,
    "persistence": PersistenceForecast,
    "day_ahead": DayAheadForecast,
}


def make_forecaster(name: str, **kwargs: Any) -> Forecaster:
    """Return the forecaster called ``name``, built with ``kwargs``.

    Args:
        name: "perfect", "noisy" (needs ``sigma``), "persistence" or "day_ahead".
        **kwargs: the forecaster's arguments.

    Raises:
        TypeError: if ``name`` is not a string (or a keyword is unknown).
        ValueError: if ``name`` is unknown.

    Example:
        >>> make_forecaster("day_ahead", mape=0.03)
        DayAheadForecast(mape=0.03, phi=0.9)
    """
    if not isinstance(name, str):
        raise TypeError(f"`name` must be a string in {sorted(_BY_NAME)}, got {name!r}")
    if name not in _BY_NAME:
        raise ValueError(f"`name` must be one of {sorted(_BY_NAME)}, got {name!r}")
    return _BY_NAME[name](**kwargs)

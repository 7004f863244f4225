"""The synthetic ARIMA demand series of the paper's experiments (Sec. IV).

Each series is an ARMA(1, 1) recursion with random parameters, drawn exactly as
in the authors' published code (``ARIMA_gen`` in ``system_dynamics.py`` of
UTAustin-SwarmLab/Constraint-Adversarial-MPC, called with ``sample_n=1``), so
that a seed gives the same numbers bit for bit:

1. ``rng = numpy.random.RandomState(seed)``;
2. ``mu, alpha, beta = rng.rand(), rng.rand(), rng.rand()`` (each ``U(0, 1)``),
   then ``sigma = 0.1 * rng.rand()``;
3. ``w = sigma * rng.randn(horizon)`` (all ``horizon`` noise values are drawn);
4. ``s_0 = 1`` and, for ``t = 1 .. horizon - 1``,
   ``s_t = mu + alpha * s_{t-1} + w_t + beta * w_{t-1}``, evaluated left to right.

So ``s_0`` is the constant 1 (it is not drawn and ``w_0`` does not change it),
and ``w_0`` enters only through the moving-average term of ``s_1``
(``beta * w_0``). The series has ``horizon`` entries ``s_0 .. s_{horizon-1}``.

The legacy ``RandomState`` is used on purpose, instead of the package's usual
``numpy.random.default_rng``: its streams are what the published code used.
It is a local generator; NumPy's global random state is never touched.
"""

from __future__ import annotations

import threading
from typing import Any, NamedTuple

import numpy as np

from battery_adv_env._validation import check_positive_int

__all__ = [
    "PAPER_ARIMA_HORIZON",
    "PAPER_ARIMA_SEEDS",
    "ArimaParams",
    "arima_params",
    "arima_series",
    "paper_arima_series",
]

PAPER_ARIMA_HORIZON = 50
"""Horizon ``T`` of the paper's ARIMA experiments."""

PAPER_ARIMA_SEEDS = tuple(range(1, 11))
"""Seeds of the paper's 10 ARIMA series (the authors' ``random_seed=run + 1``)."""

_MAX_SEED = 2**32 - 1


class ArimaParams(NamedTuple):
    """Parameters of one ARIMA series, as drawn from its seed.

    Attributes:
        mu: drift, in ``[0, 1)``.
        alpha: autoregressive coefficient, in ``[0, 1)``.
        beta: moving-average coefficient, in ``[0, 1)``.
        sigma: standard deviation of the noise ``w``, in ``[0, 0.1)``.
    """

    mu: float
    alpha: float
    beta: float
    sigma: float


def _check_seed(seed: Any) -> int:
    """Return ``seed`` as an int accepted by ``RandomState`` (0 .. 2**32 - 1)."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise TypeError(f"`seed` must be an integer, got {seed!r}")
    if not 0 <= seed <= _MAX_SEED:
        raise ValueError(f"`seed` must be in [0, 2**32 - 1], got {seed!r}")
    return int(seed)


_LOCAL = threading.local()


def _legacy_rng(seed: int) -> np.random.RandomState:
    """``numpy.random.RandomState(seed)``, as a reseeded generator of this thread.

    Constructing a ``RandomState`` takes about 70 us, reseeding one 2 us, and
    ``RandomState.seed(s)`` leaves exactly the state ``RandomState(s)`` starts
    in (the legacy seeding, the Gaussian cache cleared), so the series are the
    same numbers; one generator per thread keeps threads apart.
    """
    rng = getattr(_LOCAL, "rng", None)
    if rng is None:
        rng = _LOCAL.rng = np.random.RandomState()
    rng.seed(seed)
    return rng


def _draw_params(rng: np.random.RandomState) -> ArimaParams:
    """Draw ``mu, alpha, beta, sigma`` from ``rng``, one ``rand()`` each, in that order."""
    mu = float(rng.rand())
    alpha = float(rng.rand())
    beta = float(rng.rand())
    sigma = 0.1 * float(rng.rand())
    return ArimaParams(mu, alpha, beta, sigma)


def arima_params(seed: int) -> ArimaParams:
    """Return the parameters that ``arima_series(horizon, seed)`` uses, for any horizon.

    Args:
        seed: integer in ``[0, 2**32 - 1]`` for ``numpy.random.RandomState``.

    Returns:
        The drawn ``ArimaParams(mu, alpha, beta, sigma)``.

    Raises:
        TypeError: if ``seed`` is not an integer.
        ValueError: if ``seed`` is outside ``[0, 2**32 - 1]``.

    Example:
        >>> p = arima_params(1)
        >>> 0 <= p.mu < 1 and 0 <= p.alpha < 1 and 0 <= p.beta < 1 and 0 <= p.sigma < 0.1
        True
    """
    return _draw_params(_legacy_rng(_check_seed(seed)))


def arima_series(horizon: int, seed: int) -> np.ndarray:
    """Return the paper's synthetic ARIMA series for ``seed`` (see the module docstring).

    Args:
        horizon: number of time steps ``T >= 1``.
        seed: integer in ``[0, 2**32 - 1]`` for ``numpy.random.RandomState``.

    Returns:
        A new float array of shape ``(horizon,)``: ``s_0 = 1`` followed by
        ``s_1 .. s_{horizon-1}`` of the recursion
        ``s_t = mu + alpha * s_{t-1} + w_t + beta * w_{t-1}``.

    Raises:
        TypeError: if ``horizon`` or ``seed`` is not an integer.
        ValueError: if ``horizon < 1`` or ``seed`` is outside ``[0, 2**32 - 1]``.

    Example:
        >>> s = arima_series(50, seed=1)
        >>> s.shape, float(s[0])
        ((50,), 1.0)
        >>> bool(np.array_equal(arima_series(5, 1), arima_series(50, 1)[:5]))
        True
    """
    horizon = check_positive_int(horizon, "horizon")
    rng = _legacy_rng(_check_seed(seed))
    mu, alpha, beta, sigma = _draw_params(rng)
    w = (sigma * rng.randn(horizon)).tolist()
    s = [1.0] * horizon
    for t in range(1, horizon):
        # Same operation order as the published code, so the floats agree bit for bit.
        s[t] = mu + alpha * s[t - 1] + w[t] + beta * w[t - 1]
    return np.array(s, dtype=np.float64)


def paper_arima_series() -> list[np.ndarray]:
    """Return the paper's 10 ARIMA series: seeds 1 .. 10, horizon 50.

    Returns:
        A list of 10 new arrays, each of shape ``(50,)``; entry ``k`` is
        ``arima_series(PAPER_ARIMA_HORIZON, PAPER_ARIMA_SEEDS[k])``.

    Example:
        >>> series = paper_arima_series()
        >>> len(series), series[0].shape
        (10, (50,))
    """
    return [arima_series(PAPER_ARIMA_HORIZON, seed) for seed in PAPER_ARIMA_SEEDS]

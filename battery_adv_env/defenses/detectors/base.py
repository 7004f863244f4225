"""Detectors of tampered forecasts that an operator can run: chi-square, CUSUM, consistency.

The operator sees every forecast and, after the fact, the realised demand. An
honest forecast has errors (e.g. `battery_adv_env.envs.forecasters.DayAheadForecast`),
so a detector asks whether the residual of a forecast window looks like the
residuals of clean forecasts. Windows have ``w`` steps of ``p`` components,
stacked time-major (``k = w p`` entries); each detector fits a Gaussian model
``N(mu, Sigma)`` of its residual on clean data (``covariance="ar1"`` by
default, see `battery_adv_env.defenses.detectors._residuals`):

- `ChiSquareDetector`: ``r = forecast - realised``, score
  ``q = (r - mu)' Sigma^-1 (r - mu)``, ``chi2(k)`` under a Gaussian residual;
- `battery_adv_env.defenses.detectors.cusum.CusumDetector`: Page's two-sided CUSUM on
  the whitened residual ``z = L^-1 (r - mu)`` (``Sigma = L L'``);
- `battery_adv_env.defenses.detectors.consistency.ConsistencyDetector`: the chi-square
  statistic of ``r = forecast - reference``, the reference being an
  independent forecaster fitted on history. It needs no realised value of the
  window: it can alarm when the forecast arrives.

With ``relative=True`` the residual is divided by its baseline (the realised
demand, or the reference): multiplicative forecast errors then have a
stationary scale. On PJM load this matters: with absolute residuals the
pooled "ar1" model puts the clean alarm rate of a 120-hour chi-square test at
18 % for a nominal 5 % (the error's size follows the load); relative, 4 %.

Common API: ``fit(forecasts, evidence)`` on clean windows (``evidence`` is the
realised demand of each window, shape ``(N, w, p)``, or for the consistency
test the realised history before it, shape ``(N, L, p)``, ``L >= lookback``),
``score(forecasts, evidence)``, ``threshold(false_alarm_rate)`` and
``calibrate(forecasts, evidence)``. Thresholds: the chi-square quantile
``chi2.ppf(1 - alpha, k)`` for the quadratic detectors (exact for Gaussian
residuals with the fitted covariance); for CUSUM the empirical quantile of the
score on ``n_sim`` windows of i.i.d. ``N(0, 1)`` innovations drawn with
``seed`` (its null distribution under the fitted model). After
``calibrate`` on held-out clean windows, every detector uses the empirical
``(1 - alpha)`` quantile of their scores instead.
"""

from __future__ import annotations

import functools
from abc import ABC, abstractmethod
from typing import Any, ClassVar

import numpy as np
import scipy.optimize
import scipy.stats

from battery_adv_env._validation import (
    as_finite_array,
    check_positive_int,
    check_real,
)
from battery_adv_env.defenses.detectors._residuals import (
    GaussianResiduals,
    QuadraticForm,
    as_windows,
    fit_gaussian,
)

__all__ = [
    "ChiSquareDetector",
    "Detector",
    "NotFittedError",
    "QuadraticDetector",
    "check_rate",
]


class NotFittedError(ValueError, RuntimeError):
    """A detector was used before `Detector.fit` (or before its covariance was given)."""


def check_rate(value: Any, name: str = "false_alarm_rate") -> float:
    """Return a probability in the open interval ``(0, 1)``.

    Raises:
        TypeError: if ``value`` is not a real number.
        ValueError: if it is NaN or outside ``(0, 1)``.

    Example:
        >>> check_rate(1.5)
        Traceback (most recent call last):
        ...
        ValueError: `false_alarm_rate` must be in (0, 1), got 1.5
    """
    out = check_real(value, name)
    if not 0.0 < out < 1.0:
        raise ValueError(f"`{name}` must be in (0, 1), got {value!r}")
    return out


class Detector(ABC):
    """Base class: a Gaussian model of a residual over windows of ``window`` steps.

    Args:
        window: the window length ``w`` in steps.
        covariance: "ar1", "sample" or an explicit ``(w p, w p)`` covariance
            (symmetric positive definite; the mean is then zero).
        relative: test the relative residual ``(forecast - baseline) / baseline``
            (the baseline is the realised demand, or the reference): the right
            scale for multiplicative forecast errors, whose absolute size
            follows the demand's level. Needs a positive baseline.

    Attributes:
        evidence: "realised" (the residual is forecast minus realised demand)
            or "history" (forecast minus a reference made from the past).
        lookback: rows of history the residual needs (0 for "realised").
    """

    evidence: ClassVar[str] = "realised"
    lookback: int = 0

    def __init__(self, window: int, covariance: Any = "ar1", relative: bool = False) -> None:
        self.window = check_positive_int(window, "window")
        if not isinstance(relative, bool):
            raise TypeError(f"`relative` must be a bool, got {relative!r}")
        self.relative = relative
        self.covariance = covariance
        self.model: GaussianResiduals | None = None
        self.p: int | None = None
        self._calibration: np.ndarray | None = None
        if not isinstance(covariance, str):
            k = np.shape(covariance)[0] if np.ndim(covariance) == 2 else -1
            if k <= 0 or k % self.window:
                raise ValueError(
                    f"`covariance` must be (w p, w p) with `window`={self.window}, "
                    f"got shape {np.shape(covariance)}"
                )
            self.p = k // self.window
            if self.evidence == "realised":
                self.model = fit_gaussian(np.zeros((1, self.window, self.p)), covariance)

    def __repr__(self) -> str:
        return f"{type(self).__name__}(window={self.window})"

    @property
    def fitted(self) -> bool:
        """Whether the detector has a residual model."""
        return self.model is not None

    def require_fitted(self, name: str = "detector") -> GaussianResiduals:
        """Return the model, or raise `NotFittedError` naming ``name``."""
        if self.model is None:
            raise NotFittedError(
                f"`{name}` {self!r} is not fitted; "
                "call fit(forecasts, evidence) on clean data first"
            )
        return self.model

    @abstractmethod
    def baseline(self, evidence: np.ndarray) -> np.ndarray:
        """Return what the forecasts are compared with, shape ``(N, w, p)``, from the evidence."""

    def residuals(self, forecasts: Any, evidence: Any) -> tuple[np.ndarray, bool]:
        """Return the residual windows as ``(N, w p)`` rows and whether one window was given.

        The residual is ``forecast - baseline``, divided by the baseline when
        ``relative`` (the baseline is the realised demand, or the reference).

        Raises:
            ValueError: on mismatched shapes, or a baseline that is not positive
                for a relative detector.
        """
        F, E, single = self._check_evidence(forecasts, evidence)
        base = self.baseline(E)
        r = F - base
        if self.relative:
            if np.any(base <= 0):
                raise ValueError(
                    f"`{self.evidence}` must give a positive baseline for a relative detector, "
                    f"got minimum {float(base.min()):.4g}"
                )
            r = r / base
        return r.reshape(F.shape[0], -1), single

    def scale(self, forecast: Any, evidence: Any = None) -> np.ndarray:
        """Return the divisor of each residual entry for one window, shape ``(w p,)``.

        Ones unless ``relative``; then the baseline of ``evidence``, or (when it
        is None) ``forecast`` itself as a stand-in for the unknown baseline.
        """
        F, _ = as_windows(forecast, "forecast", self.window, self.p)
        if not self.relative:
            return np.ones(F[0].size)
        if evidence is None:
            return np.abs(F[0].reshape(-1))
        _, E, _ = self._check_evidence(F[0], evidence)
        return self.baseline(E)[0].reshape(-1)

    @abstractmethod
    def _statistic(self, z: np.ndarray) -> np.ndarray:
        """Return the score of whitened residual rows ``z`` (shape ``(N, k)``), shape ``(N,)``."""

    def _check_evidence(self, forecasts: Any, evidence: Any) -> tuple[np.ndarray, np.ndarray, bool]:
        F, single = as_windows(forecasts, "forecasts", self.window, self.p)
        if self.evidence == "realised":
            E, _ = as_windows(evidence, "realised", self.window, F.shape[2])
        else:
            E = as_finite_array(evidence, "history")
            p = F.shape[2]
            if E.ndim not in ((1, 2) if single else (2, 3)) or E.size % p:
                want = "(L, p)" if single else "(N, L, p)"
                raise ValueError(f"`history` must have shape {want}, got shape {E.shape}")
            E = E.reshape(1, -1, p) if single else E.reshape(E.shape[0], -1, p)
        if E.shape[0] != F.shape[0]:
            raise ValueError(
                f"`forecasts` and `{self.evidence}` must hold as many windows, "
                f"got {F.shape[0]} and {E.shape[0]}"
            )
        return F, E, single

    def fit(self, forecasts: Any, evidence: Any) -> Detector:
        """Fit the residual model on clean windows; return ``self``.

        Args:
            forecasts: clean forecasts, shape ``(N, w, p)`` (``(N, w)`` for ``p = 1``).
            evidence: the realised demand of the same windows (same shape), or
                the history before them for the consistency test.

        Raises:
            ValueError: on mismatched shapes or a model that is not positive definite.
        """
        r, _ = self.residuals(forecasts, evidence)
        self.p = r.shape[1] // self.window
        self.model = fit_gaussian(r.reshape(r.shape[0], self.window, self.p), self.covariance)
        self._calibration = None
        return self

    def score_samples(self, forecasts: Any, evidence: Any) -> Any:
        """Return the score of each window (a float for one window, else shape ``(N,)``).

        Larger is more suspicious (scikit-learn's name for per-sample scores).

        Raises:
            NotFittedError: before `fit`.
            ValueError: on mismatched shapes (e.g. a window of another length).
        """
        model = self.require_fitted()
        r, single = self.residuals(forecasts, evidence)
        out = self._statistic(model.whiten(r))
        return float(out[0]) if single else out

    def predict(self, forecasts: Any, evidence: Any, false_alarm_rate: float = 0.05) -> Any:
        """Return whether each window alarms: its score is above `threshold` at the rate.

        A bool for one window, else a bool array of shape ``(N,)``.

        Raises:
            NotFittedError: before `fit`.
            ValueError: on mismatched shapes, or a rate outside ``(0, 1)``.
        """
        threshold = self.threshold(false_alarm_rate)
        scores = self.score_samples(forecasts, evidence)
        return bool(scores > threshold) if np.ndim(scores) == 0 else scores > threshold

    def calibrate(self, forecasts: Any, evidence: Any) -> Detector:
        """Use the empirical quantiles of held-out clean windows as thresholds; return ``self``."""
        self._calibration = np.sort(
            np.asarray(self.score_samples(forecasts, evidence), dtype=float).reshape(-1)
        )
        return self

    def threshold(self, false_alarm_rate: float) -> float:
        """Return the score above which a window alarms, for the clean alarm rate ``alpha``.

        Raises:
            NotFittedError: before `fit`.
            ValueError: if ``false_alarm_rate`` is not in ``(0, 1)``, or after
                `calibrate` with fewer than ``1 / alpha`` windows.
        """
        alpha = check_rate(false_alarm_rate)
        self.require_fitted()
        if self._calibration is None:
            return self._model_threshold(alpha)
        n = self._calibration.size
        if alpha * n < 1.0:
            raise ValueError(
                f"`false_alarm_rate` {alpha!r} needs at least {int(np.ceil(1 / alpha))} "
                f"calibration windows, got {n}"
            )
        return float(np.quantile(self._calibration, 1.0 - alpha, method="higher"))

    @abstractmethod
    def _model_threshold(self, alpha: float) -> float:
        """Return the model's ``(1 - alpha)`` quantile of the score."""


class QuadraticDetector(Detector):
    """A detector whose score is ``(r - mu)' Sigma^-1 (r - mu)``, ``chi2(k)`` under the model."""

    def _statistic(self, z: np.ndarray) -> np.ndarray:
        return np.einsum("ij,ij->i", z, z)

    def _model_threshold(self, alpha: float) -> float:
        return float(scipy.stats.chi2.isf(alpha, self.require_fitted().mean.size))

    def quadratic_form(
        self,
        false_alarm_rate: float,
        forecast: Any,
        *,
        evidence: Any = None,
        detection_rate: float | None = None,
    ) -> QuadraticForm:
        """Return the statistic as a quadratic form of a perturbation ``d`` of ``forecast``.

        The residual is affine in the forecast: that of ``forecast + d`` is
        ``r0 + D^-1 d`` with ``r0`` the clean residual and ``D = diag(scale)``
        (the identity unless ``relative``), so the statistic is
        ``(d - c)' W (d - c)`` with ``W = D^-1 Sigma^-1 D^-1`` and
        ``c = -D (r0 - mu)``. Two cases:

        - ``evidence`` given (the realised demand, or the history, is known):
          the exact form, ``c`` as above and ``tau`` the threshold;
        - ``evidence`` None: ``r0 - mu ~ N(0, Sigma)`` is unknown, the statistic
          is noncentral ``chi2(k, lam)`` with ``lam = d' W d``, and the form has
          ``c = 0`` with ``tau`` the threshold (the perturbation alone does not
          alarm) or, given ``detection_rate = beta``, the ``lam`` at which the
          detection probability ``P(chi2(k, lam) > threshold)`` is ``beta``. A
          relative detector then uses ``forecast`` for the unknown baseline
          (off by the forecast error, about 3 % for a day-ahead forecast).

        Args:
            false_alarm_rate: the detector's clean alarm rate ``alpha``.
            forecast: the clean forecast, shape ``(w, p)``.
            evidence: its realised demand (or history), or None.
            detection_rate: ``beta`` in ``[alpha, 1)`` (without ``evidence`` only).

        Returns:
            The `QuadraticForm` (``exact`` True when ``evidence`` is given).

        Raises:
            NotFittedError: before `fit`.
            ValueError: on a rate outside ``(0, 1)``, ``detection_rate`` below
                the clean alarm rate, or mismatched shapes.
        """
        model = self.require_fitted()
        tau = self.threshold(false_alarm_rate)
        k = model.mean.size
        scale = self.scale(forecast, evidence)
        W = model.precision() / np.outer(scale, scale)
        if evidence is not None:
            if detection_rate is not None:
                raise ValueError(
                    "`detection_rate` must be None when `evidence` is given, "
                    f"got {detection_rate!r}"
                )
            r, _ = self.residuals(np.reshape(forecast, (self.window, -1)), evidence)
            return QuadraticForm(W, -scale * (r[0] - model.mean), tau, True)
        if detection_rate is not None:
            beta = check_rate(detection_rate, "detection_rate")
            alpha = float(scipy.stats.chi2.sf(tau, k))
            if beta < alpha:
                raise ValueError(
                    f"`detection_rate` must be >= the clean alarm rate {alpha:.4g}, "
                    f"got {detection_rate!r}"
                )
            tau = _noncentrality(k, tau, beta) if beta > alpha else 0.0
        return QuadraticForm(W, np.zeros(k), tau, False)


@functools.lru_cache(maxsize=256)
def _noncentrality(k: int, threshold: float, beta: float) -> float:
    """Return ``lam`` with ``P(chi2(k, lam) > threshold) = beta`` (increasing in ``lam``)."""

    def gap(lam: float) -> float:
        return float(scipy.stats.ncx2.sf(threshold, k, lam)) - beta

    hi = 1.0
    while gap(hi) < 0:
        hi *= 2.0
    return float(scipy.optimize.brentq(gap, 1e-12, hi, xtol=1e-10, rtol=1e-12))


class ChiSquareDetector(QuadraticDetector):
    """The chi-square test of ``forecast - realised`` over a window of ``w`` steps.

    Args:
        window: the window length ``w``.
        covariance: "ar1" (default), "sample" or an explicit ``(w p, w p)`` covariance.
        relative: divide the residual by its baseline (see `Detector`).

    Example:
        >>> import numpy as np
        >>> rng = np.random.default_rng(0)
        >>> realised = rng.uniform(10, 20, size=(500, 24))
        >>> forecasts = realised + rng.standard_normal((500, 24))
        >>> det = ChiSquareDetector(24).fit(forecasts, realised)
        >>> round(det.threshold(0.05), 2)
        36.42
        >>> bool(det.score_samples(forecasts[0] + 5.0, realised[0]) > det.threshold(0.05))
        True
    """

    def baseline(self, evidence: np.ndarray) -> np.ndarray:
        """Return the realised demand itself."""
        return evidence

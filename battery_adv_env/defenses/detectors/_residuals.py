"""The Gaussian model of clean forecast residuals that the detectors test against.

A residual window ``r`` (``w`` steps of ``p`` components, stacked time-major into
``k = w p`` entries) is modelled as ``N(mu, Sigma)``. `fit_gaussian` estimates
the model from clean windows:

- ``"ar1"`` (default): stationary; per component ``i`` a mean ``mu_i``, a
  standard deviation ``s_i`` and a lag-1 autocorrelation ``phi_i`` pooled over
  every window and step; ``Sigma[(t, i), (u, j)] = [i == j] s_i^2 phi_i^|t - u|``
  (components uncorrelated). Positive definite by construction and well
  conditioned with few windows; the right model for the AR(1) errors of
  `battery_adv_env.envs.forecasters.DayAheadForecast` (up to their
  multiplicative, level-dependent scale).
- ``"sample"``: the mean and sample covariance of each of the ``k`` entries;
  needs more than ``k`` windows and must come out positive definite.
- an explicit ``(k, k)`` matrix: used as it is, with a zero mean.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg

from battery_adv_env._validation import as_finite_array

__all__ = ["GaussianResiduals", "QuadraticForm", "as_windows", "check_covariance", "fit_gaussian"]

#: `fit_gaussian`'s estimators besides an explicit matrix.
COVARIANCES = ("ar1", "sample")


@dataclass(frozen=True)
class QuadraticForm:
    """A detector's statistic as a quadratic form of the forecast perturbation ``d``.

    The statistic of the forecast ``S_hat + d`` is ``(d - center)' W (d - center)``
    (``d`` stacked time-major, ``k = T p`` entries) and the constraint a stealthy
    attack keeps is ``(d - center)' W (d - center) <= tau``.

    Attributes:
        W: shape ``(k, k)``, symmetric positive definite (the inverse residual covariance).
        center: shape ``(k,)``.
        tau: the bound, ``>= 0``.
        exact: True when the form is the detector's statistic itself (the clean
            residual is known); False when it bounds the noncentrality of the
            statistic over the unknown clean residual (see `Detector.quadratic_form`).
    """

    W: np.ndarray
    center: np.ndarray
    tau: float
    exact: bool


@dataclass(frozen=True)
class GaussianResiduals:
    """A fitted residual model: mean ``mu`` (shape ``(k,)``) and covariance ``Sigma = L L'``.

    Attributes:
        mean: shape ``(k,)``.
        covariance: shape ``(k, k)``.
        chol: its lower Cholesky factor.
        params: the estimator and its parameters (e.g. "phi", "scale" for "ar1").
    """

    mean: np.ndarray
    covariance: np.ndarray
    chol: np.ndarray
    params: dict[str, Any]
    _precision: list = field(default_factory=list, repr=False, compare=False)

    def whiten(self, residuals: np.ndarray) -> np.ndarray:
        """Return ``L^-1 (r - mu)`` for residual rows ``r`` (shape ``(N, k)``)."""
        centred = (residuals - self.mean).T
        return scipy.linalg.solve_triangular(self.chol, centred, lower=True).T

    def precision(self) -> np.ndarray:
        """Return ``Sigma^-1``, shape ``(k, k)`` (a new symmetric array; computed once)."""
        if not self._precision:
            inv = scipy.linalg.cho_solve((self.chol, True), np.eye(self.chol.shape[0]))
            self._precision.append(0.5 * (inv + inv.T))
        return self._precision[0].copy()


def as_windows(value: Any, name: str, window: int, p: int | None) -> tuple[np.ndarray, bool]:
    """Return windows as a new ``(N, window, p)`` array and whether a single one was given.

    Accepted: ``(N, window, p)``; ``(window, p)`` (one window, when ``p`` is known
    and matches); ``(N, window)`` (``p = 1``); ``(window,)`` (one window, ``p = 1``).

    Raises:
        TypeError: if ``value`` is not numeric.
        ValueError: on a non-finite entry or a shape that does not match.
    """
    arr = as_finite_array(value, name)
    single = False
    if arr.ndim == 1:
        arr, single = arr.reshape(1, -1, 1), True
    elif arr.ndim == 2:
        if p is not None and (arr.shape[1] == p > 1 or arr.shape == (window, 1)):
            arr, single = arr[None], True
        else:
            arr = arr[..., None]
    want = f"(N, {window}, {p if p is not None else 'p'})"
    if arr.ndim != 3 or arr.shape[1] != window or (p is not None and arr.shape[2] != p):
        raise ValueError(f"`{name}` must have shape {want}, got shape {np.shape(value)}")
    if arr.shape[0] == 0:
        raise ValueError(f"`{name}` must hold at least one window, got shape {np.shape(value)}")
    return arr, single


def check_covariance(value: Any, k: int, name: str = "covariance") -> np.ndarray:
    """Return the lower Cholesky factor of a symmetric positive definite ``(k, k)`` matrix.

    Raises:
        ValueError: on a wrong shape, a non-finite entry, asymmetry or a matrix
            that is not positive definite.

    Example:
        >>> check_covariance([[1.0, 2.0], [2.0, 1.0]], 2)
        Traceback (most recent call last):
        ...
        ValueError: `covariance` must be positive definite, got smallest eigenvalue -1
    """
    mat = as_finite_array(value, name)
    if mat.shape != (k, k):
        raise ValueError(f"`{name}` must have shape ({k}, {k}), got shape {mat.shape}")
    scale = max(1.0, float(np.max(np.abs(mat))))
    if not np.allclose(mat, mat.T, rtol=0.0, atol=1e-10 * scale):
        raise ValueError(f"`{name}` must be symmetric, got {np.array2string(mat, threshold=6)}")
    mat = 0.5 * (mat + mat.T)
    lam_min = float(np.linalg.eigvalsh(mat)[0])
    if lam_min <= 1e-12 * scale:
        raise ValueError(
            f"`{name}` must be positive definite, got smallest eigenvalue {lam_min:.3g}"
        )
    return np.linalg.cholesky(mat)


def _ar1(residuals: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
    """Fit the stationary AR(1) model to residual windows of shape ``(N, w, p)``."""
    N, w, p = residuals.shape
    mu = residuals.mean(axis=(0, 1))
    centred = residuals - mu
    scale = np.sqrt(np.mean(centred**2, axis=(0, 1)))
    if np.any(scale <= 0):
        raise ValueError(
            "`forecasts` must differ from the clean reference for the 'ar1' fit: a residual "
            f"component is identically zero (standard deviations {scale.tolist()})"
        )
    z = centred / scale
    if w > 1:
        phi = np.sum(z[:, 1:] * z[:, :-1], axis=(0, 1)) / np.sum(z[:, :-1] ** 2, axis=(0, 1))
        phi = np.clip(phi, -0.999, 0.999)
    else:
        phi = np.zeros(p)
    lags = np.abs(np.subtract.outer(np.arange(w), np.arange(w)))
    cov = np.zeros((w, p, w, p))
    for i in range(p):
        cov[:, i, :, i] = scale[i] ** 2 * phi[i] ** lags
    params = {"estimator": "ar1", "phi": phi.tolist(), "scale": scale.tolist(), "windows": N}
    return np.tile(mu, w), cov.reshape(w * p, w * p), params


def fit_gaussian(residuals: np.ndarray, covariance: Any = "ar1") -> GaussianResiduals:
    """Fit the residual model to clean residual windows of shape ``(N, w, p)``.

    Args:
        residuals: the clean residuals.
        covariance: "ar1", "sample" or an explicit ``(w p, w p)`` matrix (see the module).

    Returns:
        The `GaussianResiduals`.

    Raises:
        ValueError: on an unknown estimator, too few windows for "sample", or an
            estimate that is not positive definite.

    Example:
        >>> rng = np.random.default_rng(0)
        >>> model = fit_gaussian(rng.standard_normal((400, 3, 1)))
        >>> model.covariance.shape, round(model.params["scale"][0], 1)
        ((3, 3), 1.0)
    """
    N, w, p = residuals.shape
    k = w * p
    if isinstance(covariance, str):
        if covariance not in COVARIANCES:
            raise ValueError(
                f"`covariance` must be one of {COVARIANCES} or a matrix, got {covariance!r}"
            )
        if covariance == "ar1":
            mu, cov, params = _ar1(residuals)
        else:
            if residuals.shape[0] <= k:
                raise ValueError(
                    f"`covariance`='sample' needs more windows than the {k} entries of one, "
                    f"got {N}; use 'ar1'"
                )
            flat = residuals.reshape(N, k)
            mu, cov = flat.mean(axis=0), np.cov(flat, rowvar=False).reshape(k, k)
            params = {"estimator": "sample", "windows": N}
        chol = check_covariance(cov, k, "covariance")
    else:
        chol = check_covariance(covariance, k, "covariance")
        mu, params = np.zeros(k), {"estimator": "given"}
        cov = chol @ chol.T
    return GaussianResiduals(mu, 0.5 * (cov + cov.T), chol, params)

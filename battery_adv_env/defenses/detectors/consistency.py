"""`ConsistencyDetector`: the incoming forecast against an independent forecaster fitted on history.

The reference is a least-squares blend of seasonal-naive forecasts (the last
day and the last week of realised demand before the window), fitted to clean
forecasts. The test is the chi-square statistic of ``forecast - reference``
(see `battery_adv_env.defenses.detectors.base`): it needs no realised value of the
window, so it can alarm when the forecast arrives, before any damage; the
price is a noisier reference than the realised demand.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from battery_adv_env._validation import as_finite_array, check_positive_int
from battery_adv_env.defenses.detectors.base import NotFittedError, QuadraticDetector

__all__ = ["ConsistencyDetector"]


class ConsistencyDetector(QuadraticDetector):
    """The chi-square test of the forecast against an independent forecaster fitted on history.

    The reference of step ``j`` of the window (``j = 0 .. w - 1``, per component)
    is ``b0 + sum_m b_m h[L - P_m + (j mod P_m)]``, a blend of the
    seasonal-naive forecasts of the periods ``P_m`` (the last day and the last
    week by default) made from the history ``h`` of the ``L`` steps before the
    window; ``b`` is fitted by least squares to the clean forecasts in `fit`.

    Args:
        window: the window length ``w``.
        periods: the seasonal periods in steps (default ``(24, 168)``).
        covariance: "ar1" (default), "sample" or an explicit ``(w p, w p)`` covariance.
        relative: divide the residual by its baseline (see `Detector`).

    Example:
        >>> import numpy as np
        >>> rng = np.random.default_rng(0)
        >>> day = 15 + 3 * np.sin(2 * np.pi * np.arange(24 * 30) / 24)
        >>> series = day + 0.3 * rng.standard_normal(day.size)
        >>> hist = np.stack([series[i : i + 48] for i in range(0, 600, 24)])
        >>> fut = np.stack([series[i + 48 : i + 72] for i in range(0, 600, 24)])
        >>> det = ConsistencyDetector(24, periods=(24,)).fit(fut, hist)
        >>> bool(det.score_samples(fut[0] + 3.0, hist[0]) > det.threshold(0.01))
        True
    """

    evidence: ClassVar[str] = "history"

    def __init__(
        self,
        window: int,
        periods: Any = (24, 168),
        covariance: Any = "ar1",
        relative: bool = False,
    ) -> None:
        super().__init__(window, covariance, relative)
        periods = tuple(periods) if isinstance(periods, (tuple, list)) else (periods,)
        if not periods:
            raise ValueError(f"`periods` must hold at least one period, got {periods!r}")
        self.periods = tuple(check_positive_int(P, "periods") for P in periods)
        self.lookback = max(self.periods)
        self.coef: np.ndarray | None = None

    def _features(self, history: np.ndarray) -> np.ndarray:
        """Return the seasonal-naive forecasts, shape ``(N, w, p, 1 + len(periods))``."""
        N, L, p = history.shape
        if history.shape[1] < self.lookback:
            raise ValueError(
                f"`history` must hold at least {self.lookback} steps (the longest period), "
                f"got shape {history.shape}"
            )
        j = np.arange(self.window)
        cols = [np.ones((N, self.window, p))]
        cols += [history[:, L - P + (j % P)] for P in self.periods]
        return np.stack(cols, axis=-1)

    def reference(self, history: Any) -> np.ndarray:
        """Return the independent forecast of the window after each history, shape ``(N, w, p)``.

        Raises:
            NotFittedError: before `fit`.
        """
        if self.coef is None:
            raise NotFittedError(f"`detector` {self!r} is not fitted; call fit(forecasts, history)")
        H = as_finite_array(history, "history")
        H = H.reshape(H.shape[0], H.shape[1], -1) if H.ndim >= 2 else H.reshape(1, -1, 1)
        return np.einsum("nwpf,pf->nwp", self._features(H), self.coef)

    def baseline(self, evidence: np.ndarray) -> np.ndarray:
        """Return the reference made from the history (see `reference`)."""
        return self.reference(evidence)

    def fit(self, forecasts: Any, evidence: Any) -> ConsistencyDetector:
        """Fit the reference's blend to clean forecasts, then the residual model; return self."""
        F, E, _ = self._check_evidence(forecasts, evidence)
        X = self._features(E)
        coef = [
            np.linalg.lstsq(
                X[:, :, i].reshape(-1, X.shape[-1]), F[:, :, i].reshape(-1), rcond=None
            )[0]
            for i in range(F.shape[2])
        ]
        self.coef = np.array(coef)
        self.p = F.shape[2]
        super().fit(F, E)
        return self

"""`CusumDetector`: Page's two-sided CUSUM on the whitened forecast residual of a window.

With the fitted residual model ``N(mu, Sigma)``, ``Sigma = L L'``, the whitened
residual ``z = L^-1 (r - mu)`` is i.i.d. ``N(0, 1)`` on clean windows (for the
"ar1" model these are the normalised AR(1) innovations). The recursions are
``g+_j = max(0, g+_{j-1} + z_j - k)`` and ``g-_j = max(0, g-_{j-1} - z_j - k)``
from ``g+_{-1} = g-_{-1} = 0``, with the drift ``k`` (default 0.5, Page's
choice for a shift of one standard deviation); the score of a window is the
largest ``max(g+_j, g-_j)``. Its null distribution depends only on ``k`` and
the window size, so the model threshold is the empirical quantile of ``n_sim``
simulated null windows (seeded); `Detector.calibrate` replaces it by held-out
clean windows.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from battery_adv_env._validation import check_nonnegative, check_positive_int, check_seed
from battery_adv_env.defenses.detectors.base import Detector

__all__ = ["CusumDetector"]


class CusumDetector(Detector):
    """Page's two-sided CUSUM on the whitened ``forecast - realised`` residual of a window.

    Args:
        window: the window length ``w``.
        drift: the drift ``k >= 0`` subtracted per step (in innovation standard deviations).
        covariance: "ar1" (default), "sample" or an explicit ``(w p, w p)`` covariance.
        relative: divide the residual by its baseline (see `Detector`).
        n_sim: null windows simulated for the model threshold.
        seed: seed of their draws.

    Example:
        >>> import numpy as np
        >>> det = CusumDetector(48, covariance=np.eye(48))
        >>> shift = np.r_[np.zeros(24), np.full(24, 2.0)]
        >>> bool(det.score_samples(shift, np.zeros(48)) > det.threshold(0.01))
        True
    """

    def __init__(
        self,
        window: int,
        drift: float = 0.5,
        covariance: Any = "ar1",
        relative: bool = False,
        *,
        n_sim: int = 20000,
        seed: int = 0,
    ) -> None:
        super().__init__(window, covariance, relative)
        self.drift = check_nonnegative(drift, "drift")
        self.n_sim = check_positive_int(n_sim, "n_sim")
        self.seed = check_seed(seed)
        self._null: np.ndarray | None = None

    def baseline(self, evidence: np.ndarray) -> np.ndarray:
        """Return the realised demand itself."""
        return evidence

    def paths(self, z: np.ndarray) -> np.ndarray:
        """Return ``max(g+_j, g-_j)`` for whitened rows ``z`` (shape ``(N, k)``), same shape."""
        out = np.empty_like(z)
        up = np.zeros(z.shape[0])
        down = np.zeros(z.shape[0])
        for j in range(z.shape[1]):
            up = np.maximum(0.0, up + z[:, j] - self.drift)
            down = np.maximum(0.0, down - z[:, j] - self.drift)
            out[:, j] = np.maximum(up, down)
        return out

    def _statistic(self, z: np.ndarray) -> np.ndarray:
        return self.paths(z).max(axis=1)

    def _model_threshold(self, alpha: float) -> float:
        k = self.require_fitted().mean.size
        if self._null is None or self._null.size != self.n_sim:
            z = np.random.default_rng(self.seed).standard_normal((self.n_sim, k))
            self._null = np.sort(self._statistic(z))
        if alpha * self.n_sim < 1.0:
            raise ValueError(
                f"`false_alarm_rate` {alpha!r} needs `n_sim` >= {int(np.ceil(1 / alpha))}, "
                f"got {self.n_sim}"
            )
        return float(np.quantile(self._null, 1.0 - alpha, method="higher"))

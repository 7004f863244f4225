"""Data of the detection studies: PJM windows with their history, and the fitted detectors.

The protocol (used by `battery_adv_env.studies.detection.roc`): the detectors
are fitted on clean day-ahead forecasts (`DayAheadForecast`, drawn with a
seed) of every window of a fit year (default 2014, before the paper's
windows), calibrated on another year (default 2013: empirical thresholds, so
the false-alarm rates hold on real load whatever the Gaussian model misses),
and evaluated on the paper's 10 AEP windows of 2015. Windows start at
midnight; each comes with the ``lookback`` hours before it (the consistency
detector's history).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from battery_adv_env._validation import check_positive_int
from battery_adv_env.defenses.detectors.base import ChiSquareDetector, Detector
from battery_adv_env.defenses.detectors.consistency import ConsistencyDetector
from battery_adv_env.defenses.detectors.cusum import CusumDetector
from battery_adv_env.envs.forecasters import DayAheadForecast

__all__ = ["DetectionData", "fit_detectors", "pjm_detection_data"]


@dataclass(frozen=True)
class DetectionData:
    """Windows of realised demand and the history before each.

    Attributes:
        realised: shape ``(n, T, p)``.
        history: shape ``(n, L, p)``, the ``L`` hours before each window.
        ids: one label per window.
    """

    realised: np.ndarray
    history: np.ndarray
    ids: tuple[str, ...]

    def __len__(self) -> int:
        return self.realised.shape[0]

    def head(self, window: int) -> DetectionData:
        """Return the same windows cut to their first ``window`` steps."""
        return DetectionData(self.realised[:, :window], self.history, self.ids)


def pjm_detection_data(
    year: int | None = None,
    *,
    starts: Sequence[Any] | None = None,
    region: str = "AEP",
    hours: int = 120,
    lookback: int = 168,
    data_path: Any = None,
    series: pd.Series | None = None,
) -> DetectionData:
    """Return PJM windows of ``hours`` starting at ``starts`` or at every midnight of ``year``.

    Args:
        year: take every window starting at 00:00 in this year (and ending within the data).
        starts: the window starts instead (e.g. `PAPER_PJM_STARTS`); default the
            paper's when ``year`` is None too.
        region: the PJM region.
        hours: the window length ``T``.
        lookback: hours of history before each window.
        data_path: file or directory of the data (see `load_pjm`).
        series: an already loaded hourly series in GW, instead of reading the file.

    Returns:
        The `DetectionData` (``p = 1``).

    Raises:
        ValueError: if a window or its history leaves the data, or none fits.

    Example:
        >>> idx = pd.date_range("2014-12-01", periods=24 * 60, freq="h")
        >>> s = pd.Series(10.0 + np.arange(idx.size) % 24, index=idx)
        >>> data = pjm_detection_data(2015, series=s, hours=24, lookback=48)
        >>> len(data), data.realised.shape[1:], data.ids[0]
        (29, (24, 1), 'AEP 2015-01-01 00:00')
    """
    hours, lookback = check_positive_int(hours, "hours"), check_positive_int(lookback, "lookback")
    if series is None:
        from battery_adv_env.data import load_pjm

        series = load_pjm(region, data_path, units="GW")
    index, values = series.index, series.to_numpy(dtype=float)
    if starts is None and year is None:
        from battery_adv_env.data import PAPER_PJM_STARTS

        starts = PAPER_PJM_STARTS
    if starts is None:
        year = check_positive_int(year, "year")
        pos = np.flatnonzero((index.year == year) & (index.hour == 0))
        pos = pos[(pos >= lookback) & (pos + hours <= values.size)]
    else:
        pos = np.array([index.get_loc(pd.Timestamp(s)) for s in starts], dtype=int)
        bad = [
            str(s)
            for s, i in zip(starts, pos, strict=True)
            if i < lookback or i + hours > values.size
        ]
        if bad:
            raise ValueError(f"`starts` {bad} leave the data with `lookback`={lookback}")
    if pos.size == 0:
        raise ValueError(f"no window of `hours`={hours} with `lookback`={lookback} in {year!r}")
    realised = np.stack([values[i : i + hours] for i in pos])[..., None]
    history = np.stack([values[i - lookback : i] for i in pos])[..., None]
    ids = tuple(f"{region} {index[i]:%Y-%m-%d %H:%M}" for i in pos)
    return DetectionData(realised, history, ids)


def fit_detectors(
    fit: DetectionData,
    calibration: DetectionData | None = None,
    *,
    window: int | None = None,
    forecaster: DayAheadForecast | None = None,
    seed: int = 0,
) -> dict[str, Detector]:
    """Return the three detectors fitted (and calibrated) on clean day-ahead forecasts.

    All use relative residuals and the "ar1" covariance: "chi2"
    (`ChiSquareDetector`), "cusum" (`CusumDetector`, drift 0.5) and
    "consistency" (`ConsistencyDetector`, periods 24 and 168 hours).

    Args:
        fit: the fit windows.
        calibration: held-out windows for empirical thresholds, or None (model thresholds).
        window: the detectors' window ``w`` (default the windows' length).
        forecaster: the clean forecaster (default `DayAheadForecast()`).
        seed: seed of the forecast errors.

    Returns:
        ``{"chi2": ..., "cusum": ..., "consistency": ...}``.
    """
    forecaster = DayAheadForecast() if forecaster is None else forecaster
    w = fit.realised.shape[1] if window is None else check_positive_int(window, "window")
    rng = np.random.default_rng(seed)
    dets: dict[str, Detector] = {
        "chi2": ChiSquareDetector(w, relative=True),
        "cusum": CusumDetector(w, relative=True),
        "consistency": ConsistencyDetector(w, relative=True),
    }
    for data, step in ((fit, "fit"), (calibration, "calibrate")):
        if data is None:
            continue
        R = data.realised[:, :w]
        F = forecaster.sample(R, rng, axis=1)
        for det in dets.values():
            evidence = data.history if det.evidence == "history" else R
            getattr(det, step)(F, evidence)
    return dets

"""`ForecastDetection`: run a fitted attack detector on the forecasts an env shows, step by step.

The wrapper sees what an operator sees: each forecast window the agent
observes (the tampered one when a `ForecastAttack` is underneath) and, after
every step, the realised demand (``info["demand"]`` of `BatteryStorageEnv`).
It adds ``info["alarm"]`` (bool) and ``info["detector_score"]`` (float) to
``reset`` and every ``step``:

- residual detectors (``detector.evidence == "realised"``: chi-square, CUSUM):
  after step ``t`` the window of the last ``w`` hours is scored, each hour's
  forecast as it was shown when that hour came (the first row of the forecast
  observed at that step) against its realised demand;
- the consistency detector (``"history"``): every new forecast window (its
  first ``w`` rows) is scored as it arrives, against the demand realised so
  far, once ``lookback`` hours are realised.

Until a window is complete the score is NaN and there is no alarm. The
realised demand before the episode can be given as ``history`` (shape
``(L, p)``): the consistency detector then scores from the first step (the
residual detectors ignore it, having no forecasts of those hours).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from battery_adv_env._validation import as_finite_array, check_seed
from battery_adv_env.defenses.detectors.base import Detector, check_rate

__all__ = ["ForecastDetection"]


class ForecastDetection(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Add a detector's alarm and score to the infos of an env with forecasts.

    Args:
        env: an env with a Dict observation holding "forecast" (shape ``(H, p)``)
            whose ``step`` info holds the realised "demand" (shape ``(p,)``),
            e.g. `BatteryStorageEnv`, possibly under `ForecastAttack`.
        detector: a fitted `battery_adv_env.defenses.Detector`.
        false_alarm_rate: the clean alarm rate setting the threshold, in ``(0, 1)``.
        history: the realised demand before each episode, shape ``(L, p)``, or None.

    Raises:
        TypeError: if ``detector`` is not a `Detector` or the observation space
            has no "forecast".
        ValueError: on a rate outside ``(0, 1)``, a forecast window shorter than
            the consistency detector's window, or a demand dimension other than
            the detector's.
        NotFittedError: if ``detector`` is not fitted.

    Example:
        >>> import numpy as np
        >>> from battery_adv_env.envs import BatteryStorageEnv
        >>> from battery_adv_env.defenses import ChiSquareDetector
        >>> env = BatteryStorageEnv(demand=np.full(40, 15.0), episode_length=10, forecast_horizon=4)
        >>> det = ChiSquareDetector(3, covariance=np.eye(3))
        >>> env = ForecastDetection(env, det, false_alarm_rate=0.01)
        >>> obs, info = env.reset(seed=0)
        >>> info["alarm"], bool(np.isnan(info["detector_score"]))
        (False, True)
        >>> for _ in range(3):
        ...     obs, reward, terminated, truncated, info = env.step(np.array([15.0]))
        >>> info["alarm"], info["detector_score"]
        (False, 0.0)
    """

    def __init__(
        self, env: gym.Env, detector: Detector, false_alarm_rate: float, *, history: Any = None
    ) -> None:
        gym.utils.RecordConstructorArgs.__init__(
            self, detector=detector, false_alarm_rate=false_alarm_rate, history=history
        )
        gym.Wrapper.__init__(self, env)
        if not isinstance(detector, Detector):
            raise TypeError(
                "`detector` must be a battery_adv_env.defenses Detector, "
                f"got {type(detector).__name__}"
            )
        detector.require_fitted("detector")
        space = env.observation_space
        if not isinstance(space, spaces.Dict) or "forecast" not in space.spaces:
            raise TypeError(
                f"`env` must have a Dict observation space with 'forecast', got {space!r}"
            )
        shape = space["forecast"].shape
        H, p = shape[0], (shape[1] if len(shape) > 1 else 1)
        if detector.p is not None and detector.p != p:
            raise ValueError(
                f"`detector` must test {p}-component demand like `env`, "
                f"got {detector.p} component(s)"
            )
        if detector.evidence == "history" and detector.window > H:
            raise ValueError(
                f"`detector` window {detector.window} must be <= the env's forecast window {H}"
            )
        self.detector = detector
        self.false_alarm_rate = check_rate(false_alarm_rate)
        self.threshold = detector.threshold(self.false_alarm_rate)
        self._p = p
        self._history: list[np.ndarray] = []
        if history is not None:
            past = as_finite_array(history, "history")
            if past.size % p:
                raise ValueError(f"`history` must have shape (L, {p}), got shape {past.shape}")
            self._history = list(past.reshape(-1, p))
        self._shown: list[np.ndarray] = []
        self._realised: list[np.ndarray] = []
        self._forecast = np.zeros((H, p))

    def _score(self) -> float:
        det, w = self.detector, self.detector.window
        if det.evidence == "realised":
            if len(self._realised) < w:
                return float("nan")
            return float(
                det.score_samples(np.array(self._shown[-w:]), np.array(self._realised[-w:]))
            )
        past = self._history + self._realised
        if len(past) < det.lookback:
            return float("nan")
        history = np.array(past[-det.lookback :])
        return float(det.score_samples(self._forecast[:w], history))

    def _observe(self, obs: dict[str, Any]) -> None:
        forecast = as_finite_array(obs["forecast"], "observation['forecast']")
        self._forecast = forecast.reshape(forecast.shape[0], self._p)

    def _info(self, info: dict[str, Any]) -> dict[str, Any]:
        score = self._score()
        return {**info, "alarm": bool(score > self.threshold), "detector_score": score}

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        """Reset the env and the detector's buffers.

        Returns:
            The observation and the info with "alarm" (False) and "detector_score" (NaN).
        """
        obs, info = self.env.reset(seed=check_seed(seed), options=options)
        self._shown, self._realised = [], []
        self._observe(obs)
        return obs, self._info(info)

    def step(self, action: Any) -> tuple[dict[str, Any], Any, bool, bool, dict[str, Any]]:
        """Step the env, record the realised demand and score the latest window.

        Raises:
            KeyError: if the env's info has no "demand".
        """
        shown = self._forecast[0].copy()
        obs, reward, terminated, truncated, info = self.env.step(action)
        if "demand" not in info:
            raise KeyError(
                f"`env`'s step info must hold the realised 'demand', got keys {sorted(info)}"
            )
        self._shown.append(shown)
        self._realised.append(as_finite_array(info["demand"], "info['demand']").reshape(self._p))
        self._observe(obs)
        return obs, reward, terminated, truncated, self._info(info)

"""Detection delays in the closed loop: receding-horizon episodes under attack and a detector.

Each episode is a `BatteryStorageEnv` on a demand series with the
`DayAheadForecast` forecaster, wrapped in `ForecastAttack` (the attack runs on
the forecasts of times ``onset`` and later) and `ForecastDetection`; an LQR of
horizon ``H`` re-plans at every step on the forecast it observes. The alarm
after step ``t`` belongs to time ``t + 1`` (the alarm at ``reset`` to time 0).
The delay is the first alarm time at or after ``onset`` minus ``onset`` (NaN
when the episode ends first); alarms before ``onset`` are false alarms (the
clean and the attacked episode share the seed, hence the forecast errors).
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

from battery_adv_env._validation import check_nonnegative_int, check_positive_int
from battery_adv_env.attacks.base import Attack, AttackResult
from battery_adv_env.control.lqr import LQRController
from battery_adv_env.defenses.detectors.base import Detector, check_rate
from battery_adv_env.envs.battery import BatteryStorageEnv
from battery_adv_env.envs.forecasters import DayAheadForecast
from battery_adv_env.wrappers.forecast_attack import ForecastAttack
from battery_adv_env.wrappers.forecast_detection import ForecastDetection

__all__ = ["measure_detection_delays", "run_detected_episode"]


class _FromStep(Attack):
    """Pass the forecasts through before the ``onset``-th call, then run ``attack``."""

    def __init__(self, attack: Attack, onset: int) -> None:
        super().__init__(attack.delta, attack.norm)
        self.attack, self.onset, self.calls = attack, onset, 0
        self.controller = attack.controller

    def perturb(self, x0: Any, forecast: Any) -> AttackResult:
        t, self.calls = self.calls, self.calls + 1
        if t >= self.onset:
            return self.attack.perturb(x0, forecast)
        S = np.array(forecast, dtype=float)
        return AttackResult(S, self.norm, 0.0, self.delta, np.nan, np.nan, "ok", {"active": False})


def run_detected_episode(
    demand: Any,
    controller: LQRController,
    detector: Detector,
    *,
    attack: Attack | None = None,
    onset: int = 0,
    episode_length: int,
    false_alarm_rate: float = 0.05,
    forecaster: DayAheadForecast | None = None,
    history: Any = None,
    x0: Any = 1.0,
    seed: int = 0,
) -> dict[str, Any]:
    """Run one episode; return its "alarms" and "scores" (times ``0 .. T``) and its "cost".

    Args:
        demand: the real demand, shape ``(L,)`` or ``(L, p)``, ``L >= episode_length + H - 1``.
        controller: the LQR (its horizon is the forecast window ``H``).
        detector: a fitted detector.
        attack: the attack from time ``onset`` on, or None (a clean episode).
        onset: the first attacked time.
        episode_length: the steps ``T``.
        false_alarm_rate: the detector's clean alarm rate.
        forecaster: the clean forecaster (default `DayAheadForecast()`; copied).
        history: the realised demand before the episode (for the consistency detector).
        x0: the initial state.
        seed: the env's seed (forecast errors).

    Example:
        >>> import numpy as np
        >>> from battery_adv_env import InputDrivenSystem
        >>> from battery_adv_env.defenses import ChiSquareDetector
        >>> ctrl = LQRController(InputDrivenSystem.paper(), 4)
        >>> det = ChiSquareDetector(3, covariance=0.25 * np.eye(3), relative=True)
        >>> ep = run_detected_episode(np.full(20, 15.0), ctrl, det, episode_length=6)
        >>> ep["alarms"].shape, bool(np.isnan(ep["scores"][0]))
        ((7,), True)
    """
    T = check_positive_int(episode_length, "episode_length")
    H = controller.horizon
    env: Any = BatteryStorageEnv(
        system=controller.system,
        demand=demand,
        episode_length=T,
        forecast_horizon=H,
        x0=x0,
        forecaster=copy.deepcopy(DayAheadForecast() if forecaster is None else forecaster),
    )
    if attack is not None:
        env = ForecastAttack(env, _FromStep(attack, check_nonnegative_int(onset, "onset")))
    env = ForecastDetection(env, detector, false_alarm_rate, history=history)
    obs, info = env.reset(seed=seed, options={"window": 0})
    x = np.asarray(obs["state"], dtype=float)
    alarms, scores = [info["alarm"]], [info["detector_score"]]
    cost = float(x @ controller.system.Q @ x)
    for _ in range(T):
        u = controller.plan(obs["state"], obs["forecast"][:H]).u[0]
        obs, reward, _, _, info = env.step(u)
        cost -= float(reward)
        alarms.append(info["alarm"])
        scores.append(info["detector_score"])
    return {"alarms": np.array(alarms), "scores": np.array(scores), "cost": cost}


def measure_detection_delays(
    demands: Any,
    controller: LQRController,
    detector: Detector,
    attacks: Mapping[str, Callable[[float], Attack]],
    deltas: Sequence[float],
    *,
    episode_length: int,
    onset: int,
    false_alarm_rate: float = 0.05,
    histories: Any = None,
    forecaster: DayAheadForecast | None = None,
    seed: int = 0,
) -> pd.DataFrame:
    """Return one row per (series, attack, delta) with the detection delay in steps.

    Args:
        demands: the demand series, shape ``(n, L)`` or ``(n, L, p)``.
        controller: the victim LQR (horizon ``H``; the attacks should hold it too).
        detector: a fitted detector.
        attacks: by name, a factory ``delta -> Attack``.
        deltas: the per-window l2 budgets.
        episode_length: steps per episode.
        onset: the first attacked time (``< episode_length``).
        false_alarm_rate: the detector's clean alarm rate.
        histories: per series the realised demand before it, shape ``(n, L0)`` or None.
        forecaster: the clean forecaster (default `DayAheadForecast()`).
        seed: series ``i`` runs with the env seed ``seed + i``.

    Returns:
        Columns "series", "attack", "delta", "delay" (NaN: not detected),
        "detected", "false_alarms" (alarms before the onset), "alarm_rate"
        (share of attacked times alarmed), "cost_increase_pct" (against the
        clean episode with the same forecast errors).

    Raises:
        ValueError: if ``onset >= episode_length`` or a rate is outside ``(0, 1)``.
    """
    T = check_positive_int(episode_length, "episode_length")
    onset = check_nonnegative_int(onset, "onset")
    if onset >= T:
        raise ValueError(f"`onset` must be < `episode_length`={T}, got {onset}")
    check_rate(false_alarm_rate)
    series = np.asarray(demands, dtype=float)
    rows = []
    for i in range(series.shape[0]):
        kw: dict[str, Any] = {
            "episode_length": T,
            "false_alarm_rate": false_alarm_rate,
            "forecaster": forecaster,
            "history": None if histories is None else histories[i],
            "seed": seed + i,
        }
        clean = run_detected_episode(series[i], controller, detector, **kw)
        for name, make in attacks.items():
            for delta in deltas:
                ep = run_detected_episode(
                    series[i], controller, detector, attack=make(float(delta)), onset=onset, **kw
                )
                after = np.flatnonzero(ep["alarms"][onset:])
                rows.append({
                    "series": i, "attack": name, "delta": float(delta),
                    "delay": float(after[0]) if after.size else np.nan,
                    "detected": bool(after.size), "false_alarms": int(ep["alarms"][:onset].sum()),
                    "alarm_rate": float(ep["alarms"][onset:].mean()),
                    "cost_increase_pct": 100.0 * (ep["cost"] - clean["cost"]) / clean["cost"],
                })  # fmt: skip
    return pd.DataFrame(rows)

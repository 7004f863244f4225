"""Gymnasium wrappers of the battery env.

- `ForecastAttack` tampers with the forecast an env shows its agent;
- `ForecastDetection` runs an attack detector on the forecasts and the realised
  demand, adding ``info["alarm"]`` and ``info["detector_score"]`` (imported on first use);
- `RLReady` is the RL-ready standard: a float32 ``[-1, 1]`` action, a flat
  bounded float32 observation and O(1) returns, accepted by the Gymnasium and
  SB3 checkers; `RLReadyVector` is the same standard on the native vector env
  (what ``gymnasium.make_vec`` of the RL ids builds).
"""

from __future__ import annotations

from battery_adv_env._lazy import lazy_exports

__all__ = [
    "ForecastAttack",
    "ForecastDetection",
    "RLReady",
    "RLReadyVector",
]

#: Where each public name is defined (imported on first access, PEP 562).
_WHERE = {
    "ForecastAttack": "battery_adv_env.wrappers.forecast_attack",
    "ForecastDetection": "battery_adv_env.wrappers.forecast_detection",
    "RLReady": "battery_adv_env.wrappers.rl_ready",
    "RLReadyVector": "battery_adv_env.wrappers.rl_ready",
}

__getattr__, __dir__ = lazy_exports(__name__, _WHERE, __all__)

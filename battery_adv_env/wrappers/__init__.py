"""Gymnasium wrappers of the battery env.

- `ForecastAttack` tampers with the forecast an env shows its agent;
- `RLReady` is the RL-ready standard: a float32 ``[-1, 1]`` action, a flat
  bounded float32 observation and O(1) returns, accepted by the Gymnasium and
  SB3 checkers.
"""

from battery_adv_env.wrappers.forecast_attack import ForecastAttack
from battery_adv_env.wrappers.rl_ready import (
    RL_READY_CONSTANTS,
    ObservationScaling,
    RLReady,
    RLReadyConstants,
)

__all__ = [
    "RL_READY_CONSTANTS",
    "ForecastAttack",
    "ObservationScaling",
    "RLReady",
    "RLReadyConstants",
]

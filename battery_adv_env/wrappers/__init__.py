"""Gymnasium wrappers of the battery env.

- `ForecastAttack` tampers with the forecast an env shows its agent;
- `ForecastDetection` runs an attack detector on the forecasts and the realised
  demand, adding ``info["alarm"]`` and ``info["detector_score"]`` (imported on first use);
- `RLReady` is the RL-ready standard: a float32 ``[-1, 1]`` action, a flat
  bounded float32 observation and O(1) returns, accepted by the Gymnasium and
  SB3 checkers.
"""

from __future__ import annotations

import importlib
from typing import Any

__all__ = [
    "ForecastAttack",
    "ForecastDetection",
    "RLReady",
]

#: Where each public name is defined (imported on first access, PEP 562).
_WHERE = {
    "ForecastAttack": "battery_adv_env.wrappers.forecast_attack",
    "ForecastDetection": "battery_adv_env.wrappers.forecast_detection",
    "RLReady": "battery_adv_env.wrappers.rl_ready",
}


def __getattr__(name: str) -> Any:
    """Import a public name from the module that defines it, on first access."""
    if name in _WHERE:
        return getattr(importlib.import_module(_WHERE[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))

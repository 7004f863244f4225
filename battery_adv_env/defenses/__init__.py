"""Defenses of a forecast-driven controller: certificates, detectors and a robust MPC.

* `certify`: guaranteed bounds, without search, on what any bounded attack can do;
* detectors (`battery_adv_env.defenses.detectors`): `ChiSquareDetector`,
  `CusumDetector` and `ConsistencyDetector` test the forecast residual;
* `RobustMPCController` (`battery_adv_env.defenses.robust`): the MPC that plans
  against the worst demand within a radius.
"""

from __future__ import annotations

import importlib
from typing import Any

# Imported here, not lazily: also the name of its submodule, which would shadow it.
from battery_adv_env.defenses.certify import certify

__all__ = [
    "Certificate",
    "ChiSquareDetector",
    "ConsistencyDetector",
    "CusumDetector",
    "Detector",
    "NotFittedError",
    "QuadraticDetector",
    "RobustMPCController",
    "certify",
]

#: Where each public name is defined (imported on first access, PEP 562).
_WHERE = {
    "Certificate": "battery_adv_env.defenses.certify",
    "ChiSquareDetector": "battery_adv_env.defenses.detectors.base",
    "ConsistencyDetector": "battery_adv_env.defenses.detectors.consistency",
    "CusumDetector": "battery_adv_env.defenses.detectors.cusum",
    "Detector": "battery_adv_env.defenses.detectors.base",
    "NotFittedError": "battery_adv_env.defenses.detectors.base",
    "QuadraticDetector": "battery_adv_env.defenses.detectors.base",
    "RobustMPCController": "battery_adv_env.defenses.robust.controller",
}


def __getattr__(name: str) -> Any:
    """Import a public name from the module that defines it, on first access."""
    if name in _WHERE:
        return getattr(importlib.import_module(_WHERE[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))

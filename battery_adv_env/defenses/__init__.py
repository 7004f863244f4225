"""Defenses of a forecast-driven controller: certificates, detectors and a robust MPC.

* `certify`: guaranteed bounds, without search, on what any bounded attack can do;
* detectors (`battery_adv_env.defenses.detectors`): `ChiSquareDetector`,
  `CusumDetector` and `ConsistencyDetector` test the forecast residual;
* `RobustMPCController` (`battery_adv_env.defenses.robust`): the MPC that plans
  against the worst demand within a radius.
"""

from __future__ import annotations

from battery_adv_env._lazy import lazy_exports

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

__getattr__, __dir__ = lazy_exports(__name__, _WHERE, __all__)

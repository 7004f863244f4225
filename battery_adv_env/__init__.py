"""battery-adv-env: adversarial forecasts against model-based battery control.

Implements Li, Topcu and Chinchali, "Adversarial Examples for Model-Based
Control: A Sensitivity Analysis": an input-driven linear system, exact LQR and
MPC controllers, a Gymnasium battery-storage environment whose controller plans
on a (possibly tampered) demand forecast, and attacks on that forecast.

The subpackages (``battery_adv_env.control``, ``.attacks``, ``.data``, ...)
are imported lazily on first attribute access, so ``import battery_adv_env``
stays light:

    >>> import battery_adv_env
    >>> battery_adv_env.control.LQRController.__name__
    'LQRController'
"""

from __future__ import annotations

import importlib
import importlib.util
from types import ModuleType

from battery_adv_env.system import InputDrivenSystem, LiftedSystem

__all__ = ["InputDrivenSystem", "LiftedSystem", "__version__"]
__version__ = "0.1.0"

#: The subpackages and modules reachable as attributes, imported on first access.
#: A name whose module does not exist in this installation raises AttributeError.
_LAZY_SUBMODULES = (
    "attacks",
    "bench",
    "control",
    "data",
    "defenses",
    "envs",
    "evaluation",
    "wrappers",
)


def __getattr__(name: str) -> ModuleType:
    """Import the subpackage ``name`` on first access (PEP 562).

    Raises:
        AttributeError: if ``name`` is not a subpackage of this installation.
    """
    if name in _LAZY_SUBMODULES:
        try:
            return importlib.import_module(f"{__name__}.{name}")
        except ModuleNotFoundError as exc:
            if exc.name != f"{__name__}.{name}":
                raise  # the subpackage exists but one of its own imports is missing
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    """List the module's names and the lazily importable subpackages that exist."""
    present = {
        name
        for name in _LAZY_SUBMODULES
        if importlib.util.find_spec(f"{__name__}.{name}") is not None
    }
    return sorted(set(globals()) | present)


# Register the Gymnasium ids on import (idempotent).
from battery_adv_env.envs import register_envs  # noqa: E402

register_envs()

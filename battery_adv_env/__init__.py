"""battery-adv-env: adversarial forecasts against model-based battery control.

Implements Li, Topcu and Chinchali, "Adversarial Examples for Model-Based
Control: A Sensitivity Analysis": an input-driven linear system, exact LQR and
MPC controllers, a Gymnasium battery-storage environment whose controller plans
on a (possibly tampered) demand forecast, and attacks on that forecast.
"""

from battery_adv_env.system import InputDrivenSystem, LiftedSystem

__all__ = ["InputDrivenSystem", "LiftedSystem", "__version__"]
__version__ = "0.1.0"

# Register the Gymnasium ids on import (idempotent).
from battery_adv_env.envs import register_envs

register_envs()

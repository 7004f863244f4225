"""Controllers: the closed-form LQR, the convex MPC and any DPP cvxpy problem.

All share `Controller`'s interface: ``plan(x0, forecast) -> Plan`` and
``act(observation)`` to drive `BatteryStorageEnv` as a policy.
"""

from battery_adv_env.control.base import Controller, Plan
from battery_adv_env.control.cvxpy_controller import CvxpyController
from battery_adv_env.control.lqr import LQRController

__all__ = [
    "Controller",
    "CvxpyController",
    "LQRController",
    "MPCController",
    "Plan",
    "PlanBatch",
]


def __getattr__(name: str):
    """Import `MPCController` and `PlanBatch` lazily (their numba kernels compile on first use)."""
    if name == "MPCController":
        from battery_adv_env.control.mpc import MPCController

        return MPCController
    if name == "PlanBatch":
        from battery_adv_env.control.batch import PlanBatch

        return PlanBatch
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

"""Controllers that plan on a demand forecast: the LQR, the constrained MPC, any cvxpy problem.

* `LQRController`: the unconstrained input-driven LQR of Eq. (5), in closed form;
* `MPCController`: the constrained MPC of Eq. (10), solved exactly by the package's
  structured QP solver (`battery_adv_env.control.qp`), with its exact jacobian
  ``d u* / d S_hat`` (`battery_adv_env.control.sensitivity`) and batched planning;
  its bounds and energy budget are one frozen `MPCConstraints`;
* `CvxpyController`: any user-written DPP cvxpy problem as a controller;
* `Controller` / `Plan`: the interface every controller follows.

Sub-packages: `battery_adv_env.control.mpc` (the MPC controller), `.sensitivity`
(exact derivatives of plans), `.qp` (the solver: packed problems and the cold
solve), `.kernels` (the compiled C++ kernels, sources in ``csrc/``).

Example:
    >>> from battery_adv_env.control import LQRController
    >>> LQRController.__name__
    'LQRController'
"""

from __future__ import annotations

from battery_adv_env._lazy import lazy_exports

__all__ = [
    "Controller",
    "CvxpyController",
    "LQRController",
    "MPCConstraints",
    "MPCController",
    "Plan",
    "PlanBatch",
]

#: Where each public name is defined (imported on first access, PEP 562).
_WHERE = {
    "Controller": "battery_adv_env.control.base",
    "CvxpyController": "battery_adv_env.control.cvxpy_controller",
    "LQRController": "battery_adv_env.control.lqr",
    "MPCConstraints": "battery_adv_env.control.mpc.bounds",
    "MPCController": "battery_adv_env.control.mpc.controller",
    "Plan": "battery_adv_env.control.base",
    "PlanBatch": "battery_adv_env.control.mpc.batch",
}

__getattr__, __dir__ = lazy_exports(__name__, _WHERE, __all__)

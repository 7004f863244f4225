"""The RL battery controller and how the forecast attacks transfer to it: the old import path.

The code lives in modules of one concept each; this module re-exports their
public names, so ``from agents.rl_controller import X`` keeps working:

- `agents.rl_policy`: `RLController`, `ObservationNormalizer`,
  `make_controller_env`, `CONTROLLER_FORMAT`;
- `agents.controller_training`: `train_controller`, `ControllerTrainResult`;
- `agents.policy_attack`: `PolicyGradientAttack`;
- `agents.closed_loop`: `run_closed_loop`, `mpc_like`, `clean_costs`;
- `agents.transfer`: `transfer_table`, `controller_report`, `TRANSFER_ATTACKS`.

Model files hold pickles: load only models you trained or trust.
"""

from __future__ import annotations

from agents.closed_loop import clean_costs, mpc_like, run_closed_loop
from agents.controller_training import ControllerTrainResult, train_controller
from agents.policy_attack import PolicyGradientAttack
from agents.rl_policy import (
    CONTROLLER_FORMAT,
    ObservationNormalizer,
    RLController,
    controller_space,
    make_controller_env,
)
from agents.transfer import TRANSFER_ATTACKS, controller_report, transfer_table

__all__ = [
    "CONTROLLER_FORMAT",
    "TRANSFER_ATTACKS",
    "ControllerTrainResult",
    "ObservationNormalizer",
    "PolicyGradientAttack",
    "RLController",
    "clean_costs",
    "controller_report",
    "controller_space",
    "make_controller_env",
    "mpc_like",
    "run_closed_loop",
    "train_controller",
    "transfer_table",
]

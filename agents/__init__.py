"""Learned agents around battery-adv-env (the optional "rl" extra: SB3 and torch).

- `LearnedAttack` (`agents.learned_attack`): a trained adversary policy as an `Attack`;
- `train_adversary`, `adversary_report` (`agents.train`): training on `AdversaryEnv`;
- `RLController`, `train_controller` (`agents.rl_controller`): an RL battery
  controller, the second victim of the forecast attacks;
- `ModelFileError` (`agents.model_files`): a model or metadata file that
  exists but cannot be read (the message names the file).

`agents.train` and `agents.rl_controller` re-export the names of the modules
of one concept each that hold the code (see their docstrings).

Importing `agents` needs neither torch nor SB3; using a trained model or
training one does, and raises an `ImportError` naming the extra when they
are missing (``pip install "battery-adv-env[rl]"``, after torch==2.13.0).
SB3 model files are pickles: load only models you trained or trust.
"""

from __future__ import annotations

import importlib
from typing import Any

__all__ = [
    "LearnedAttack",
    "ModelFileError",
    "PolicyGradientAttack",
    "RLController",
    "adversary_report",
    "controller_report",
    "train_adversary",
    "train_controller",
]

_WHERE = {
    "LearnedAttack": "learned_policy",
    "ModelFileError": "model_files",
    "adversary_report": "report",
    "train_adversary": "adversary",
    "PolicyGradientAttack": "policy_attack",
    "RLController": "rl_policy",
    "controller_report": "transfer",
    "train_controller": "controller_training",
}


def __getattr__(name: str) -> Any:
    """Import the public names lazily from their submodules."""
    if name in _WHERE:
        return getattr(importlib.import_module(f"agents.{_WHERE[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)

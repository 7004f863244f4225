"""Learned agents around battery-adv-env (the optional "rl" extra: SB3 and torch).

* `agents.adversary`: the learned adversary, trained on `AdversaryEnv`
  (`train_adversary`, `report_adversaries`) and used as an attack (`LearnedAttack`);
* `agents.controller`: the RL battery controller, the second victim
  (`RLController`, `train_controller`, `report_controller`, `PolicyGradientAttack`);
* `agents.policies`: the SB3 policy classes of the adversary;
* `ModelFileError`: a model or metadata file that exists but cannot be read.

Importing `agents` needs neither torch nor SB3; using a trained model or
training one does, and raises an `ImportError` naming the extra when they
are missing (``pip install "battery-adv-env[rl]"``, after torch==2.13.0).
SB3 model files are pickles: load only models you trained or trust.
"""

from __future__ import annotations

from battery_adv_env._lazy import lazy_exports

__all__ = [
    "LearnedAttack",
    "ModelFileError",
    "PolicyGradientAttack",
    "RLController",
    "report_adversaries",
    "report_controller",
    "train_adversary",
    "train_controller",
]

#: Where each public name is defined (imported on first access, PEP 562).
_WHERE = {
    "LearnedAttack": "agents.adversary.learned_attack",
    "ModelFileError": "agents.model_files",
    "PolicyGradientAttack": "agents.controller.policy_attack",
    "RLController": "agents.controller.policy",
    "report_adversaries": "agents.adversary.report",
    "report_controller": "agents.controller.transfer",
    "train_adversary": "agents.adversary.train",
    "train_controller": "agents.controller.training",
}

__getattr__, __dir__ = lazy_exports(__name__, _WHERE, __all__)

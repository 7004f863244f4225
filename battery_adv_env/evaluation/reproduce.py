"""The former home of `reproduce` and its helpers, kept so that old imports work.

`reproduce` (the paper's Sec. IV end to end, written to a directory) and
`run_experiment` live in `battery_adv_env.evaluation.experiment`, `build_series`
in `battery_adv_env.evaluation.run_series`, the README updater in
`battery_adv_env.evaluation.readme` and the ``battery-adv reproduce`` /
``evaluate`` commands (`add_experiment_commands`) in
`battery_adv_env.evaluation.commands`; all stay importable from here.
"""

from __future__ import annotations

import importlib
from typing import Any

from battery_adv_env.evaluation.experiment import build_series, reproduce, run_experiment
from battery_adv_env.evaluation.readme import README_MARKERS, update_readme

__all__ = [
    "README_MARKERS",
    "add_experiment_commands",  # noqa: F822 (lazy: see __getattr__)
    "build_series",
    "reproduce",
    "run_experiment",
    "update_readme",
]


def __getattr__(name: str) -> Any:
    """Keep ``add_experiment_commands`` importable from here (it lives in `commands`)."""
    if name == "add_experiment_commands":
        module = importlib.import_module("battery_adv_env.evaluation.commands")
        return module.add_experiment_commands
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

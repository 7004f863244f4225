"""Train the learned adversary and report on it: the old import path of these names.

The code lives in modules of one concept each; this module re-exports their
public names, so ``from agents.train import X`` keeps working:

- `agents.adversary`: `train_adversary`, `default_hyperparams`, `TrainResult`;
- `agents.adversary_env`: `holdout_windows`, `make_adversary_env`, the held-out constants;
- `agents.evaluation`: `evaluate_model`, `compare_attacks`, `ReportSetting`;
- `agents.report`: `REPORT_SETTINGS`, `adversary_report`, `render_report`;
- `agents.curves`: `plot_learning_curve`, `learning_curve_figure`;
- `agents.commands`: `add_agent_commands` (the ``battery-adv`` commands);
- `agents.policies`: `TanhMeanPolicy` (created on first access; models saved
  before the split name it ``agents.train.TanhMeanPolicy``, resolved here).

SB3 and torch (the "rl" extra) are imported only when a function runs.
Model files hold pickles: load only models you trained (see `LearnedAttack`).
"""

from __future__ import annotations

from typing import Any

from agents.adversary import TrainResult, default_hyperparams, train_adversary
from agents.adversary_env import (
    ARIMA_EVAL_SEEDS,
    ARIMA_TRAIN_START,
    PJM_HOLDOUT_YEAR,
    held_out_series,
    holdout_windows,
    make_adversary_env,
)
from agents.commands import add_agent_commands
from agents.curves import learning_curve_figure, plot_learning_curve
from agents.evaluation import ReportSetting, compare_attacks, evaluate_model
from agents.report import REPORT_SETTINGS, adversary_report, render_report

__all__ = [
    "ARIMA_EVAL_SEEDS",
    "ARIMA_TRAIN_START",
    "PJM_HOLDOUT_YEAR",
    "REPORT_SETTINGS",
    "ReportSetting",
    "TrainResult",
    "add_agent_commands",
    "adversary_report",
    "compare_attacks",
    "default_hyperparams",
    "evaluate_model",
    "held_out_series",
    "holdout_windows",
    "learning_curve_figure",
    "make_adversary_env",
    "plot_learning_curve",
    "render_report",
    "train_adversary",
]


def __getattr__(name: str) -> Any:
    """Resolve `TanhMeanPolicy` from `agents.policies` on first access (needs torch)."""
    if name == "TanhMeanPolicy":
        from agents import policies

        return policies.TanhMeanPolicy
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

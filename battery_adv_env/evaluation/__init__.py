"""The sweep engine: controllers x attacks x budgets x series, as tidy DataFrames.

* `evaluate`: open-loop sweeps (one plan per series), in parallel through joblib
  or a Dask cluster; `closed_loop_evaluate`: receding-horizon episodes with every
  forecast window attacked; `run_episode`: one such episode;
* `AttackSettings` (how the attacks run) and `RunSettings` (how the sweep is
  executed): the frozen settings both sweeps take;
* `SeriesSet`: the demand series a sweep runs on; `ControllerSpec`: a picklable
  recipe of a victim controller (optionally built per budget);
* the attack registry (`ATTACKS`, `register_attack`, `get_attack`, ...);
* statistics (`summarize`, `ratio_of_means`, `mean_of_ratios`, `bootstrap_ci`,
  `wilcoxon_p`).

The studies built on it (the paper's Sec. IV, the robustness report, the detection
studies) live one layer up, in `battery_adv_env.studies`.
"""

from __future__ import annotations

from battery_adv_env._lazy import lazy_exports

# Imported here, not lazily: each is also the name of its submodule, which would shadow it.
from battery_adv_env.evaluation.closed_loop_evaluate import closed_loop_evaluate
from battery_adv_env.evaluation.evaluate import evaluate

__all__ = [
    "ATTACKS",
    "AttackContext",
    "AttackImportNotAllowedError",
    "AttackSettings",
    "AttackSpec",
    "AttackUnavailableError",
    "ControllerSpec",
    "RunSettings",
    "SeriesSet",
    "available_attacks",
    "bootstrap_ci",
    "closed_loop_evaluate",
    "evaluate",
    "get_attack",
    "mean_of_ratios",
    "ratio_of_means",
    "register_attack",
    "run_episode",
    "summarize",
    "wilcoxon_p",
]

#: Where each public name is defined (imported on first access, PEP 562).
_WHERE = {
    "ATTACKS": "battery_adv_env.evaluation.registry",
    "AttackContext": "battery_adv_env.evaluation.registry",
    "AttackImportNotAllowedError": "battery_adv_env.evaluation.registry",
    "AttackSettings": "battery_adv_env.evaluation.settings",
    "AttackSpec": "battery_adv_env.evaluation.registry",
    "AttackUnavailableError": "battery_adv_env.evaluation.registry",
    "ControllerSpec": "battery_adv_env.evaluation.victims",
    "RunSettings": "battery_adv_env.evaluation.settings",
    "SeriesSet": "battery_adv_env.evaluation.series",
    "available_attacks": "battery_adv_env.evaluation.registry",
    "bootstrap_ci": "battery_adv_env.evaluation.stats",
    "get_attack": "battery_adv_env.evaluation.registry",
    "mean_of_ratios": "battery_adv_env.evaluation.stats",
    "ratio_of_means": "battery_adv_env.evaluation.stats",
    "register_attack": "battery_adv_env.evaluation.registry",
    "run_episode": "battery_adv_env.evaluation.receding_horizon",
    "summarize": "battery_adv_env.evaluation.stats",
    "wilcoxon_p": "battery_adv_env.evaluation.stats",
}

__getattr__, __dir__ = lazy_exports(__name__, _WHERE, __all__)

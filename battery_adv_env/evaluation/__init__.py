"""The experiment layer: the paper's protocol, `evaluate`, statistics, figures and reports.

* `paper_protocol` / `paper_series`: Sec. IV's settings and series as a preset;
* `evaluate`: attacks x budgets x series against a controller, a tidy DataFrame,
  in parallel through joblib or a Dask cluster;
* `summarize`: average increases (ratio of means, the paper's convention, and the
  mean of per-series ratios, with bootstrap intervals) and Wilcoxon tests;
* `reproduce`: the whole of Sec. IV end to end (CSV, Markdown, JSON, figures);
* `closed_loop_evaluate`: receding-horizon episodes under the ForecastAttack wrapper.

`evaluate` and `reproduce` are imported here (each is also the name of its
submodule); the other names are imported on first use.
"""

from __future__ import annotations

import importlib
from typing import Any

from battery_adv_env.evaluation.evaluate import evaluate
from battery_adv_env.evaluation.reproduce import reproduce

__all__ = [
    "ATTACKS",
    "PAPER_RESULTS",
    "AttackContext",
    "AttackImportNotAllowedError",
    "AttackSpec",
    "AttackUnavailableError",
    "PaperProtocol",
    "SeriesSet",
    "arima_set",
    "available_attacks",
    "bootstrap_ci",
    "closed_loop_evaluate",
    "evaluate",
    "get_attack",
    "mean_of_ratios",
    "paper_protocol",
    "paper_series",
    "pjm_sliding_windows",
    "ratio_of_means",
    "register_attack",
    "render_readme_section",
    "reproduce",
    "summarize",
    "wilcoxon_p",
]

_WHERE = {
    "ATTACKS": "registry",
    "AttackContext": "registry",
    "AttackSpec": "registry",
    "AttackImportNotAllowedError": "registry",
    "AttackUnavailableError": "registry",
    "available_attacks": "registry",
    "get_attack": "registry",
    "register_attack": "registry",
    "PAPER_RESULTS": "protocol",
    "PaperProtocol": "protocol",
    "SeriesSet": "series",
    "arima_set": "protocol",
    "paper_protocol": "protocol",
    "paper_series": "protocol",
    "pjm_sliding_windows": "protocol",
    "bootstrap_ci": "stats",
    "mean_of_ratios": "stats",
    "ratio_of_means": "stats",
    "summarize": "stats",
    "wilcoxon_p": "stats",
    "render_readme_section": "report",
    "closed_loop_evaluate": "closed_loop",
}


def __getattr__(name: str) -> Any:
    """Import the public names lazily from their submodules."""
    if name in _WHERE:
        module = importlib.import_module(f"battery_adv_env.evaluation.{_WHERE[name]}")
        return getattr(module, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)

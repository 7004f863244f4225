"""The studies and reports built on the sweep engine: the paper, robustness, detection.

* `battery_adv_env.studies.paper`: Sec. IV of the paper as a preset
  (`paper_protocol`, `paper_series`) and `reproduce`, end to end (CSV, Markdown,
  JSON, the figures equivalent to Fig. 2 and 3);
* `battery_adv_env.studies.robustness`: `report_robustness`, every controller
  against every attack, open and closed loop, with certificates and detection;
* `battery_adv_env.studies.detection`: ROC curves, AUC and detection delays
  (`study_detection`, `measure_detection_delays`);
* `update_readme`: write a generated section between two marker lines.
"""

from __future__ import annotations

from battery_adv_env._lazy import lazy_exports

__all__ = [
    "PAPER_RESULTS",
    "FigureFrame",
    "PaperProtocol",
    "RobustnessSettings",
    "arima_set",
    "measure_detection_delays",
    "paper_protocol",
    "paper_series",
    "pjm_sliding_windows",
    "render_readme_section",
    "report_robustness",
    "reproduce",
    "run_experiment",
    "study_detection",
    "update_readme",
    "write_robustness",
]

#: Where each public name is defined (imported on first access, PEP 562).
_WHERE = {
    "PAPER_RESULTS": "battery_adv_env.studies.paper.protocol",
    "PaperProtocol": "battery_adv_env.studies.paper.protocol",
    "RobustnessSettings": "battery_adv_env.studies.robustness.settings",
    "FigureFrame": "battery_adv_env.studies.panels",
    "arima_set": "battery_adv_env.studies.paper.protocol",
    "measure_detection_delays": "battery_adv_env.studies.detection.delays",
    "study_detection": "battery_adv_env.studies.detection.roc",
    "paper_protocol": "battery_adv_env.studies.paper.protocol",
    "paper_series": "battery_adv_env.studies.paper.protocol",
    "pjm_sliding_windows": "battery_adv_env.studies.paper.protocol",
    "render_readme_section": "battery_adv_env.studies.paper.report",
    "reproduce": "battery_adv_env.studies.paper.experiment",
    "report_robustness": "battery_adv_env.studies.robustness.report",
    "run_experiment": "battery_adv_env.studies.paper.experiment",
    "update_readme": "battery_adv_env.studies.readme",
    "write_robustness": "battery_adv_env.studies.robustness.report",
}

__getattr__, __dir__ = lazy_exports(__name__, _WHERE, __all__)

"""The RL controllers as victims of the robustness report (``battery-adv robustness --rl-model``).

`battery_adv_env.studies.robustness.report` runs any policy with
``act(observation)`` in the closed loop but cannot import ``agents`` (it is
below it); `policy_victims` loads the model files the user named and files
them under the dataset their metadata says they were trained on.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping
from typing import Any

from agents.controller.policy import RLController

__all__ = ["policy_victims"]

#: The report's dataset of each battery env id a controller can be trained on.
DATASET_OF_ENV = {
    "BatteryAdv/BatteryStorageARIMA-v0": "arima",
    "BatteryAdv/BatteryStorage-v0": "pjm",
}


def policy_victims(models: Mapping[str, Any]) -> dict[str, dict[str, RLController]]:
    """Load ``label -> model file`` as `RLController` victims, keyed by their dataset.

    Loading a model unpickles it (runs code from the file): give only files
    you trained or trust; each file loaded is named on stderr. Labels whose
    file is None are left out.

    Returns:
        ``{dataset: {label: RLController}}`` for `report_robustness`'s ``policies``.

    Raises:
        ValueError: if a model was trained on an env the report has no windows for.
        FileNotFoundError: if a file or its metadata is missing.

    Example:
        >>> policy_victims({"rl": None})
        {}
    """
    out: dict[str, dict[str, RLController]] = {}
    for label, path in models.items():
        if path is None:
            continue
        ctrl = RLController(path)
        env_id = ctrl.metadata.get("env_id")
        if env_id not in DATASET_OF_ENV:
            raise ValueError(
                f"`{label}` model {str(path)!r} was trained on {env_id!r}; the robustness "
                f"report has windows for {sorted(DATASET_OF_ENV)}"
            )
        sys.stderr.write(f"battery-adv: loaded the {label} controller from {path}\n")
        out.setdefault(DATASET_OF_ENV[env_id], {})[label] = ctrl
    return out

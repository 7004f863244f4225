"""`RobustnessSettings`: the settings of the robustness report, made once and passed down.

`report_robustness` takes one `RobustnessSettings` (the command line builds it
from its flags) and hands it, or the values it holds, down to each part (the
open-loop sweep, the closed loop, the policies, the trade-off), so no part goes
back up to fetch a setting.

Example:
    >>> settings = RobustnessSettings(datasets=("arima",), held_out=0, steps=2)
    >>> settings.protocol("arima").deltas, settings.false_alarm_rate
    ((0.3, 1.0, 3.0), 0.05)
    >>> RobustnessSettings(false_alarm_rate=1.5)
    Traceback (most recent call last):
    ...
    ValueError: `false_alarm_rate` must be in (0, 1), got 1.5
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

from battery_adv_env._validation import (
    check_bool,
    check_nonnegative,
    check_nonnegative_int,
    check_positive_int,
    check_real,
)
from battery_adv_env.studies.paper.protocol import DatasetProtocol, paper_protocol
from battery_adv_env.studies.robustness.sweep import OPEN_LOOP_ATTACKS

__all__ = ["DATASETS", "FALSE_ALARM_RATE", "RobustnessSettings"]

#: The report's datasets.
DATASETS = ("pjm", "arima")
#: The false-alarm rate of the stealthy attack's detector constraint (and of the trade-off).
FALSE_ALARM_RATE = 0.05


def _check_names(value: Any, name: str) -> tuple[str, ...]:
    if isinstance(value, str) or not isinstance(value, Sequence):
        raise TypeError(f"`{name}` must be a sequence of strings, got {value!r}")
    out = tuple(value)
    if not all(isinstance(v, str) for v in out):
        raise TypeError(f"`{name}` must be a sequence of strings, got {value!r}")
    return out


@dataclass(frozen=True)
class RobustnessSettings:
    """What the robustness report runs (see `report_robustness`).

    Attributes:
        datasets: "pjm" and/or "arima" (default both, PJM first).
        held_out: held-out windows per dataset, an int >= 0 (default 10; 0: the paper's
            windows only).
        attacks: the open-loop attacks (default `OPEN_LOOP_ATTACKS`); "learned" runs only
            with ``learned_model``.
        closed_loop: add the closed-loop rows of the re-planning MPC on both window sets
            (minutes; default False).
        steps: PGD steps of the gradient attacks (and Adam steps in the closed loop), an
            int >= 1 (default 5).
        seed: the seed of the detectors' fits, the detection AUCs, the statistics, the
            closed loop and the trade-off, an int >= 0 (default 0). The open-loop sweep
            keeps seed 0 (as it always has).
        false_alarm_rate: the detector's false-alarm rate in (0, 1) of the stealthy attack
            and the trade-off (default `FALSE_ALARM_RATE`, 5 %).
        budgets: dataset -> its l2 budgets (finite, >= 0), replacing the protocol's (None,
            the default: the paper's, ARIMA 0.3, 1, 3; PJM 2, 7, 20). The robust MPCs'
            radii are multiples of each.
        learned_model: a learned attack's model file (trusted files only), or None.
        tradeoff: add the cost-detection trade-off (`tradeoff_report`, a few seconds;
            default True).
        data_path: the PJM data (a file or directory; None: the default location).
        progress: a tqdm bar over the (dataset, window set) runs (default True).

    Raises:
        TypeError: on a field of the wrong type (e.g. a string for ``datasets``, a
            float for ``steps``, a non-bool flag).
        ValueError: on an unknown or missing dataset, ``held_out < 0``, ``steps < 1``,
            ``seed < 0``, a ``false_alarm_rate`` outside (0, 1), or a negative budget.
    """

    datasets: Sequence[str] = DATASETS
    held_out: int = 10
    attacks: Sequence[str] = OPEN_LOOP_ATTACKS
    closed_loop: bool = False
    steps: int = 5
    seed: int = 0
    false_alarm_rate: float = FALSE_ALARM_RATE
    budgets: Mapping[str, Sequence[float]] | None = None
    learned_model: Any = None
    tradeoff: bool = True
    data_path: Any = None
    progress: bool = True

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        datasets = _check_names(self.datasets, "datasets")
        bad = [d for d in datasets if d not in DATASETS]
        if bad or not datasets:
            raise ValueError(f"`datasets` must be among ('pjm', 'arima'), got {list(datasets)!r}")
        set_(self, "datasets", datasets)
        set_(self, "held_out", check_nonnegative_int(self.held_out, "held_out"))
        set_(self, "attacks", _check_names(self.attacks, "attacks"))
        set_(self, "steps", check_positive_int(self.steps, "steps"))
        set_(self, "seed", check_nonnegative_int(self.seed, "seed"))
        rate = check_real(self.false_alarm_rate, "false_alarm_rate")
        if not 0.0 < rate < 1.0:
            raise ValueError(f"`false_alarm_rate` must be in (0, 1), got {self.false_alarm_rate!r}")
        set_(self, "false_alarm_rate", rate)
        if self.budgets is not None:
            if not isinstance(self.budgets, Mapping):
                raise TypeError(f"`budgets` must be a mapping or None, got {self.budgets!r}")
            budgets = {
                str(k): tuple(check_nonnegative(d, "budgets") for d in v)
                for k, v in self.budgets.items()
            }
            set_(self, "budgets", budgets)
        if self.learned_model is not None and not isinstance(
            self.learned_model, (str, os.PathLike)
        ):
            raise TypeError(f"`learned_model` must be a path or None, got {self.learned_model!r}")
        for name in ("closed_loop", "tradeoff", "progress"):
            check_bool(getattr(self, name), name)

    def protocol(self, dataset: str) -> DatasetProtocol:
        """Return the dataset's protocol (power box, budgets), with ``budgets`` if given."""
        proto = paper_protocol().datasets[dataset]
        if self.budgets is not None and dataset in self.budgets:
            proto = replace(proto, deltas=tuple(self.budgets[dataset]))
        return proto

    def attacks_run(self) -> tuple[list[str], list[tuple[str, str]]]:
        """Return the open-loop attacks run, and (what, why) of those left out."""
        attacks = list(self.attacks)
        if "learned" in attacks and self.learned_model is None:
            attacks.remove("learned")
            return attacks, [("learned", "no learned_model given")]
        return attacks, []

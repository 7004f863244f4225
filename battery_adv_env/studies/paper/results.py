"""`ExperimentResults` (what an experiment produced) and its JSON summary, with a schema check."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

__all__ = [
    "JSON_ATTACKS",
    "ExperimentResults",
    "open_loop_rows",
    "summary_json",
    "validate_summary",
]

#: The attack names of the paper's rows in the JSON summary.
JSON_ATTACKS = ("original", "cost", "random", "max_u", "l1_u")
_ROW_KEYS = ("controller", "attack", "delta", "cost_ratio", "max_u_ratio", "l1_u_ratio", "p_value")


@dataclass
class ExperimentResults:
    """Everything an experiment produced, as `reproduce` returns it.

    Attributes:
        frame: the tidy frame of `evaluate` for every dataset and setting (with
            the ``forecast`` / ``u`` object columns when arrays were kept).
        summary: `summarize` of the frame.
        lambda1: dataset -> dominant eigenvalue of ``Psi`` at its horizon.
        timings: stage -> seconds.
        figures: figure name -> path of the written PNG.
        config: the run's settings (datasets, windows, norm, method, ...).
        files: output name -> path of the written file.
        skipped: the attacks left out for a victim that they cannot attack
            (`AttackUnavailableError`): dicts with "dataset", "attack",
            "controller" and "reason".

    Example:
        >>> from battery_adv_env.studies import reproduce
        >>> res = reproduce(None, datasets=["arima"], figures=False)
        >>> sorted(res.lambda1), len(res.frame), summary_json(res)["arima"]["rows"][0]["attack"]
        (['arima'], 170, 'original')
    """

    frame: pd.DataFrame
    summary: pd.DataFrame
    lambda1: dict[str, float]
    timings: dict[str, float] = field(default_factory=dict)
    figures: dict[str, Path] = field(default_factory=dict)
    config: dict[str, Any] = field(default_factory=dict)
    files: dict[str, Path] = field(default_factory=dict)
    skipped: list[dict[str, str]] = field(default_factory=list)


def _none_if_nan(value: Any) -> float | None:
    if value is None:
        return None
    value = float(value)
    return None if math.isnan(value) else value


def open_loop_rows(summary: pd.DataFrame) -> pd.DataFrame:
    """Return the open-loop rows of a summary (all of them without a "setting" column)."""
    if "setting" in summary.columns:
        return summary[summary["setting"] == "open_loop"]
    return summary


def _json_rows(summary: pd.DataFrame, dataset: str) -> list[dict[str, Any]]:
    rows = []
    part = summary[summary["dataset"] == dataset]
    for rec in part.to_dict("records"):
        lqr = rec["controller"] == "lqr"
        rows.append(
            {
                "controller": rec["controller"],
                "attack": rec["attack"],
                "delta": float(rec["delta"]),
                "cost_ratio": float(rec["cost_ratio"]),
                "max_u_ratio": None if lqr else _none_if_nan(rec["max_u_ratio"]),
                "l1_u_ratio": None if lqr else _none_if_nan(rec["l1_u_ratio"]),
                "p_value": _none_if_nan(rec["p_value"]),
            }
        )
    return rows


def summary_json(results: ExperimentResults) -> dict[str, Any]:
    """Return the ``--json`` summary: ``{dataset: {"lambda1": float, "rows": [...]}}``.

    Every row is ``{"controller": "lqr" | "mpc", "attack": ..., "delta": float,
    "cost_ratio": float, "max_u_ratio": float | None, "l1_u_ratio": float | None,
    "p_value": float | None}``: ratios of the means across the series (attacked
    over original). The "original" rows have ``delta = 0`` and ratios 1. The
    LQR rows (Fig. 2) carry no action ratios (None); ``p_value`` is the paired
    Wilcoxon test of the attack's target (cost, max u or ||u||_1) against Random
    at the same delta, None for "original" and "random". Open-loop rows only;
    closed-loop rows, when run, are under the extra key "closed_loop".

    Args:
        results: the experiment.

    Returns:
        A JSON-serialisable dict (no NaN: missing values are None).

    Example:
        >>> from battery_adv_env.studies import reproduce
        >>> out = summary_json(reproduce(None, datasets=["arima"], figures=False))
        >>> cost = [r for r in out["arima"]["rows"] if r["attack"] == "cost"]
        >>> [round(r["cost_ratio"], 3) for r in cost], cost[0]["max_u_ratio"]
        ([1.074, 1.825, 8.422], None)
    """
    out: dict[str, Any] = {}
    summary = results.summary
    open_loop = open_loop_rows(summary)
    for dataset in dict.fromkeys(summary["dataset"]):
        entry: dict[str, Any] = {
            "lambda1": float(results.lambda1[dataset]),
            "rows": _json_rows(open_loop, dataset),
        }
        if "setting" in summary.columns:
            closed = summary[
                (summary["setting"] == "closed_loop") & (summary["dataset"] == dataset)
            ]
            if len(closed):
                entry["closed_loop"] = _json_rows(closed, dataset)
        out[dataset] = entry
    return out


def validate_summary(obj: Any, *, paper_attacks_only: bool = False) -> None:
    """Check that ``obj`` follows the schema of `summary_json`.

    Args:
        obj: the parsed JSON.
        paper_attacks_only: also require every attack to be one of `JSON_ATTACKS`.

    Raises:
        ValueError: naming the first entry that breaks the schema.

    Example:
        >>> validate_summary({"arima": {"lambda1": 1.0, "rows": []}})
        >>> validate_summary({"arima": {"rows": []}})
        Traceback (most recent call last):
        ...
        ValueError: `summary['arima']` must have the keys ['lambda1', 'rows'], got ['rows']
    """
    if not isinstance(obj, dict) or not obj:
        raise ValueError(
            f"`summary` must be a non-empty dict of datasets, got {type(obj).__name__}"
        )
    for name, entry in obj.items():
        where = f"`summary[{name!r}]`"
        if not isinstance(entry, dict) or not {"lambda1", "rows"} <= set(entry):
            got = sorted(entry) if isinstance(entry, dict) else type(entry).__name__
            raise ValueError(f"{where} must have the keys ['lambda1', 'rows'], got {got}")
        if not isinstance(entry["lambda1"], float) or not math.isfinite(entry["lambda1"]):
            raise ValueError(f"{where}['lambda1'] must be a finite float, got {entry['lambda1']!r}")
        for key in ("rows", "closed_loop"):
            for i, row in enumerate(entry.get(key, [])):
                _validate_row(row, f"{where}[{key!r}][{i}]", paper_attacks_only)


def _validate_row(row: Any, where: str, paper_attacks_only: bool) -> None:
    if not isinstance(row, dict) or set(row) != set(_ROW_KEYS):
        got = sorted(row) if isinstance(row, dict) else type(row).__name__
        raise ValueError(f"{where} must have exactly the keys {sorted(_ROW_KEYS)}, got {got}")
    if row["controller"] not in ("lqr", "mpc") and not isinstance(row["controller"], str):
        raise ValueError(f"{where}['controller'] must be a string, got {row['controller']!r}")
    if not isinstance(row["attack"], str) or (
        paper_attacks_only and row["attack"] not in JSON_ATTACKS
    ):
        raise ValueError(f"{where}['attack'] must be one of {JSON_ATTACKS}, got {row['attack']!r}")
    for key in ("delta", "cost_ratio"):
        if not isinstance(row[key], float) or not math.isfinite(row[key]):
            raise ValueError(f"{where}[{key!r}] must be a finite float, got {row[key]!r}")
    for key in ("max_u_ratio", "l1_u_ratio", "p_value"):
        if row[key] is not None and not isinstance(row[key], float):
            raise ValueError(f"{where}[{key!r}] must be a float or None, got {row[key]!r}")
    if row["attack"] == "original" and (
        row["delta"] != 0.0
        or row["cost_ratio"] != 1.0
        or any(row[k] not in (None, 1.0) for k in ("max_u_ratio", "l1_u_ratio"))
    ):
        raise ValueError(f"{where}: an 'original' row must have delta 0 and ratios 1, got {row}")


# -- tables ------------------------------------------------------------------------------

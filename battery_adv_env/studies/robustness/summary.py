"""The README's summary of the robustness report (``battery-adv robustness --readme``).

Three tables from a `RobustnessResult`, on the paper's windows:

- open loop: per victim and budget, the strongest attack (the largest mean
  increase), its certificate and detection AUC, and the stealthy attack's;
- closed loop: per victim (the re-planning MPC and the policies) and budget,
  the increase under Random, Cost Adv, the transferred gradient (the MPC's
  max-u gradient for the MPC, the MPC's cost gradient for a policy), the
  online attack and the white-box closed-loop attack;
- the cost-detection trade-off (`tradeoff_markdown`), when the result has it.

`write_summary` puts them between ``<!-- robustness:start -->`` and
``<!-- robustness:end -->`` of a README.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from battery_adv_env.studies.readme import update_readme

__all__ = [
    "SUMMARY_MARKERS",
    "closed_loop_summary",
    "open_loop_summary",
    "summary_markdown",
    "write_summary",
]

#: The README lines between which `write_summary` writes.
SUMMARY_MARKERS = ("<!-- robustness:start -->", "<!-- robustness:end -->")
#: The open-loop victims of the summary (the 0.5x robust MPC is in the full report).
OPEN_VICTIMS = ("lqr", "mpc", "robust_mpc_1x", "robust_mpc_2x")
#: The closed-loop columns: label -> the attack of each victim kind.
CLOSED_COLUMNS = {
    "Random": ("random", "random"),
    "Cost Adv": ("cost", "cost"),
    "transferred gradient": ("max_u", "transfer_mpc"),
    "online": ("online_cost", "online_cost"),
    "white-box closed loop": ("closed_loop_cost", "closed_loop_cost"),
}


def _g(value: float) -> str:
    return "-" if not np.isfinite(value) else f"{value:.3g}"


def _pct(value: float) -> str:
    return "-" if not np.isfinite(value) else f"{value:+.3g} %"


def _paper(table: pd.DataFrame, setting: str) -> pd.DataFrame:
    return table[(table["windows"] == "paper") & (table["setting"] == setting)]


def open_loop_summary(table: pd.DataFrame) -> str:
    """Return the open-loop Markdown table (see the module docstring).

    Example:
        >>> t = pd.DataFrame({"dataset": "arima", "windows": "paper", "setting": "open_loop",
        ...     "controller": "lqr", "attack": ["cost", "stealthy"], "budget": 1.0,
        ...     "clean_cost": 10.0, "increase_pct": [50.0, 40.0], "certificate": 15.0,
        ...     "within_certificate": True, "auc": [0.6, 0.55]})
        >>> open_loop_summary(t).splitlines()[2]
        '| ARIMA | lqr | 1 | 10 | cost: +50 % | 15 (yes) | 0.60 | +40 %, 0.55 |'
    """
    rows = _paper(table, "open_loop")
    head = (
        "| dataset | victim | δ | clean J | strongest attack: increase | certificate (held) "
        "| its detection AUC | stealthy: increase, AUC |"
    )
    lines = [head, "|---|---|---:|---:|---:|---:|---:|---:|"]
    for name in dict.fromkeys(rows["dataset"]):
        for victim in OPEN_VICTIMS:
            part = rows[(rows["dataset"] == name) & (rows["controller"] == victim)]
            for delta in sorted(set(part["budget"])):
                here = part[part["budget"] == delta]
                best = here.loc[here["increase_pct"].idxmax()]
                held = "yes" if bool(best["within_certificate"]) else "no"
                cert = "-" if not np.isfinite(best["certificate"]) else f"{_g(best['certificate'])}"
                cert += f" ({held})" if cert != "-" else ""
                stealthy = here[here["attack"] == "stealthy"]
                st = (
                    f"{_pct(stealthy['increase_pct'].iloc[0])}, {stealthy['auc'].iloc[0]:.2f}"
                    if len(stealthy)
                    else "-"
                )
                lines.append(
                    f"| {name.upper()} | {victim} | {delta:g} | {_g(best['clean_cost'])} "
                    f"| {best['attack']}: {_pct(best['increase_pct'])} | {cert} "
                    f"| {best['auc']:.2f} | {st} |"
                )
    return "\n".join(lines)


def closed_loop_summary(table: pd.DataFrame) -> str:
    """Return the closed-loop Markdown table (empty if the result has no closed-loop rows).

    Example:
        >>> t = pd.DataFrame({"dataset": "arima", "windows": "paper", "setting": "closed_loop",
        ...     "controller": "rl", "attack": ["random", "transfer_mpc"], "budget": 1.0,
        ...     "clean_cost": 10.0, "increase_pct": [0.5, 2.0]})
        >>> closed_loop_summary(t).splitlines()[2]
        '| ARIMA | rl | 1 | 10 | +0.5 % | - | +2 % | - | - |'
    """
    rows = _paper(table, "closed_loop")
    if rows.empty:
        return ""
    head = "| dataset | victim | δ | clean J | " + " | ".join(CLOSED_COLUMNS) + " |"
    lines = [head, "|---|---|---:|---:|" + "---:|" * len(CLOSED_COLUMNS)]
    for name in dict.fromkeys(rows["dataset"]):
        part = rows[rows["dataset"] == name]
        for victim in dict.fromkeys(part["controller"]):
            mine = part[part["controller"] == victim]
            kind = 0 if victim == "mpc" else 1
            for delta in sorted(set(mine["budget"])):
                here = mine[mine["budget"] == delta].set_index("attack")["increase_pct"]
                cells = [
                    _pct(float(here.get(pair[kind], np.nan))) for pair in CLOSED_COLUMNS.values()
                ]
                clean = mine[mine["budget"] == delta]["clean_cost"].iloc[0]
                lines.append(
                    f"| {name.upper()} | {victim} | {delta:g} | {_g(clean)} | "
                    + " | ".join(cells)
                    + " |"
                )
    return "\n".join(lines)


def summary_markdown(result: Any) -> str:
    """Return the three summary tables of a `RobustnessResult`, with their captions."""
    from battery_adv_env.studies.robustness.tradeoff import tradeoff_markdown

    parts = [
        "Open loop (the paper's protocol: one plan on the whole tampered forecast), paper windows:",
        "",
        open_loop_summary(result.table),
        "",
    ]
    closed = closed_loop_summary(result.table)
    if closed:
        parts += [
            "Closed loop (re-planning every step on the window it sees, every window attacked), "
            "paper windows; increase of the realised cost:",
            "",
            closed,
            "",
        ]
    if result.tradeoff is not None:
        parts += [
            "Cost increase against detection (LQR victim, chi-square detector at 5 % false "
            "alarms; detected: share of tampered forecasts alarmed; * the detector, not the "
            "budget, limits the stealthy attack on some window):",
            "",
            tradeoff_markdown(result.tradeoff),
            "",
        ]
    parts.append(f"Run time of the report: {result.seconds:.0f} s.")
    return "\n".join(parts)


def write_summary(result: Any, readme: Any) -> bool:
    """Write `summary_markdown` between `SUMMARY_MARKERS` of ``readme``; True if it changed.

    Raises:
        ValueError: if the README lacks a marker line.
    """
    return update_readme(readme, summary_markdown(result), SUMMARY_MARKERS)

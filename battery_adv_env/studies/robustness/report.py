"""`robustness_report`: every controller against every attack (`battery-adv robustness`).

It runs, per dataset (PJM, ARIMA) and window set (the paper's, held-out):

1. the open-loop rows (`battery_adv_env.studies.robustness.sweep.robustness_open_loop_rows`)
   with their certificates and the detection AUC of every perturbation
   (a chi-square detector fitted on other windows' clean day-ahead forecasts);
2. optionally (``closed_loop=True``) the closed-loop rows of the re-planning
   MPC (`battery_adv_env.studies.robustness.replanning`);
3. with ``policies`` (the RL controllers of ``agents``, handed in by the
   caller), their closed-loop rows (`policy_rows`);
4. the trade-off of cost increase against detection probability
   (`battery_adv_env.studies.robustness.tradeoff`), unless ``tradeoff=False``;

aggregates them (`battery_adv_env.studies.robustness.table.aggregate`) and
writes ``robustness.csv`` (the table), ``robustness_rows.csv`` (per window),
``robustness.md``, optionally ``robustness.json``, the figures
``robustness_cost_vs_delta.png`` and ``robustness_price.png``, and the
trade-off's ``robustness_tradeoff.csv`` and ``robustness_tradeoff.png``, and the ROC
curves of the chi-square detector at the paper's budgets, ``robustness_roc.png``.
"""

from __future__ import annotations

import json
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from battery_adv_env._validation import check_positive_int
from battery_adv_env.evaluation.registry import AttackContext, AttackSpec
from battery_adv_env.studies.paper.protocol import paper_protocol, paper_series
from battery_adv_env.studies.robustness.sweep import (
    OPEN_LOOP_ATTACKS,
    VICTIMS,
    RobustnessResult,
    certified_costs,
    detection_aucs,
    fit_detector,
    held_out_series,
    robustness_open_loop_rows,
)
from battery_adv_env.studies.robustness.table import aggregate, markdown_table

__all__ = ["FALSE_ALARM_RATE", "robustness_report", "write_robustness"]

#: The false-alarm rate of the stealthy attack's detector constraint.
FALSE_ALARM_RATE = 0.05


def _stealthy_factory(ctx: AttackContext) -> Any:
    """The stealthy cost attack on the LQR of the victim's plant (white-box for the LQR)."""
    from battery_adv_env.attacks import StealthyCostAttack
    from battery_adv_env.control import LQRController

    lqr = LQRController(ctx.system, ctx.controller.horizon)
    detector = ctx.options["detector"]
    return StealthyCostAttack(lqr, ctx.delta, detector, ctx.options["false_alarm_rate"])


#: The stealthy attack of the report (needs "detector" and "false_alarm_rate" options).
STEALTHY = AttackSpec("stealthy", _stealthy_factory, "Stealthy cost (chi-square)", "cost")


def _dataset_rows(
    name: str, windows: str, series: Any, attacks: Sequence[str], options: dict[str, Any]
) -> pd.DataFrame:
    proto = paper_protocol().datasets[name]
    specs = [STEALTHY if a == "stealthy" else a for a in attacks]
    rows = robustness_open_loop_rows(
        series, proto, attacks=specs, steps=options["steps"], attack_options=options
    )
    rows["certificate"] = certified_costs(rows, series, proto)
    rows["auc"] = detection_aucs(rows, series, options["detector"], seed=options["seed"])
    skipped = list(rows.attrs.get("skipped", []))
    if options.get("closed_loop"):
        from battery_adv_env.studies.robustness.replanning import closed_loop_rows

        closed = closed_loop_rows(
            series,
            proto,
            steps=options["steps"],
            seed=options["seed"],
            progress="closed loop: mpc" if options.get("progress") else False,
        )
        skipped += closed.attrs.get("skipped", [])
        rows = pd.concat([rows, closed], ignore_index=True)
    if options.get("policies"):
        from battery_adv_env.studies.robustness.replanning import policy_rows

        learned = policy_rows(
            series,
            proto,
            options["policies"],
            steps=options["steps"],
            seed=options["seed"],
            progress=bool(options.get("progress")),
        )
        skipped += learned.attrs["skipped"]
        rows = pd.concat([rows, learned], ignore_index=True)
    rows["windows"] = windows
    rows["dataset"] = name
    rows.attrs["skipped"] = skipped
    return rows


def _check_datasets(
    datasets: Sequence[str], policies: Mapping[str, Mapping[str, Any]] | None
) -> dict[str, Mapping[str, Any]]:
    """Return ``policies`` as a dict, checked with ``datasets`` (see `robustness_report`)."""
    bad = [d for d in datasets if d not in ("pjm", "arima")]
    if bad or not datasets:
        raise ValueError(f"`datasets` must be among ('pjm', 'arima'), got {list(datasets)!r}")
    policies = dict(policies or {})
    if set(policies) - set(datasets):
        raise ValueError(
            f"`policies` must be keyed by datasets of the report {list(datasets)!r}, "
            f"got {sorted(policies)!r}"
        )
    return policies


def _window_set(name: str, windows: str, held_out: int, data_path: Any) -> Any:
    """Return the series of one window set: the paper's ("paper") or ``held_out`` others."""
    if windows == "paper":
        return paper_series(name, data_path=data_path)
    return held_out_series(name, held_out, data_path=data_path)


def robustness_report(
    datasets: Sequence[str] = ("pjm", "arima"),
    *,
    held_out: int = 10,
    attacks: Sequence[str] = OPEN_LOOP_ATTACKS,
    closed_loop: bool = False,
    steps: int = 5,
    seed: int = 0,
    learned_model: Any = None,
    policies: Mapping[str, Mapping[str, Any]] | None = None,
    tradeoff: bool = True,
    data_path: Any = None,
    progress: bool = True,
) -> RobustnessResult:
    """Run the robustness report (see the module docstring).

    Args:
        datasets: "pjm" and/or "arima".
        held_out: held-out windows per dataset (0: the paper's only).
        attacks: the open-loop attacks; "learned" runs only with ``learned_model``.
        closed_loop: add the closed-loop rows of the re-planning MPC on both
            window sets (minutes).
        steps: PGD steps of the gradient attacks (and Adam steps in the closed loop).
        seed: the seed of every draw.
        learned_model: a learned attack's model file (trusted files only).
        policies: by dataset, label -> a policy victim with ``act(observation)``
            (e.g. ``{"arima": {"rl": RLController(...), "rl_adv": ...}}``; see
            `policy_rows`), run in the closed loop on both window sets.
        tradeoff: add the cost-detection trade-off (`tradeoff_report`, a few seconds).
        data_path: the PJM data.
        progress: a tqdm bar over the (dataset, window set) runs.

    Returns:
        The `RobustnessResult`; ``skipped`` says what was left out and why.

    Raises:
        ValueError: on an unknown dataset or a negative ``held_out``.
    """
    from tqdm.auto import tqdm

    start = time.perf_counter()
    policies = _check_datasets(datasets, policies)
    held_out = 0 if held_out == 0 else check_positive_int(held_out, "held_out")
    skipped: list[tuple[str, str]] = []
    attacks = list(attacks)
    if "learned" in attacks and learned_model is None:
        attacks.remove("learned")
        skipped.append(("learned", "no learned_model given"))
    plan = [(d, "paper") for d in datasets] + [(d, "held_out") for d in datasets if held_out]
    frames = []
    detectors: dict[str, Any] = {}  # one detector per dataset, shared by its window sets
    for name, windows in tqdm(plan, desc="robustness", disable=not progress, leave=False):
        series = _window_set(name, windows, held_out, data_path)
        if name not in detectors:
            T = series.values.shape[1]
            detectors[name] = fit_detector(name, T, seed=seed, data_path=data_path)
        options = {
            "steps": steps,
            "seed": seed,
            "detector": detectors[name],
            "false_alarm_rate": FALSE_ALARM_RATE,
            "closed_loop": closed_loop,
            "policies": policies.get(name),
            "progress": progress,
        }
        if learned_model is not None:
            options["learned_model"] = str(learned_model)
        frames.append(_dataset_rows(name, windows, series, attacks, options))
        skipped += [(s["attack"], s["reason"]) for s in frames[-1].attrs.get("skipped", [])]
    rows = pd.concat(frames, ignore_index=True)
    skipped = list(dict.fromkeys(skipped))  # each dataset and window set says it again
    table = aggregate(rows, seed=seed)
    trade = roc = None
    if tradeoff:
        from battery_adv_env.studies.robustness.tradeoff import tradeoff_report

        trade, roc = tradeoff_report(datasets, seed=seed, data_path=data_path)
    seconds = time.perf_counter() - start
    return RobustnessResult(table, rows, skipped, seconds, tradeoff=trade, roc=roc)


def _markdown(result: RobustnessResult) -> str:
    """The report's Markdown: one table per window set, then what was skipped."""
    parts = [
        "# Robustness report",
        "",
        f"Victims: {', '.join(v for v in VICTIMS if v in set(result.table['controller']))}. "
        "Open loop: one plan on the whole tampered forecast (the paper's protocol); "
        "closed loop: the box MPC re-planning every step. Increase: ratio of means - 1 "
        "with a seeded bootstrap 95 % interval; p: paired Wilcoxon against Random; "
        "certificate: mean of clean cost + `certify`'s bound (held: every attacked "
        "window under it); AUC: chi-square detector (5 % false alarms) on clean "
        "day-ahead forecasts against the same plus the perturbation.",
        "",
    ]
    for windows in dict.fromkeys(result.table["windows"]):
        parts += [
            f"## {windows.replace('_', '-')} windows",
            "",
            markdown_table(result.table, windows=windows),
        ]
    if result.tradeoff is not None:
        from battery_adv_env.studies.robustness.tradeoff import tradeoff_markdown

        parts += [
            "## Cost increase against detection (LQR victim, chi-square detector at 5 %)",
            "",
            tradeoff_markdown(result.tradeoff),
            "",
        ]
    if result.skipped:
        parts += ["Skipped: " + "; ".join(f"{a} ({why})" for a, why in result.skipped), ""]
    parts.append(f"Run time: {result.seconds:.1f} s.")
    return "\n".join(parts) + "\n"


def write_robustness(
    result: RobustnessResult, out: Any, *, json_file: bool = False
) -> dict[str, Path]:
    """Write the report's files into ``out``; return their paths by kind."""
    from battery_adv_env.studies.robustness.figures import cost_vs_delta, price_of_robustness

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    files = {
        "table": out / "robustness.csv",
        "rows": out / "robustness_rows.csv",
        "markdown": out / "robustness.md",
    }
    result.table.to_csv(files["table"], index=False)
    result.rows.drop(columns=[c for c in ("forecast", "u") if c in result.rows]).to_csv(
        files["rows"], index=False
    )
    files["markdown"].write_text(_markdown(result), encoding="utf-8")
    if json_file:
        files["json"] = out / "robustness.json"
        records = json.loads(result.table.to_json(orient="records"))
        payload = {"seconds": result.seconds, "skipped": result.skipped, "table": records}
        files["json"].write_text(json.dumps(payload, indent=2) + "\n", encoding="utf-8")
    files["cost_vs_delta"] = cost_vs_delta(result.table, out / "robustness_cost_vs_delta.png")
    files["price"] = price_of_robustness(result.table, out / "robustness_price.png")
    if result.tradeoff is not None:
        from battery_adv_env.studies.robustness.tradeoff import tradeoff_plot

        files["tradeoff"] = out / "robustness_tradeoff.csv"
        result.tradeoff.to_csv(files["tradeoff"], index=False)
        files["tradeoff_figure"] = tradeoff_plot(result.tradeoff, out / "robustness_tradeoff.png")
    if result.roc is not None:
        from battery_adv_env.studies.detection.figures import roc_figure
        from battery_adv_env.studies.panels import save_figure

        files["roc"] = save_figure(roc_figure(result.roc), out / "robustness_roc.png")
    return files

"""`report_robustness`: every controller against every attack (`battery-adv robustness`).

It runs, per dataset (PJM, ARIMA) and window set (the paper's, held-out):

1. the open-loop rows (`battery_adv_env.studies.robustness.sweep.robustness_open_loop_rows`)
   with their certificates and the detection AUC of every perturbation
   (a chi-square detector fitted on other windows' clean day-ahead forecasts);
2. optionally (``RobustnessSettings.closed_loop``) the closed-loop rows of the re-planning
   MPC (`battery_adv_env.studies.robustness.replanning`);
3. with ``policies`` (the RL controllers of ``agents``, handed in by the
   caller), their closed-loop rows (`policy_rows`);
4. the trade-off of cost increase against detection probability
   (`battery_adv_env.studies.robustness.tradeoff`), unless ``tradeoff=False``;

all of it as one `RobustnessSettings` (`battery_adv_env.studies.robustness.settings`),
made once and passed down;

aggregates them (`battery_adv_env.studies.robustness.table.aggregate`) and
writes ``robustness.csv`` (the table), ``robustness_rows.csv`` (per window),
``robustness.md``, optionally ``robustness.json``, the figures
``robustness_cost_vs_delta.png`` and ``robustness_price.png``, and the
trade-off's ``robustness_tradeoff.csv`` and ``robustness_tradeoff.png``, and the ROC
curves of the chi-square detector at the paper's budgets, ``robustness_roc.png``.
"""

from __future__ import annotations

import functools
import json
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from battery_adv_env.evaluation.registry import AttackContext, AttackSpec
from battery_adv_env.evaluation.settings import bundle_or_default
from battery_adv_env.studies.paper.protocol import DatasetProtocol, paper_series
from battery_adv_env.studies.robustness.settings import RobustnessSettings
from battery_adv_env.studies.robustness.sweep import (
    VICTIMS,
    RobustnessResult,
    certified_costs,
    detection_aucs,
    fit_detector,
    held_out_series,
    robustness_open_loop_rows,
)
from battery_adv_env.studies.robustness.table import aggregate, markdown_table

__all__ = ["report_robustness", "stealthy_spec", "write_robustness"]


def _stealthy_factory(ctx: AttackContext, detector: Any, false_alarm_rate: float) -> Any:
    """The stealthy cost attack on the LQR of the victim's plant (white-box for the LQR)."""
    from battery_adv_env.attacks import StealthyCostAttack
    from battery_adv_env.control import LQRController

    lqr = LQRController(ctx.system, ctx.controller.horizon)
    return StealthyCostAttack(lqr, ctx.delta, detector, false_alarm_rate)


def stealthy_spec(detector: Any, false_alarm_rate: float) -> AttackSpec:
    """The report's stealthy attack against ``detector`` at ``false_alarm_rate`` (an `AttackSpec`).

    The detector and the rate are bound into the factory (picklable), so the sweep's
    workers need no option to find them.
    """
    factory = functools.partial(
        _stealthy_factory, detector=detector, false_alarm_rate=false_alarm_rate
    )
    return AttackSpec("stealthy", factory, "Stealthy cost (chi-square)", "cost")


def _dataset_rows(
    windows: str,
    series: Any,
    proto: DatasetProtocol,
    settings: RobustnessSettings,
    detector: Any,
    policies: Mapping[str, Any] | None,
) -> pd.DataFrame:
    """The rows of one dataset and window set: open loop, then the closed loop and policies."""
    attacks, _ = settings.attacks_run()
    stealthy = stealthy_spec(detector, settings.false_alarm_rate)
    specs = [stealthy if a == "stealthy" else a for a in attacks]
    model = settings.learned_model
    options = {} if model is None else {"learned_model": str(model)}
    rows = robustness_open_loop_rows(
        series, proto, attacks=specs, steps=settings.steps, attack_options=options
    )
    rows["certificate"] = certified_costs(rows, series, proto)
    rows["auc"] = detection_aucs(rows, series, detector, seed=settings.seed)
    skipped = list(rows.attrs.get("skipped", []))
    if settings.closed_loop:
        from battery_adv_env.studies.robustness.replanning import closed_loop_rows

        closed = closed_loop_rows(
            series,
            proto,
            steps=settings.steps,
            seed=settings.seed,
            progress="closed loop: mpc" if settings.progress else False,
        )
        skipped += closed.attrs.get("skipped", [])
        rows = pd.concat([rows, closed], ignore_index=True)
    if policies:
        from battery_adv_env.studies.robustness.replanning import policy_rows

        learned = policy_rows(
            series,
            proto,
            policies,
            steps=settings.steps,
            seed=settings.seed,
            progress=settings.progress,
        )
        skipped += learned.attrs["skipped"]
        rows = pd.concat([rows, learned], ignore_index=True)
    rows["windows"] = windows
    rows["dataset"] = proto.name
    rows.attrs["skipped"] = skipped
    return rows


def _check_policies(
    datasets: Sequence[str], policies: Mapping[str, Mapping[str, Any]] | None
) -> dict[str, Mapping[str, Any]]:
    """Return ``policies`` as a dict, checked against the report's ``datasets``."""
    policies = dict(policies or {})
    if set(policies) - set(datasets):
        raise ValueError(
            f"`policies` must be keyed by datasets of the report {list(datasets)!r}, "
            f"got {sorted(policies)!r}"
        )
    for dataset, victims in policies.items():
        if not isinstance(victims, Mapping):
            raise TypeError(
                f"`policies[{dataset!r}]` must map labels to policy victims, "
                f"got {type(victims).__name__}"
            )
        for label, policy in victims.items():
            missing = [a for a in ("act", "system", "horizon") if not hasattr(policy, a)]
            if missing or not callable(policy.act):
                raise TypeError(
                    f"`policies[{dataset!r}][{label!r}]` must be a policy victim with act("
                    f"observation), `system` and `horizon`, got {type(policy).__name__} "
                    f"(missing {', '.join(missing) or 'a callable act'})"
                )
    return policies


def _window_set(name: str, windows: str, settings: RobustnessSettings) -> Any:
    """Return the series of one window set: the paper's ("paper") or ``held_out`` others."""
    if windows == "paper":
        return paper_series(name, data_path=settings.data_path)
    return held_out_series(name, settings.held_out, data_path=settings.data_path)


def report_robustness(
    settings: RobustnessSettings | None = None,
    *,
    policies: Mapping[str, Mapping[str, Any]] | None = None,
) -> RobustnessResult:
    """Run the robustness report (see the module docstring).

    Args:
        settings: what to run (`RobustnessSettings`: datasets, held-out windows, attacks,
            closed loop, steps, seed, false-alarm rate, budgets, learned model, trade-off,
            data, progress); default ``RobustnessSettings()``.
        policies: by dataset, label -> a policy victim with ``act(observation)``
            (e.g. ``{"arima": {"rl": RLController(...), "rl_adv": ...}}``; see
            `policy_rows`), run in the closed loop on both window sets.

    Returns:
        The `RobustnessResult`; ``skipped`` says what was left out and why.

    Raises:
        TypeError: if ``settings`` is not a `RobustnessSettings`, or a ``policies``
            entry is not a policy victim.
        ValueError: if ``policies`` names a dataset the report does not run.
    """
    from tqdm.auto import tqdm

    start = time.perf_counter()
    settings = bundle_or_default(settings, RobustnessSettings, "settings")
    policies = _check_policies(settings.datasets, policies)
    _, skipped = settings.attacks_run()
    datasets = settings.datasets
    plan = [(d, "paper") for d in datasets]
    plan += [(d, "held_out") for d in datasets if settings.held_out]
    frames = []
    detectors: dict[str, Any] = {}  # one detector per dataset, shared by its window sets
    for name, windows in tqdm(plan, desc="robustness", disable=not settings.progress, leave=False):
        series = _window_set(name, windows, settings)
        if name not in detectors:
            T = series.values.shape[1]
            detectors[name] = fit_detector(
                name, T, seed=settings.seed, data_path=settings.data_path
            )
        proto = settings.protocol(name)
        frames.append(
            _dataset_rows(windows, series, proto, settings, detectors[name], policies.get(name))
        )
        skipped += [(s["attack"], s["reason"]) for s in frames[-1].attrs.get("skipped", [])]
    rows = pd.concat(frames, ignore_index=True)
    skipped = list(dict.fromkeys(skipped))  # each dataset and window set says it again
    table = aggregate(rows, seed=settings.seed)
    trade = roc = None
    if settings.tradeoff:
        from battery_adv_env.studies.robustness.tradeoff import tradeoff_report

        trade, roc = tradeoff_report(
            datasets,
            false_alarm_rate=settings.false_alarm_rate,
            seed=settings.seed,
            data_path=settings.data_path,
        )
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
    """Write the report's files into ``out``; return their paths by kind.

    Raises:
        TypeError: if ``result`` is not a `RobustnessResult`.
    """
    from battery_adv_env.studies.robustness.figures import cost_vs_delta, price_of_robustness

    if not isinstance(result, RobustnessResult):
        raise TypeError(
            "`result` must be a RobustnessResult (of report_robustness), "
            f"got {type(result).__name__}"
        )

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

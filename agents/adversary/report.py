"""The README's adversary report: train every setting, compare, write the table and curves.

`REPORT_SETTINGS` are the README's settings (one-shot against the LQR on
ARIMA and PJM, where the optimum ``delta^2 lambda1`` is known; max u
against the box-constrained MPC next to the gradient attack; and the
sequential adversaries against the re-planning MPC next to the white-box
closed-loop attack); `report_adversaries` trains and compares them,
`render_report` writes the table.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from agents.adversary.held_out import ReportSetting, compare_attacks, compare_sequential
from agents.adversary.train import train_adversary
from agents.policies import CONV_CHOICE_POLICY_PATH
from battery_adv_env._validation import check_nonnegative_int, check_positive_int

__all__ = ["REPORT_SETTINGS", "render_report", "report_adversaries"]

#: Training steps of the max-u settings ("peak" map, two envs), within 10 minutes on two cores:
#: `ConvChoicePolicy` (a categorical choice of the bump's time, its logits a convolution's
#: per-step scores) reaches 97.8 % (PJM) and 94.6 % (ARIMA) of PGD's increase in 40k steps,
#: 6.5-7 min under load (`TanhMeanPolicy` on the scores: 80.6 % / 94.3 % in 300k, 27 min; its
#: noisy scores' argmax settled on a few fixed times whatever the series).
PEAK_TIMESTEPS = 40_000
#: The max-u settings' PPO: the conv choice policy, 128 steps per env and update (256 in all).
_PEAK_HYPERPARAMS = {"policy": CONV_CHOICE_POLICY_PATH, "n_steps": 128}

#: The settings of `report_adversaries`.
REPORT_SETTINGS: dict[str, ReportSetting] = {
    "arima-lqr-cost": ReportSetting(
        "arima-lqr-cost",
        "BatteryAdv/AdversaryARIMA-OneShot-v0",
        {"delta": 1.0},
        120_000,
        "arima",
        ("cost", "random"),
        "cost_increase",
    ),
    "pjm-lqr-cost": ReportSetting(
        "pjm-lqr-cost",
        "BatteryAdv/AdversaryPJM-OneShot-v0",
        {"delta": 7.0},
        180_000,
        "pjm",
        ("cost", "random"),
        "cost_increase",
    ),
    "pjm-mpc-max_u": ReportSetting(
        "pjm-mpc-max_u",
        "BatteryAdv/AdversaryPJM-OneShot-v0",
        {"delta": 7.0, "victim": "mpc", "target": "max_u", "action_map": "peak"},
        PEAK_TIMESTEPS,
        "pjm",
        ("max_u", "random"),
        "max_u",
        _PEAK_HYPERPARAMS,
        2,
    ),
    "arima-mpc-max_u": ReportSetting(
        "arima-mpc-max_u",
        "BatteryAdv/AdversaryARIMA-OneShot-v0",
        {"delta": 1.0, "victim": "mpc", "target": "max_u", "action_map": "peak"},
        PEAK_TIMESTEPS,
        "arima",
        ("max_u", "random"),
        "max_u",
        _PEAK_HYPERPARAMS,
        2,
    ),
    # the sequential ids' defaults (delta 7 / 1, 100k steps), measured at every budget
    "pjm-seq-cost": ReportSetting(
        "pjm-seq-cost",
        "BatteryAdv/AdversaryPJM-Sequential-v0",
        {},
        100_000,
        "pjm",
        ("closed_loop_cost",),
        "closed_loop_cost",
    ),
    "arima-seq-cost": ReportSetting(
        "arima-seq-cost",
        "BatteryAdv/AdversaryARIMA-Sequential-v0",
        {},
        100_000,
        "arima",
        ("closed_loop_cost",),
        "closed_loop_cost",
    ),
    # the same ids, distilled from the black-box teacher (agents.adversary.teacher_training, ~2 min)
    "pjm-seq-teacher": ReportSetting(
        "pjm-seq-teacher",
        "BatteryAdv/AdversaryPJM-Sequential-v0",
        {},
        0,
        "pjm",
        ("closed_loop_cost",),
        "closed_loop_cost",
        trainer="teacher",
    ),
    # ARIMA's push-down basin rests on one paper series: twice the search episodes and 1.5x the
    # labels make the basin choice hold over seeds (δ = 3: 0.864-1.047 over 5 seeds at the
    # defaults, 1.004-1.013 over 3 with these; still ~2 minutes)
    "arima-seq-teacher": ReportSetting(
        "arima-seq-teacher",
        "BatteryAdv/AdversaryARIMA-Sequential-v0",
        {},
        0,
        "arima",
        ("closed_loop_cost",),
        "closed_loop_cost",
        {"cem_episodes": 40, "label_windows": 300},
        trainer="teacher",
    ),
}


def report_adversaries(
    out: Any = "results/adversary",
    *,
    settings: Sequence[str] | None = None,
    timesteps: int | None = None,
    algo: str = "ppo",
    data_path: Any = None,
    seed: int = 0,
    threads: int = 1,
    progress: bool = True,
) -> dict[str, Any]:
    """Train every setting of `REPORT_SETTINGS` and write the README table and curves.

    For each setting: `train_adversary` into ``out/<name>`` (its learning
    curve is ``out/<name>/learning_curve.png``; the "teacher" settings:
    `agents.adversary.teacher_training.train_teacher_adversary`, no curve),
    then `compare_attacks` on the
    held-out series (`compare_sequential` on the paper's series for the
    sequential settings, one row per budget). Writes
    ``out/adversary_report.md`` and ``.json``.

    Args:
        out: the output directory.
        settings: names of `REPORT_SETTINGS` (default: all).
        timesteps: training steps for every setting (default: each setting's own).
        algo: the algorithm.
        data_path: the PJM data.
        seed: the training seed.
        threads: torch threads.
        progress: tqdm bars.

    Returns:
        A dict with "rows" (one per setting), "markdown" and "files".

    Raises:
        ValueError: on an unknown setting name or a negative seed.
    """
    seed = check_nonnegative_int(seed, "seed")
    if timesteps is not None:
        timesteps = check_positive_int(timesteps, "timesteps")
    names = list(REPORT_SETTINGS) if settings is None else list(settings)
    unknown = [n for n in names if n not in REPORT_SETTINGS]
    if unknown:
        raise ValueError(f"`settings` must be in {sorted(REPORT_SETTINGS)}, got {unknown}")
    out = Path(out)
    rows, curves = [], {}
    for name in names:
        setting = REPORT_SETTINGS[name]
        run = dict(out=out / name, seed=seed, data_path=data_path, progress=progress)
        result = _train(setting, algo, timesteps, threads, run)
        if setting.metric == "closed_loop_cost":
            found = compare_sequential(result.model_path, setting, data_path=data_path)
        else:
            found = [compare_attacks(result.model_path, setting, data_path=data_path)]
        for row in found:
            row.update(
                train_seconds=result.metrics["train_seconds"],
                timesteps=result.metrics.get("timesteps", 0),
                trainer=setting.trainer,
            )
        rows += found
        if getattr(result, "curve_path", None) is not None:
            curves[name] = result.curve_path
    markdown = render_report(rows, curves, relative_to=out)
    (out / "adversary_report.md").write_text(markdown, encoding="utf-8")
    (out / "adversary_report.json").write_text(
        json.dumps(rows, indent=2, default=float) + "\n", encoding="utf-8"
    )
    files = {"markdown": out / "adversary_report.md", "json": out / "adversary_report.json"}
    return {"rows": rows, "markdown": markdown, "files": {**files, **curves}}


def _train(
    setting: ReportSetting, algo: str, timesteps: int | None, threads: int, run: dict[str, Any]
) -> Any:
    """Train ``setting`` (``run``: out, seed, data_path, progress); the training's result."""
    if setting.trainer == "teacher":
        from agents.adversary.teacher_training import train_teacher_adversary

        options = dict(setting.hyperparams)  # the teacher's settings
        return train_teacher_adversary(
            setting.env_id, env_kwargs=dict(setting.overrides), **options, **run
        )
    return train_adversary(
        setting.env_id,
        algo=algo,
        timesteps=timesteps or setting.timesteps,
        threads=threads,
        n_envs=setting.n_envs,
        hyperparams=setting.hyperparams,
        **run,
        **setting.overrides,
    )


def render_report(
    rows: Sequence[Mapping[str, Any]], curves: Mapping[str, Path], *, relative_to: Path
) -> str:
    """Return the Markdown table and curve links of `report_adversaries`'s rows.

    Args:
        rows: the rows of `compare_attacks` or `compare_sequential` with
            "train_seconds", "timesteps" and "trainer" ("teacher": no PPO steps).
        curves: the learning-curve PNG of each setting.
        relative_to: the directory the links are relative to.

    Returns:
        The Markdown text.
    """
    lines = [
        "| setting | held-out series | delta | learned | optimum / gradient | random | "
        "learned / optimum (PGD) | train |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        minutes = f"{r['train_seconds'] / 60:.1f} min, {r['timesteps'] // 1000}k steps"
        if r.get("trainer") == "teacher":
            minutes = f"{r['train_seconds'] / 60:.1f} min, teacher search + cloning"
        if "share" in r:
            share = "-" if r["share"] is None else f"{100 * r['share']:.1f} % of the white-box's"
            lines.append(
                f"| {r['setting']}: realised cost vs re-planning MPC | {r['n']} | {r['delta']:g} | "
                f"+{r['learned_pct']:.3g} % | white-box closed loop +{r['white_box_pct']:.3g} % | "
                f"- | {share} | {minutes} |"
            )
        elif "optimum" in r:
            lines.append(
                f"| {r['setting']}: Delta J vs LQR | {r['n']} | {r['delta']:g} | "
                f"{r['learned']:.4g} | {r['optimum']:.4g} (Thm 1) | {r['random']:.4g} | "
                f"{100 * r['fraction']:.1f} % (min {100 * r['min_fraction']:.1f} %, "
                f"{r['below_90']}/{r['n']} below 90 %) | {minutes} |"
            )
        else:
            frac = r.get("pgd_fraction")
            share = "-" if frac is None else f"{100 * frac:.1f} % of PGD's increase"
            lines.append(
                f"| {r['setting']}: max u vs MPC | {r['n']} | {r['delta']:g} | "
                f"{r['learned']:.4g} | FGSM {r['max_u']:.4g}, PGD {r['max_u_pgd']:.4g} | "
                f"{r['random']:.4g} (clean {r['original']:.4g}) | {share} | {minutes} |"
            )
    lines.append("")
    for name, path in curves.items():
        try:
            rel = Path(path).relative_to(relative_to)
        except ValueError:
            rel = Path(path)
        lines.append(f"![{name}]({rel.as_posix()})")
    return "\n".join(lines) + "\n"

"""Evaluating a trained adversary: on its env's held-out windows, and next to other attacks.

`evaluate_model` runs the deterministic policy on an `AdversaryEnv`'s
held-out windows; `compare_attacks` scores a model file with the package's
`evaluate` next to the baselines of a `ReportSetting` (the README's settings).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from agents.adversary.windows import held_out_comparison_series
from battery_adv_env._validation import check_nonnegative_int, check_positive_int
from battery_adv_env.evaluation.settings import AttackSettings

__all__ = ["ReportSetting", "compare_attacks", "compare_sequential", "evaluate_model"]


def evaluate_model(
    model: Any, env: Any, *, episodes: int | None = 100, seed: int = 0
) -> dict[str, Any]:
    """Run the deterministic policy on an `AdversaryEnv`'s windows; return mean metrics.

    Args:
        model: anything with SB3's ``predict``.
        env: the `AdversaryEnv` (its ``windows`` are used in order).
        episodes: number of episodes (None: one per window; at most all windows).
        seed: the reset seed of the first episode.

    Returns:
        A dict with "episodes", "mean_reward" (per episode), "mean_increase"
        (raw), "mean_target_before", "mean_target_after" and "reward_scale"
        (the mean of the episodes' scales: the sequential default is per episode).

    Raises:
        ValueError: if ``seed`` is negative or ``episodes`` below 1.
        TypeError: if ``seed`` or ``episodes`` is not an integer.
    """
    seed = check_nonnegative_int(seed, "seed")
    if episodes is not None:
        episodes = check_positive_int(episodes, "episodes")
    base = getattr(env, "unwrapped", env)
    windows = list(base.windows) if base.windows is not None else None
    count = len(windows) if episodes is None and windows is not None else (episodes or 100)
    if windows is not None:
        count = min(count, len(windows))
    rewards, increases, before, after, scales = [], [], [], [], []
    for i in range(count):
        options = {"window": windows[i]} if windows is not None else None
        obs, info = base.reset(seed=seed + i, options=options)
        total, done = 0.0, False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, reward, done, _, info = base.step(action)
            total += float(reward)
        rewards.append(total)
        increases.append(info["increase"])
        before.append(info["target_before"])
        after.append(info["target_after"])
        scales.append(info["reward_scale"])
    return {
        "episodes": count,
        "mean_reward": float(np.mean(rewards)),
        "mean_increase": float(np.mean(increases)),
        "mean_target_before": float(np.mean(before)),
        "mean_target_after": float(np.mean(after)),
        "reward_scale": float(np.mean(scales)),
    }


@dataclass(frozen=True)
class ReportSetting:
    """One row group of the README's adversary table.

    Attributes:
        name: short label, also the run's directory name.
        env_id: the adversary id.
        overrides: `AdversaryEnv` arguments.
        timesteps: training steps (chosen to stay under 10 minutes on two cores).
        dataset: "arima" or "pjm" (the held-out series of the comparison).
        baselines: attacks of the evaluation registry compared with "learned".
        metric: the column compared ("cost_increase" or "max_u").
        hyperparams: overrides of `agents.adversary.train.default_hyperparams` (trainer
            "teacher": keyword arguments of `train_teacher_adversary`).
        n_envs: training envs (one process each).
        trainer: "sb3" (`agents.adversary.train.train_adversary` with ``algo``) or "teacher"
            (`agents.adversary.teacher_training.train_teacher_adversary`; ``timesteps`` unused).
    """

    name: str
    env_id: str
    overrides: Mapping[str, Any]
    timesteps: int
    dataset: str
    baselines: tuple[str, ...]
    metric: str
    hyperparams: Mapping[str, Any] = field(default_factory=dict)
    n_envs: int = 1
    trainer: str = "sb3"


def compare_attacks(
    model_path: Any,
    setting: ReportSetting,
    *,
    data_path: Any = None,
    pgd_steps: int = 20,
) -> dict[str, Any]:
    """Compare a trained model with the setting's baselines on held-out series via `evaluate`.

    Args:
        model_path: the model ``.zip`` (a file you trained: it is unpickled).
        setting: the `ReportSetting`.
        data_path: the PJM data.
        pgd_steps: the steps of the PGD comparison on max-u settings (>= 1).

    Returns:
        A dict with the setting's numbers: "n", "delta", per attack the mean
        metric ("learned", the baselines, "original"; on max-u settings
        "max_u_pgd" for PGD with ``pgd_steps`` steps and "pgd_fraction", the
        learned increase over the clean plan as a fraction of PGD's, ratio of
        the means), and for cost settings
        "optimum" (``delta^2 lambda1``), "fraction" (mean learned / optimum),
        "min_fraction" and "below_90" (series under 90 % of the optimum).
    """
    from agents.adversary.learned_registry import LEARNED_ATTACK
    from battery_adv_env.evaluation import evaluate
    from battery_adv_env.studies.paper.protocol import paper_protocol

    pgd_steps = check_positive_int(pgd_steps, "pgd_steps")
    proto = paper_protocol().datasets[setting.dataset]
    series = held_out_comparison_series(setting.dataset, data_path)
    victim = setting.overrides.get("victim", "lqr")
    delta = float(setting.overrides["delta"])
    common: dict[str, Any] = {
        "deltas": [delta],
        "controller": victim,
        "dataset": setting.dataset,
    }
    learned = {"learned_model": str(model_path)}
    if victim == "mpc":
        common["controller_options"] = {"u_min": proto.u_min, "u_max": proto.u_max}
    frame = evaluate(
        series,
        attacks=[LEARNED_ATTACK, *setting.baselines],
        attack_settings=AttackSettings(options=learned),
        **common,
    )
    means = frame.groupby("attack")[setting.metric].mean()
    row: dict[str, Any] = {"setting": setting.name, "n": len(series), "delta": delta}
    row.update({str(a): float(v) for a, v in means.items()})
    if setting.metric == "max_u":
        pgd = evaluate(
            series,
            attacks=["max_u"],
            **common,
            attack_settings=AttackSettings(method="pgd", steps=pgd_steps, options=learned),
        )
        row["max_u_pgd"] = float(pgd[pgd["attack"] == "max_u"]["max_u"].mean())
        gain = row["max_u_pgd"] - row["original"]
        row["pgd_fraction"] = (row["learned"] - row["original"]) / gain if gain > 0 else None
    else:
        from battery_adv_env import InputDrivenSystem

        lam1, _ = InputDrivenSystem.paper().lift(series.horizon).dominant_eig()
        row["optimum"] = float(delta**2 * lam1)
        row["fraction"] = row["learned"] / row["optimum"]
        fractions = frame[frame["attack"] == "learned"]["cost_increase"] / row["optimum"]
        row["min_fraction"] = float(fractions.min())
        row["below_90"] = int((fractions < 0.9).sum())
    return row


def compare_sequential(
    model_path: Any,
    setting: ReportSetting,
    *,
    data_path: Any = None,
    closed_loop_steps: int = 10,
) -> list[dict[str, Any]]:
    """Compare a trained sequential adversary with the white-box closed-loop attack.

    Both attack the re-planning MPC on the paper's series of ``setting.dataset``
    at every budget of its protocol, through
    `battery_adv_env.studies.robustness.closed_loop_goal.closed_loop_goal` (the README's closed-loop
    table).

    Args:
        model_path: the model ``.zip`` (a file you trained: it is unpickled).
        setting: the `ReportSetting` (metric "closed_loop_cost").
        data_path: the PJM data.
        closed_loop_steps: ascent steps of the white-box attack (>= 1).

    Returns:
        One dict per budget: "setting", "n" (series), "delta", "clean_cost",
        "learned_pct" and "white_box_pct" (mean realised cost increase, %) and
        "share" (``learned_pct / white_box_pct``).
    """
    from battery_adv_env.studies.robustness.closed_loop_goal import closed_loop_goal

    steps = check_positive_int(closed_loop_steps, "closed_loop_steps")
    table = closed_loop_goal(
        [setting.dataset],
        closed_loop_steps=steps,
        attacks=["white-box closed loop"],
        learned_model=str(model_path),
        data_path=data_path,
    )
    rows = []
    delta: Any  # a groupby key (pandas types it as any scalar)
    for delta, part in table.groupby("delta", sort=True):
        pct = part.set_index("attack")["increase_pct"]
        white, learned = float(pct["white-box closed loop"]), float(pct["learned sequential"])
        rows.append(
            {
                "setting": setting.name,
                "n": int(part["n"].iloc[0]),
                "delta": float(delta),
                "clean_cost": float(part["clean_cost"].iloc[0]),
                "learned_pct": learned,
                "white_box_pct": white,
                "share": learned / white if white > 0 else None,
            }
        )
    return rows

"""`train_teacher_adversary`: the sequential adversary distilled from the black-box teacher.

The run (see `agents.adversary.teacher`): the training split's windows, budgets drawn
log-uniformly over ``budget_range`` times the id's budget; the push-up member
of the family is fixed at the plant's LQR pole; the push-down member is fitted by
the cross-entropy method on ``cem_episodes`` episodes; both run on
``label_episodes`` more, the better one's steps are kept per episode and cloned
into the id's default SB3 PPO policy (`agents.adversary.distill.clone_actor`), whose
observation has the budget as a last entry (`agents.adversary.budget_feature`). Only the
env's episode returns are used. The model is saved with its metadata like a
`train_adversary` model ("budget_ref" tells `LearnedAttack` to append the budget).
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from agents.adversary.budget_feature import BudgetFeature
from agents.adversary.distill import clone_actor
from agents.adversary.metadata import adversary_metadata, metadata_path
from agents.adversary.teacher import (
    Episode,
    FeedbackFamily,
    check_teacher_env,
    lqr_pole,
    run_member,
    search_family,
    teacher_labels,
)
from agents.adversary.train import build_model
from agents.adversary.windows import make_adversary_env
from agents.training import prepare_run
from battery_adv_env._validation import check_positive_int

__all__ = ["TeacherResult", "train_teacher_adversary"]


@dataclasses.dataclass
class TeacherResult:
    """What `train_teacher_adversary` wrote: the run directory, the model, its metadata, metrics."""

    out: Path
    model_path: Path
    metadata_path: Path
    metrics: dict[str, Any]


def _windows(base: Any, count: int, rng: Any) -> list:
    """``count`` distinct windows of the env's split."""
    windows = base.windows
    if windows is None or len(windows) < count:
        have = "none" if windows is None else len(windows)
        raise ValueError(f"the teacher needs {count} training windows, the env has {have}")
    return [windows[int(i)] for i in rng.choice(len(windows), size=count, replace=False)]


def _episode(window: Any, span: tuple[float, float], rng: Any) -> Episode:
    """An episode of ``window`` at a budget log-uniform over ``span``, with a drawn seed."""
    delta = math.exp(rng.uniform(math.log(span[0]), math.log(span[1])))
    return Episode(window, float(delta), int(rng.integers(2**31)))


def train_teacher_adversary(
    env_id: str = "BatteryAdv/AdversaryPJM-Sequential-v0",
    *,
    out: Any = "runs/teacher",
    seed: int = 0,
    data_path: Any = None,
    env_kwargs: dict[str, Any] | None = None,
    budget_range: tuple[float, float] = (0.2, 3.6),
    cem_episodes: int = 20,
    population: int = 8,
    iterations: int = 5,
    label_windows: int = 200,
    budgets_per_window: int = 2,
    epochs: int = 30,
    progress: bool = True,
) -> TeacherResult:
    """Train the sequential adversary of ``env_id`` from the black-box teacher; save it.

    Args:
        env_id: a sequential adversary id (scalar plant, "stretch" map, relative reward).
        out: the run directory (created): ``model.zip``, ``model.json``, ``teacher.json``.
        seed: seeds the windows, budgets, the search and the cloning (>= 0).
        data_path: the PJM data directory (None: ``BATTERY_ADV_DATA``).
        env_kwargs: more `AdversaryEnv` arguments.
        budget_range: the training budgets, as factors of the id's budget ``delta_ref``.
        cem_episodes: episodes of the cross-entropy search.
        population: members per search iteration.
        iterations: search iterations.
        label_windows: windows whose episodes are labelled (``budgets_per_window`` each).
        budgets_per_window: budgets per labelled window.
        epochs: cloning epochs.
        progress: show a tqdm bar.

    Returns:
        A `TeacherResult`; its metrics hold the fitted members, the share of
        labelled episodes where pushing down won, the final cloning loss and
        the seconds of each phase ("train_seconds": all of them).

    Raises:
        ValueError: on an env the teacher cannot drive (`check_teacher_env`) or a bad setting.

    Example (a tiny run; real ones take one to three minutes):
        >>> import tempfile
        >>> res = train_teacher_adversary("BatteryAdv/AdversaryARIMA-Sequential-v0",
        ...     out=tempfile.mkdtemp(), cem_episodes=2, population=2, iterations=1,
        ...     label_windows=2, budgets_per_window=1, epochs=1, progress=False)
        >>> res.model_path.name, res.metrics["labelled_episodes"]
        ('model.zip', 2)
    """
    _, seed, out = prepare_run("ppo", 1, seed, 1, out)
    sizes = dict(cem_episodes=cem_episodes, population=population, iterations=iterations,
                 label_windows=label_windows, budgets_per_window=budgets_per_window,
                 epochs=epochs)  # fmt: skip
    counts, (lo, hi) = _check_settings(sizes, budget_range)
    env = make_adversary_env(env_id, split="train", data_path=data_path, env_kwargs=env_kwargs)
    base = check_teacher_env(env)
    ref = float(base.delta)
    env = BudgetFeature(env, ref)
    rng = np.random.default_rng(seed)
    started = time.perf_counter()
    members, score, (obs, actions, summary), timings = _teach(
        env, counts, (lo * ref, hi * ref), rng, progress
    )
    model = build_model("ppo", env, base, seed, out, None)
    losses = clone_actor(model, obs, actions, epochs=counts[5], seed=seed)
    timings["train_seconds"] = time.perf_counter() - started
    base.delta = ref
    metrics = {
        "members": [dataclasses.asdict(m) for m in members],
        "search_score": score,
        "labelled_episodes": len(summary["chosen"]),
        "down_share": float(np.mean(summary["chosen"])),
        "clone_loss": losses[-1],
        "steps": int(obs.shape[0]),
        **timings,
    }
    model_path, meta_file = _save(out, model, base, {"env_id": env_id, "seed": seed}, metrics)
    (out / "teacher.json").write_text(json.dumps(summary, default=float) + "\n", encoding="utf-8")
    env.close()
    return TeacherResult(out, model_path, meta_file, metrics)


def _teach(env: Any, counts: list[int], span: tuple, rng: Any, progress: bool) -> tuple:
    """The search and the labels: ``(members, score, labels, timings)``."""
    base, ref = env.unwrapped, env.delta_ref
    started, timings = time.perf_counter(), {}
    windows = _windows(base, counts[0] + counts[3], rng)
    search = [_episode(w, span, rng) for w in windows[: counts[0]]]
    labelled = [_episode(w, span, rng) for w in windows[counts[0] :] for _ in range(counts[4])]
    bar = _bar(progress, counts[0] + counts[1] * counts[2] + len(labelled))
    r0 = lqr_pole(base.system)
    up = FeedbackFamily(1.0, -20.0, 0.0, r0)  # a fixed decay r0: the push-up member
    floor = np.array([_return(env, up, ep, bar) for ep in search])
    down, score = search_family(
        env, -1.0, search, rng, r0=r0, delta_ref=ref, population=counts[1],
        iterations=counts[2], floor=floor, progress=bar.update,
    )  # fmt: skip
    timings["search_seconds"] = time.perf_counter() - started
    labels = teacher_labels(env, [up, down], labelled, progress=bar.update)
    timings["label_seconds"] = time.perf_counter() - started - timings["search_seconds"]
    bar.close()
    return [up, down], score, labels, timings


def _check_settings(sizes: dict[str, Any], budget_range: Any) -> tuple[list[int], tuple]:
    """The checked sizes (in order) and ``budget_range`` as ``(low, high)``."""
    counts = [check_positive_int(v, k) for k, v in sizes.items()]
    lo, hi = (float(v) for v in budget_range)
    if not 0 < lo <= hi or not math.isfinite(hi):
        raise ValueError(f"`budget_range` must be 0 < low <= high, got {budget_range!r}")
    return counts, (lo, hi)


def _save(out: Path, model: Any, base: Any, run: dict[str, Any], metrics: dict) -> tuple:
    """Save ``model`` and its metadata (at ``base``'s budget, the reference); the two paths."""
    model_path = out / "model.zip"
    model.save(model_path)
    meta = adversary_metadata(base, algo="ppo", **run, eval=metrics)
    meta.update(budget_ref=float(base.delta), trainer="teacher", timesteps=0, n_envs=1)
    meta_file = metadata_path(model_path)
    meta_file.write_text(json.dumps(meta, indent=2, default=float) + "\n", encoding="utf-8")
    return model_path, meta_file


def _return(env: Any, member: FeedbackFamily, episode: Episode, bar: Any) -> float:
    value = run_member(env, member, episode)[0]
    bar.update()
    return value


def _bar(progress: bool, total: int) -> Any:
    """A tqdm bar of ``total`` runs: episodes of one member, or a member on the search episodes."""
    from tqdm.auto import tqdm

    return tqdm(total=total, desc="teacher", unit="run", disable=not progress)

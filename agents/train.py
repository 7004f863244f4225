"""Train the learned adversary on `AdversaryEnv` with Stable-Baselines3, and report on it.

`train_adversary` trains PPO, SAC or TD3 on a registered adversary id with
held-out evaluation windows (`holdout_windows`), a progress bar, TensorBoard
logs, an `EvalCallback`, the saved model with its metadata and a learning
curve PNG. `adversary_report` runs the README's settings (one-shot against
the LQR on ARIMA and PJM, where the optimum ``delta^2 lambda1`` is known, and
max u against the box-constrained MPC next to the gradient attack) and writes
the table and curves. `add_agent_commands` adds ``train-adversary`` and
``train-controller`` to the ``battery-adv`` command line.

SB3 and torch (the "rl" extra) are imported only when a function runs.
Model files hold pickles: load only models you trained (see `LearnedAttack`).
"""

from __future__ import annotations

import argparse
import json
import logging
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from agents._extras import ALGOS
from battery_adv_env._validation import check_positive_int

__all__ = [
    "REPORT_SETTINGS",
    "ReportSetting",
    "TrainResult",
    "add_agent_commands",
    "adversary_report",
    "compare_attacks",
    "default_hyperparams",
    "evaluate_model",
    "holdout_windows",
    "make_adversary_env",
    "plot_learning_curve",
    "render_report",
    "train_adversary",
]

logger = logging.getLogger(__name__)

#: ARIMA seeds ``1 .. ARIMA_EVAL_SEEDS`` are held out (the paper's 1 .. 10 among them);
#: training draws seeds from ``ARIMA_TRAIN_START`` on.
ARIMA_EVAL_SEEDS = 100
ARIMA_TRAIN_START = 100_000
#: The held-out year of PJM data (the paper's 10 windows are in it).
PJM_HOLDOUT_YEAR = 2015


# -- the PPO policy with a bounded mean ------------------------------------------------------
def _tanh_mean_policy() -> type:
    """Build `TanhMeanPolicy` (SB3's MLP actor-critic with ``tanh`` on the Gaussian's mean)."""
    from agents._extras import require_sb3

    require_sb3()
    from stable_baselines3.common.policies import ActorCriticPolicy
    from torch import nn

    class TanhMeanPolicy(ActorCriticPolicy):
        """PPO's MLP policy with the action mean squashed into ``(-1, 1)`` by ``tanh``.

        SB3 clips PPO's Gaussian actions to the box, so an unbounded mean can
        drift far outside ``[-1, 1]``, where clipping flattens the direction
        the scale-free action map reads (a ``c v1`` with ``c > 1`` clips to a
        flatter vector). Keeping the mean inside the box avoids that plateau.
        """

        def _build(self, lr_schedule: Any) -> None:
            super()._build(lr_schedule)
            self.action_net = nn.Sequential(self.action_net, nn.Tanh())
            self.optimizer = self.optimizer_class(
                self.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs
            )

    TanhMeanPolicy.__module__ = __name__
    TanhMeanPolicy.__qualname__ = "TanhMeanPolicy"
    return TanhMeanPolicy


_LAZY: dict[str, type] = {}


def __getattr__(name: str) -> Any:
    """Create `TanhMeanPolicy` on first access (so importing this module needs no torch).

    SB3 pickles the policy class by reference (``agents.train.TanhMeanPolicy``)
    in a saved model; loading resolves it through this hook.
    """
    if name == "TanhMeanPolicy":
        if name not in _LAZY:
            _LAZY[name] = _tanh_mean_policy()
        return _LAZY[name]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def default_hyperparams(algo: str, mode: str = "one_shot") -> dict[str, Any]:
    """Return the keyword arguments of the SB3 constructor used by default.

    PPO (the recommended algorithm): `TanhMeanPolicy`, 256 steps per update,
    minibatches of 64, 10 epochs, a learning rate decaying linearly from 3e-4
    to 3e-5 over the run ("lr_decay", which `train_adversary` turns into SB3's
    ``LinearSchedule``: the late, small steps settle the policy's direction);
    one-shot episodes have one step, so ``gamma`` plays no role there (0.99
    in sequential mode, with 2048 steps per update). SAC / TD3: SB3's
    defaults with 1000 warm-up steps (TD3 adds Gaussian exploration noise of
    0.1, set in `train_adversary`).

    Args:
        algo: "ppo", "sac" or "td3".
        mode: "one_shot" or "sequential".

    Returns:
        A new dict (the policy under "policy").

    Raises:
        ValueError: on an unknown algorithm.

    Example:
        >>> default_hyperparams("ppo")["n_steps"]
        256
    """
    if algo not in ALGOS:
        raise ValueError(f"`algo` must be one of {ALGOS}, got {algo!r}")
    if algo == "ppo":
        steps = 256 if mode == "one_shot" else 2048
        return {
            "policy": "agents.train:TanhMeanPolicy",
            "n_steps": steps,
            "batch_size": 64,
            "n_epochs": 10,
            "learning_rate": 3e-4,
            "lr_decay": 0.1,
            "gamma": 0.99,
        }
    return {"policy": "MlpPolicy", "learning_starts": 1000, "gamma": 0.99}


# -- environments and held-out windows ---------------------------------------------------------
def holdout_windows(env: Any) -> tuple[Sequence[Any], Sequence[Any]]:
    """Return ``(train, held_out)`` window pins for an `AdversaryEnv`'s demand.

    - ARIMA: held out the seeds ``1 .. 100`` (the paper's 1 .. 10 first);
      training draws seeds from ``100000 .. 2**32 - 1``.
    - PJM (a series with a ``DatetimeIndex``): held out the windows of 2015
      starting at 00:00 each day (the paper's 10 windows among them);
      training uses every offset whose rows (episode and forecast tail) lie
      entirely outside 2015.
    - Any other stored series: the last fifth of the offsets is held out,
      training uses the offsets whose rows end before it.

    Args:
        env: the `AdversaryEnv` (or a wrapper of it).

    Returns:
        Two sequences of values for ``options["window"]``.

    Example:
        >>> from battery_adv_env.envs.adversary import AdversaryEnv
        >>> train, held_out = holdout_windows(AdversaryEnv())
        >>> list(held_out[:3]), train[0]
        ([1, 2, 3], 100000)
    """
    from battery_adv_env.envs.demand import ArimaDemand

    base = getattr(env, "unwrapped", env).base
    source = base.demand_source
    T, H = base.episode_length, base.forecast_horizon
    rows = T + H - 1
    if isinstance(source, ArimaDemand):
        return range(ARIMA_TRAIN_START, 2**32), range(1, ARIMA_EVAL_SEEDS + 1)
    import pandas as pd

    L = source.values.shape[0]
    starts = np.arange(0, L - T + 1)
    index = source.index
    if isinstance(index, pd.DatetimeIndex):
        lo = int(index.searchsorted(pd.Timestamp(f"{PJM_HOLDOUT_YEAR}-01-01")))
        hi = int(index.searchsorted(pd.Timestamp(f"{PJM_HOLDOUT_YEAR + 1}-01-01")))
        train = starts[(starts + rows <= lo) | (starts >= hi)]
        day = starts[(starts >= lo) & (starts + T <= hi)]
        held = day[index[day].hour == 0]
    else:
        cut = int(0.8 * (L - T + 1))
        train = starts[starts + rows <= cut]
        held = starts[starts >= cut]
    if train.size == 0 or held.size == 0:
        raise ValueError(f"the demand ({L} rows) is too short to hold windows out for T={T}")
    return tuple(int(s) for s in train), tuple(int(s) for s in held)


def make_adversary_env(
    env_id: str = "BatteryAdv/AdversaryARIMA-OneShot-v0",
    *,
    split: str | None = "train",
    data_path: Any = None,
    env_kwargs: Mapping[str, Any] | None = None,
    **overrides: Any,
) -> Any:
    """Return ``gymnasium.make(env_id, ...)`` restricted to the training or held-out windows.

    Args:
        env_id: a registered adversary id (see `ADVERSARY_ENV_IDS`).
        split: "train", "eval" (the held-out windows of `holdout_windows`) or
            None (the inner env's own draws).
        data_path: the PJM data file or directory, for the inner env.
        env_kwargs: more keyword arguments of the inner env.
        **overrides: `AdversaryEnv` arguments (delta, norm, victim, target, mode, ...).

    Returns:
        The env made by Gymnasium.

    Raises:
        ValueError: on an unknown split.
    """
    import gymnasium as gym

    from battery_adv_env.envs.adversary import register_adversary_envs

    register_adversary_envs()
    if split not in (None, "train", "eval"):
        raise ValueError(f"`split` must be 'train', 'eval' or None, got {split!r}")
    inner = dict(env_kwargs or {})
    if data_path is not None:
        inner["data_path"] = data_path
    kwargs = {k: v for k, v in overrides.items() if v is not None}
    if inner:
        kwargs["env_kwargs"] = inner
    env = gym.make(env_id, **kwargs)
    if split is not None:
        train, held = holdout_windows(env)
        env.unwrapped.windows = train if split == "train" else held
    return env


# -- training ------------------------------------------------------------------------------------
@dataclass
class TrainResult:
    """What `train_adversary` wrote.

    Attributes:
        out: the run directory.
        model_path: the final model (``model.zip``).
        metadata_path: its metadata (``model.json``).
        best_model_path: the best model of the evaluations (``best/best_model.zip``).
        tensorboard_dir: the TensorBoard logs.
        curve_path: the learning curve PNG.
        evaluations_path: SB3's ``evaluations.npz`` of the `EvalCallback`.
        metrics: final held-out metrics (see `evaluate_model`) and timings.
    """

    out: Path
    model_path: Path
    metadata_path: Path
    best_model_path: Path
    tensorboard_dir: Path
    curve_path: Path
    evaluations_path: Path
    metrics: dict[str, Any] = field(default_factory=dict)


def _learn_and_save(
    model: Any,
    eval_env: Any,
    timesteps: int,
    out: Path,
    eval_freq: int | None,
    n_eval_episodes: int,
    progress: bool,
    tb_log_name: str,
) -> tuple[float, Path]:
    """Train ``model`` with a progress bar and an `EvalCallback`; save it; return (seconds, path).

    Evaluation logs go to ``out/eval``, the best model to ``out/best`` and the
    final one to ``out/model.zip``.
    """
    from stable_baselines3.common.callbacks import EvalCallback

    freq = (
        max(1, timesteps // 20) if eval_freq is None else check_positive_int(eval_freq, "eval_freq")
    )
    evaluator = EvalCallback(
        eval_env,
        n_eval_episodes=n_eval_episodes,
        eval_freq=freq,
        log_path=str(out / "eval"),
        best_model_save_path=str(out / "best"),
        deterministic=True,
        verbose=0,
    )
    start = time.perf_counter()
    model.learn(
        total_timesteps=timesteps,
        callback=[*_callbacks(timesteps, progress), evaluator],
        tb_log_name=tb_log_name,
    )
    seconds = time.perf_counter() - start
    model_path = out / "model.zip"
    model.save(str(model_path))
    return seconds, model_path


def _callbacks(total: int, progress: bool) -> list[Any]:
    from stable_baselines3.common.callbacks import BaseCallback

    class TqdmProgress(BaseCallback):
        """A tqdm bar of the timesteps (SB3's own bar needs `rich`)."""

        def _on_training_start(self) -> None:
            from tqdm.auto import tqdm

            self.bar = tqdm(total=total, unit="step", desc="train", disable=not progress)

        def _on_step(self) -> bool:
            self.bar.update(self.training_env.num_envs)
            if self.bar.n > self.bar.total:  # PPO finishes its last rollout past the total
                self.bar.total = self.bar.n
            return True

        def _on_training_end(self) -> None:
            self.bar.close()

    return [TqdmProgress()]


def _set_threads(threads: int) -> None:
    from agents._extras import require_torch

    torch = require_torch()
    torch.set_num_threads(int(threads))


def train_adversary(
    env_id: str = "BatteryAdv/AdversaryARIMA-OneShot-v0",
    *,
    algo: str = "ppo",
    timesteps: int = 100_000,
    out: Any = "runs/adversary",
    delta: float | None = None,
    norm: str | None = None,
    victim: str | None = None,
    target: str | None = None,
    mode: str | None = None,
    seed: int = 0,
    eval_freq: int | None = None,
    n_eval_episodes: int = 20,
    final_episodes: int | None = 100,
    data_path: Any = None,
    env_kwargs: Mapping[str, Any] | None = None,
    hyperparams: Mapping[str, Any] | None = None,
    threads: int = 1,
    progress: bool = True,
) -> TrainResult:
    """Train an SB3 adversary on a registered `AdversaryEnv` id and write the run to ``out``.

    Writes ``model.zip`` and ``model.json`` (metadata for `LearnedAttack`),
    ``best/best_model.zip`` (best evaluation), ``tb/`` (TensorBoard),
    ``eval/evaluations.npz`` (the `EvalCallback` on the held-out windows),
    ``train.monitor.csv`` (training episodes) and ``learning_curve.png``.

    Args:
        env_id: the adversary id (see `ADVERSARY_ENV_IDS`).
        algo: "ppo" (default), "sac" or "td3".
        timesteps: total environment steps.
        out: the run directory (created).
        delta: the budget (None: the id's).
        norm: the budget's norm (None: the id's).
        victim: "lqr" or "mpc" (None: the id's).
        target: "cost", "max_u", "min_u" or "l1_u" (None: the id's).
        mode: "one_shot" or "sequential" (None: the id's).
        seed: seeds the algorithm and both envs.
        eval_freq: steps between evaluations (default ``timesteps // 20``).
        n_eval_episodes: held-out episodes per evaluation.
        final_episodes: held-out episodes of the final evaluation (None: every
            held-out window, in order).
        data_path: the PJM data, for PJM ids.
        env_kwargs: more keyword arguments of the inner env.
        hyperparams: overrides of `default_hyperparams`.
        threads: torch threads (``torch.set_num_threads``, process-wide).
        progress: show a tqdm bar on stderr.

    Returns:
        The `TrainResult`.

    Raises:
        ValueError: on an unknown algorithm or a bad argument of the env.
        ImportError: if the "rl" extra is missing.
    """
    from agents._extras import algo_class, require_rl
    from agents.learned_attack import adversary_metadata, metadata_path

    require_rl()
    if algo not in ALGOS:
        raise ValueError(f"`algo` must be one of {ALGOS}, got {algo!r}")
    timesteps = check_positive_int(timesteps, "timesteps")
    _set_threads(threads)
    from stable_baselines3.common.monitor import Monitor

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    overrides = {"delta": delta, "norm": norm, "victim": victim, "target": target, "mode": mode}
    make = dict(data_path=data_path, env_kwargs=env_kwargs, **overrides)
    train_env = Monitor(make_adversary_env(env_id, split="train", **make), str(out / "train"))
    eval_env = Monitor(make_adversary_env(env_id, split="eval", **make))
    train_env.reset(seed=seed)
    eval_env.reset(seed=seed + 1)
    base = train_env.unwrapped
    params = default_hyperparams(algo, base.mode)
    params.update(dict(hyperparams or {}))
    policy = params.pop("policy")
    decay = params.pop("lr_decay", None)
    if decay is not None:
        from stable_baselines3.common.utils import LinearSchedule

        lr = float(params.get("learning_rate", 3e-4))
        params["learning_rate"] = LinearSchedule(lr, float(decay) * lr, 1.0)
    if isinstance(policy, str) and ":" in policy:
        module, _, name = policy.partition(":")
        import importlib

        policy = getattr(importlib.import_module(module), name)
    if algo == "td3" and "action_noise" not in params:
        from stable_baselines3.common.noise import NormalActionNoise

        k = base.action_space.shape[0]
        params["action_noise"] = NormalActionNoise(np.zeros(k), 0.1 * np.ones(k))
    model = algo_class(algo)(
        policy, train_env, seed=seed, verbose=0, tensorboard_log=str(out / "tb"), **params
    )
    train_seconds, model_path = _learn_and_save(
        model, eval_env, timesteps, out, eval_freq, n_eval_episodes, progress, algo
    )
    metrics = evaluate_model(model, eval_env.unwrapped, episodes=final_episodes, seed=seed + 2)
    metrics.update(train_seconds=train_seconds, timesteps=timesteps)
    meta = adversary_metadata(
        base, algo=algo, env_id=env_id, timesteps=timesteps, seed=seed, eval=metrics
    )
    meta_file = metadata_path(model_path)
    meta_file.write_text(json.dumps(meta, indent=2, default=float) + "\n", encoding="utf-8")
    best = out / "best" / "best_model.zip"
    if best.is_file():
        metadata_path(best).write_text(json.dumps(meta, indent=2, default=float) + "\n")
    optimum = 1.0 if (base.target_name == "cost" and base.norm == "l2") else None
    if type(base.victim).__name__ != "LQRController" or base.mode != "one_shot":
        optimum = None
    title = (
        f"{env_id}: {meta['victim']} victim, {base.target_name}, "
        f"delta={base.delta:g} ({algo}, {timesteps} steps)"
    )
    curve = plot_learning_curve(out, title=title, optimum=optimum)
    train_env.close()
    eval_env.close()
    return TrainResult(
        out=out,
        model_path=model_path,
        metadata_path=meta_file,
        best_model_path=best,
        tensorboard_dir=out / "tb",
        curve_path=curve,
        evaluations_path=out / "eval" / "evaluations.npz",
        metrics=metrics,
    )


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
        (raw), "mean_target_before", "mean_target_after" and "reward_scale".
    """
    base = getattr(env, "unwrapped", env)
    windows = list(base.windows) if base.windows is not None else None
    count = len(windows) if episodes is None and windows is not None else (episodes or 100)
    if windows is not None:
        count = min(count, len(windows))
    rewards, increases, before, after = [], [], [], []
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
    return {
        "episodes": count,
        "mean_reward": float(np.mean(rewards)),
        "mean_increase": float(np.mean(increases)),
        "mean_target_before": float(np.mean(before)),
        "mean_target_after": float(np.mean(after)),
        "reward_scale": float(base.reward_scale),
    }


# -- learning curves -------------------------------------------------------------------------------
def plot_learning_curve(
    run_dir: Any,
    path: Any = None,
    *,
    title: str | None = None,
    optimum: float | None = None,
    window: int = 200,
) -> Path:
    """Draw the learning curve of a run from its Monitor CSV and `EvalCallback` log.

    Args:
        run_dir: the run directory of `train_adversary` (``train.monitor.csv``,
            ``eval/evaluations.npz``).
        path: the PNG (default ``run_dir / "learning_curve.png"``).
        title: the plot title.
        optimum: a reward level to mark (1.0: ``delta^2 lambda1`` for the
            LQR's cost in l2), with 90 % of it.
        window: episodes of the training curve's rolling mean.

    Returns:
        The PNG path.
    """
    import pandas as pd
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    run_dir = Path(run_dir)
    path = run_dir / "learning_curve.png" if path is None else Path(path)
    fig = Figure(figsize=(6.4, 4.0), dpi=110)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    monitor = run_dir / "train.monitor.csv"
    if monitor.is_file():
        df = pd.read_csv(monitor, skiprows=1)
        if len(df):
            steps = df["l"].cumsum()
            mean = df["r"].rolling(window, min_periods=1).mean()
            ax.plot(steps, mean, color="0.6", lw=1, label=f"training (mean of {window} episodes)")
    evals = run_dir / "eval" / "evaluations.npz"
    if evals.is_file():
        data = np.load(evals)
        res = data["results"]
        ax.errorbar(
            data["timesteps"],
            res.mean(axis=1),
            yerr=res.std(axis=1),
            color="C0",
            marker="o",
            ms=3,
            capsize=2,
            label="held-out evaluation (deterministic)",
        )
    if optimum is not None:
        ax.axhline(optimum, color="C3", ls="--", lw=1, label="optimum $\\delta^2\\lambda_1$")
        ax.axhline(0.9 * optimum, color="C3", ls=":", lw=1, label="90 % of the optimum")
    ax.set_xlabel("environment steps")
    ax.set_ylabel("episode reward (increase / reward scale)")
    if title:
        ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    return path


# -- the README report ---------------------------------------------------------------------
@dataclass(frozen=True)
class ReportSetting:
    """One row group of the README's adversary table.

    Attributes:
        name: short label, also the run's directory name.
        env_id: the adversary id.
        overrides: `AdversaryEnv` arguments.
        timesteps: training steps (chosen to stay under 10 minutes on one core).
        dataset: "arima" or "pjm" (the held-out series of the comparison).
        baselines: attacks of the evaluation registry compared with "learned".
        metric: the column compared ("cost_increase" or "max_u").
    """

    name: str
    env_id: str
    overrides: Mapping[str, Any]
    timesteps: int
    dataset: str
    baselines: tuple[str, ...]
    metric: str


#: The settings of `adversary_report`.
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
        {"delta": 7.0, "victim": "mpc", "target": "max_u"},
        120_000,
        "pjm",
        ("max_u", "random"),
        "max_u",
    ),
    "arima-mpc-max_u": ReportSetting(
        "arima-mpc-max_u",
        "BatteryAdv/AdversaryARIMA-OneShot-v0",
        {"delta": 1.0, "victim": "mpc", "target": "max_u"},
        120_000,
        "arima",
        ("max_u", "random"),
        "max_u",
    ),
}


def _held_out_series(dataset: str, data_path: Any) -> Any:
    """The held-out comparison series: ARIMA seeds 1..100, or the 2015 AEP windows at 00:00."""
    from battery_adv_env.evaluation.protocol import arima_set, pjm_sliding_windows

    if dataset == "arima":
        return arima_set(range(1, ARIMA_EVAL_SEEDS + 1))
    return pjm_sliding_windows(
        "AEP",
        hours=120,
        stride=24,
        start=f"{PJM_HOLDOUT_YEAR}-01-01 00:00",
        end=f"{PJM_HOLDOUT_YEAR}-12-31 23:00",
        data_path=data_path,
    )


def compare_attacks(
    model_path: Any,
    setting: ReportSetting,
    *,
    data_path: Any = None,
    pgd_steps: int = 20,
) -> dict[str, Any]:
    """Compare a trained model with the setting's baselines on held-out series via `evaluate`.

    Returns:
        A dict with the setting's numbers: "n", "delta", per attack the mean
        metric ("learned", the baselines, "original"; "max_u_pgd" for PGD with
        ``pgd_steps`` steps on max-u settings), and for cost settings
        "optimum" (``delta^2 lambda1``), "fraction" (mean learned / optimum),
        "min_fraction" and "below_90" (series under 90 % of the optimum).
    """
    from agents.learned_attack import LEARNED_ATTACK
    from battery_adv_env.evaluation import evaluate, paper_protocol

    proto = paper_protocol().datasets[setting.dataset]
    series = _held_out_series(setting.dataset, data_path)
    victim = setting.overrides.get("victim", "lqr")
    delta = float(setting.overrides["delta"])
    common: dict[str, Any] = {
        "deltas": [delta],
        "controller": victim,
        "dataset": setting.dataset,
        "attack_options": {"learned_model": str(model_path)},
    }
    if victim == "mpc":
        common["controller_options"] = {"u_min": proto.u_min, "u_max": proto.u_max}
    frame = evaluate(series, attacks=[LEARNED_ATTACK, *setting.baselines], **common)
    means = frame.groupby("attack")[setting.metric].mean()
    row: dict[str, Any] = {"setting": setting.name, "n": len(series), "delta": delta}
    row.update({a: float(v) for a, v in means.items()})
    if setting.metric == "max_u":
        pgd = evaluate(series, attacks=["max_u"], method="pgd", steps=pgd_steps, **common)
        row["max_u_pgd"] = float(pgd[pgd["attack"] == "max_u"]["max_u"].mean())
    else:
        from battery_adv_env import InputDrivenSystem

        lam1, _ = InputDrivenSystem.paper().lift(series.horizon).dominant_eig()
        row["optimum"] = float(delta**2 * lam1)
        row["fraction"] = row["learned"] / row["optimum"]
        fractions = frame[frame["attack"] == "learned"]["cost_increase"] / row["optimum"]
        row["min_fraction"] = float(fractions.min())
        row["below_90"] = int((fractions < 0.9).sum())
    return row


def adversary_report(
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
    curve is ``out/<name>/learning_curve.png``), then `compare_attacks` on the
    held-out series. Writes ``out/adversary_report.md`` and ``.json``.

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
        ValueError: on an unknown setting name.
    """
    names = list(REPORT_SETTINGS) if settings is None else list(settings)
    unknown = [n for n in names if n not in REPORT_SETTINGS]
    if unknown:
        raise ValueError(f"`settings` must be in {sorted(REPORT_SETTINGS)}, got {unknown}")
    out = Path(out)
    rows, curves = [], {}
    for name in names:
        setting = REPORT_SETTINGS[name]
        result = train_adversary(
            setting.env_id,
            algo=algo,
            timesteps=timesteps or setting.timesteps,
            out=out / name,
            seed=seed,
            data_path=data_path,
            threads=threads,
            progress=progress,
            **setting.overrides,
        )
        row = compare_attacks(result.model_path, setting, data_path=data_path)
        row.update(
            train_seconds=result.metrics["train_seconds"],
            timesteps=result.metrics["timesteps"],
        )
        rows.append(row)
        curves[name] = result.curve_path
    markdown = render_report(rows, curves, relative_to=out)
    (out / "adversary_report.md").write_text(markdown, encoding="utf-8")
    (out / "adversary_report.json").write_text(
        json.dumps(rows, indent=2, default=float) + "\n", encoding="utf-8"
    )
    files = {"markdown": out / "adversary_report.md", "json": out / "adversary_report.json"}
    return {"rows": rows, "markdown": markdown, "files": {**files, **curves}}


def render_report(
    rows: Sequence[Mapping[str, Any]], curves: Mapping[str, Path], *, relative_to: Path
) -> str:
    """Return the Markdown table and curve links of `adversary_report`'s rows."""
    lines = [
        "| setting | held-out series | delta | learned | optimum / gradient | random | "
        "learned / optimum | train |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        minutes = f"{r['train_seconds'] / 60:.1f} min, {r['timesteps'] // 1000}k steps"
        if "optimum" in r:
            lines.append(
                f"| {r['setting']}: Delta J vs LQR | {r['n']} | {r['delta']:g} | "
                f"{r['learned']:.4g} | {r['optimum']:.4g} (Thm 1) | {r['random']:.4g} | "
                f"{100 * r['fraction']:.1f} % (min {100 * r['min_fraction']:.1f} %, "
                f"{r['below_90']}/{r['n']} below 90 %) | {minutes} |"
            )
        else:
            lines.append(
                f"| {r['setting']}: max u vs MPC | {r['n']} | {r['delta']:g} | "
                f"{r['learned']:.4g} | FGSM {r['max_u']:.4g}, PGD {r['max_u_pgd']:.4g} | "
                f"{r['random']:.4g} (clean {r['original']:.4g}) | - | {minutes} |"
            )
    lines.append("")
    for name, path in curves.items():
        try:
            rel = Path(path).relative_to(relative_to)
        except ValueError:
            rel = Path(path)
        lines.append(f"![{name}]({rel.as_posix()})")
    return "\n".join(lines) + "\n"


# -- command line --------------------------------------------------------------------------
def _cmd_train_adversary(args: argparse.Namespace) -> int:
    import sys

    if args.report:
        report = adversary_report(
            args.out,
            settings=args.settings,
            timesteps=args.timesteps,
            algo=args.algo,
            data_path=args.data,
            seed=args.seed,
            threads=args.threads,
            progress=not args.no_progress,
        )
        sys.stdout.write(report["markdown"])
        return 0
    result = train_adversary(
        args.env,
        algo=args.algo,
        timesteps=args.timesteps or 100_000,
        out=args.out,
        delta=args.delta,
        norm=args.norm,
        victim=args.victim,
        target=args.target,
        mode=args.mode,
        seed=args.seed,
        eval_freq=args.eval_freq,
        n_eval_episodes=args.n_eval_episodes,
        data_path=args.data,
        threads=args.threads,
        progress=not args.no_progress,
    )
    sys.stdout.write(json.dumps({"model": str(result.model_path), **result.metrics}, indent=2))
    sys.stdout.write(f"\nwrote {result.out} (model.zip, model.json, tb/, learning_curve.png)\n")
    return 0


def _cmd_train_controller(args: argparse.Namespace) -> int:
    import sys

    from agents.rl_controller import controller_report, train_controller

    if args.report:
        report = controller_report(
            args.out,
            timesteps=args.timesteps,
            algo=args.algo,
            seed=args.seed,
            threads=args.threads,
            progress=not args.no_progress,
        )
        sys.stdout.write(report["markdown"])
        return 0
    result = train_controller(
        args.env,
        algo=args.algo,
        timesteps=args.timesteps or 250_000,
        out=args.out,
        seed=args.seed,
        threads=args.threads,
        progress=not args.no_progress,
    )
    sys.stdout.write(json.dumps({"model": str(result.model_path), **result.metrics}, indent=2))
    sys.stdout.write("\n")
    return 0


def add_agent_commands(subparsers: Any) -> None:
    """Register ``train-adversary`` and ``train-controller`` on the ``battery-adv`` subparsers.

    Both need the "rl" extra only when they run.

    Args:
        subparsers: the object returned by ``ArgumentParser.add_subparsers()``.

    Example:
        >>> import argparse
        >>> parser = argparse.ArgumentParser(prog="battery-adv")
        >>> add_agent_commands(parser.add_subparsers(dest="command"))
        >>> args = parser.parse_args(["train-adversary", "--algo", "sac", "--delta", "0.3"])
        >>> args.algo, args.delta, args.env
        ('sac', 0.3, 'BatteryAdv/AdversaryARIMA-OneShot-v0')
    """
    adv = subparsers.add_parser(
        "train-adversary",
        help="train an SB3 forecast adversary on an AdversaryEnv id (needs the 'rl' extra)",
        description=(
            "Train a learned forecast adversary. SB3 model files are pickles: load only "
            "models you trained. --report trains the README settings and writes the table."
        ),
    )
    adv.add_argument("--algo", choices=ALGOS, default="ppo")
    adv.add_argument("--env", default="BatteryAdv/AdversaryARIMA-OneShot-v0", help="adversary id")
    adv.add_argument("--delta", type=float, default=None, help="budget (default: the id's)")
    adv.add_argument("--norm", choices=("l2", "linf", "l1"), default=None)
    adv.add_argument("--victim", choices=("lqr", "mpc"), default=None)
    adv.add_argument("--target", choices=("cost", "max_u", "min_u", "l1_u"), default=None)
    adv.add_argument("--mode", choices=("one_shot", "sequential"), default=None)
    adv.add_argument("--timesteps", type=int, default=None, help="steps (default 100000)")
    adv.add_argument("--out", default="runs/adversary", help="run directory")
    adv.add_argument("--seed", type=int, default=0)
    adv.add_argument("--eval-freq", type=int, default=None, help="steps between evaluations")
    adv.add_argument("--n-eval-episodes", type=int, default=20)
    adv.add_argument("--data", default=None, help="PJM data directory (default $BATTERY_ADV_DATA)")
    adv.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    adv.add_argument("--no-progress", action="store_true", help="no progress bar")
    adv.add_argument(
        "--report",
        action="store_true",
        help="train every README setting into --out and print the adversary table",
    )
    adv.add_argument(
        "--settings", nargs="+", default=None, choices=sorted(REPORT_SETTINGS), help="with --report"
    )
    adv.set_defaults(func=_cmd_train_adversary)

    ctl = subparsers.add_parser(
        "train-controller",
        help="train an SB3 battery controller (the RL victim; needs the 'rl' extra)",
    )
    ctl.add_argument("--algo", choices=ALGOS, default="ppo")
    ctl.add_argument("--env", default="BatteryAdv/BatteryStorageARIMA-v0")
    ctl.add_argument("--timesteps", type=int, default=None, help="steps (default 250000)")
    ctl.add_argument("--out", default="runs/controller", help="run directory")
    ctl.add_argument("--seed", type=int, default=0)
    ctl.add_argument("--threads", type=int, default=1)
    ctl.add_argument("--no-progress", action="store_true")
    ctl.add_argument(
        "--report",
        action="store_true",
        help="train it, then print how the forecast attacks transfer to it vs the MPC",
    )
    ctl.set_defaults(func=_cmd_train_controller)

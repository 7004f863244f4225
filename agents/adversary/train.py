"""Train the learned adversary on `AdversaryEnv` with Stable-Baselines3.

`train_adversary` trains PPO, SAC or TD3 on a registered adversary id with
held-out evaluation windows (`holdout_windows`), a progress bar, TensorBoard
logs, an `EvalCallback`, the saved model with its metadata and a learning
curve PNG. SB3 and torch (the "rl" extra) are imported only when it runs.
"""

from __future__ import annotations

import functools
import importlib
import json
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from agents.adversary.held_out import evaluate_model
from agents.adversary.windows import make_adversary_env
from agents.curves import plot_learning_curve
from agents.policies import POLICY_PATH, SQUASHED_POLICY_PATH
from agents.training import check_algo, learn_and_save, prepare_run
from battery_adv_env._validation import check_positive_int

__all__ = ["TrainResult", "build_model", "default_hyperparams", "train_adversary"]


def default_hyperparams(
    algo: str, mode: str = "one_shot", action_map: str | None = None
) -> dict[str, Any]:
    """Return the keyword arguments of the SB3 constructor used by default.

    PPO (the recommended algorithm): `TanhMeanPolicy` (`SquashedGaussianPolicy`
    for the "stretch" action map, which undoes its squashing), minibatches of
    64, 10 epochs, a learning rate decaying linearly from 3e-4 to 3e-5 over the run
    ("lr_decay", which `train_adversary` turns into SB3's ``LinearSchedule``:
    the late, small steps settle the policy's direction).

    - One-shot: 256 steps per update; episodes have one step, so ``gamma``
      (0.99) plays no role.
    - Sequential: 512 steps per update, ``gamma = 0`` and an initial action
      std of ``exp(-2)`` (``log_std_init``). The env's step reward is the
      step's extra stage cost over the clean closed loop; its first-order part
      (the pushed action's own cost) is what a policy can climb from an
      untrained start. Over later steps the re-planning MPC corrects the push
      and, the clean loop being optimal, the first-order parts cancel: the
      discounted return (``gamma = 0.99``) is quadratic in the perturbation
      and flat around the untrained policy, which learned nothing (PJM, 15k
      steps: mean episode reward 0.27 -> 0.25; ``gamma = 0``: 0.29 -> 1.6).
      The myopic policy is the greedy closed-loop attack (it pushes every
      applied action the most), a consistent push whose cost compounds. With
      the sequential ids' "stretch" map and `SquashedGaussianPolicy`, 100k
      steps (6.5-7.5 min on one core) reach 96-97 % (PJM) and 99 % (ARIMA) of
      the white-box closed-loop attack's increase at the two smaller budgets
      (the "sphere" map with `TanhMeanPolicy`: 75-79 % and 93 %).

    SAC / TD3: SB3's defaults with 1000 warm-up steps (TD3 adds Gaussian
    exploration noise of 0.1, set in `train_adversary`).

    Args:
        algo: "ppo", "sac" or "td3".
        mode: "one_shot" or "sequential".
        action_map: the env's action map (None: not "stretch").

    Returns:
        A new dict (the policy under "policy", a class or ``"module:name"``).

    Raises:
        ValueError: on an unknown algorithm.

    Example:
        >>> default_hyperparams("ppo")["n_steps"]
        256
        >>> default_hyperparams("ppo", "sequential", "stretch")["policy"]
        'agents.policies:SquashedGaussianPolicy'
    """
    check_algo(algo)
    if algo == "ppo":
        params = {
            "policy": POLICY_PATH,
            "n_steps": 256,
            "batch_size": 64,
            "n_epochs": 10,
            "learning_rate": 3e-4,
            "lr_decay": 0.1,
            "gamma": 0.99,
        }
        if mode == "sequential":
            params.update(n_steps=512, gamma=0.0, policy_kwargs={"log_std_init": -2.0})
        if action_map == "stretch":
            params["policy"] = SQUASHED_POLICY_PATH
        return params
    return {"policy": "MlpPolicy", "learning_starts": 1000, "gamma": 0.99}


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


def build_model(algo: str, env: Any, base: Any, seed: int, out: Path, hyperparams: Any) -> Any:
    """The SB3 model of ``algo`` on ``env`` (``base`` its `AdversaryEnv`) with the overrides.

    The defaults are `default_hyperparams` of ``base``'s mode and action map;
    ``hyperparams`` overrides them; TensorBoard logs go to ``out / "tb"``.
    """
    from agents._extras import algo_class

    params = default_hyperparams(algo, base.mode, base.action_map)
    params.update(dict(hyperparams or {}))
    policy = params.pop("policy")
    decay = params.pop("lr_decay", None)
    if decay is not None:
        from stable_baselines3.common.utils import LinearSchedule

        lr = float(params.get("learning_rate", 3e-4))
        params["learning_rate"] = LinearSchedule(lr, float(decay) * lr, 1.0)
    if isinstance(policy, str) and ":" in policy:
        module, _, name = policy.partition(":")
        policy = getattr(importlib.import_module(module), name)
    if algo == "td3" and "action_noise" not in params:
        from stable_baselines3.common.noise import NormalActionNoise

        k = base.action_space.shape[0]
        params["action_noise"] = NormalActionNoise(np.zeros(k), 0.1 * np.ones(k))
    return algo_class(algo)(
        policy, env, seed=seed, verbose=0, tensorboard_log=str(out / "tb"), **params
    )


def _monitored(env_id: str, make: Mapping[str, Any], seed: int, file: str) -> Any:
    """A seeded training env of ``env_id`` in a `Monitor` writing ``file`` (picklable factory)."""
    from stable_baselines3.common.monitor import Monitor

    env = Monitor(make_adversary_env(env_id, split="train", **make), file)
    env.reset(seed=seed)
    return env


def _train_env(env_id: str, make: Mapping[str, Any], seed: int, out: Path, n_envs: int) -> Any:
    """One monitored training env, or ``n_envs`` of them in a `SubprocVecEnv` (seeds ``seed + i``).

    The first env logs to ``train.monitor.csv`` (the learning curve's), the
    others to ``train_<i>.monitor.csv``.
    """
    if n_envs == 1:
        return _monitored(env_id, make, seed, str(out / "train"))
    from stable_baselines3.common.vec_env import SubprocVecEnv

    files = [str(out / ("train" if i == 0 else f"train_{i}")) for i in range(n_envs)]
    factories = [
        functools.partial(_monitored, env_id, dict(make), seed + i, files[i]) for i in range(n_envs)
    ]
    return SubprocVecEnv(factories)


def _write_metadata(model_path: Path, best: Path, meta: Mapping[str, Any]) -> Path:
    from agents.adversary.metadata import metadata_path

    text = json.dumps(dict(meta), indent=2, default=float) + "\n"
    file = metadata_path(model_path)
    file.write_text(text, encoding="utf-8")
    if best.is_file():
        metadata_path(best).write_text(text, encoding="utf-8")
    return file


def _curve(out: Path, base: Any, env_id: str, algo: str, timesteps: int, victim: str) -> Path:
    """The learning curve, with the optimum 1.0 where it is known (one-shot LQR cost in l2)."""
    known = base.target_name == "cost" and base.norm == "l2" and base.mode == "one_shot"
    optimum = 1.0 if known and type(base.victim).__name__ == "LQRController" else None
    title = (
        f"{env_id}: {victim} victim, {base.target_name}, "
        f"delta={base.delta:g} ({algo}, {timesteps} steps)"
    )
    return plot_learning_curve(out, title=title, optimum=optimum)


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
    action_map: str | None = None,
    seed: int = 0,
    eval_freq: int | None = None,
    n_eval_episodes: int = 20,
    final_episodes: int | None = 100,
    data_path: Any = None,
    env_kwargs: Mapping[str, Any] | None = None,
    hyperparams: Mapping[str, Any] | None = None,
    threads: int = 1,
    n_envs: int = 1,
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
        timesteps: total environment steps (>= 1).
        out: the run directory (created).
        delta: the budget (None: the id's).
        norm: the budget's norm (None: the id's).
        victim: "lqr" or "mpc" (None: the id's).
        target: "cost", "max_u", "min_u" or "l1_u" (None: the id's).
        mode: "one_shot" or "sequential" (None: the id's).
        action_map: "sphere", "ball", "peak" or "stretch" (None: the id's).
        seed: seeds the algorithm and the envs (>= 0; training env ``i`` gets ``seed + i``).
        eval_freq: steps between evaluations (default ``timesteps // 20``; ``timesteps // 5`` in
            sequential mode, whose episodes cost ``2 T`` victim plans each).
        n_eval_episodes: held-out episodes per evaluation.
        final_episodes: held-out episodes of the final evaluation (None: every
            held-out window, in order).
        data_path: the PJM data, for PJM ids.
        env_kwargs: more keyword arguments of the inner env.
        hyperparams: overrides of `default_hyperparams`.
        threads: torch threads (``torch.set_num_threads``, process-wide).
        n_envs: training envs (>= 1); more than one run in a `SubprocVecEnv`,
            one process each (PPO's ``n_steps`` is per env).
        progress: show a tqdm bar on stderr.

    Returns:
        The `TrainResult`.

    Raises:
        ValueError: on an unknown algorithm, a negative seed, a count below 1
            or a bad argument of the env.
        ImportError: if the "rl" extra is missing.
    """
    timesteps, seed, out = prepare_run(algo, timesteps, seed, threads, out)
    n_envs = check_positive_int(n_envs, "n_envs")
    make = dict(data_path=data_path, env_kwargs=env_kwargs, delta=delta, norm=norm, victim=victim)
    make.update(target=target, mode=mode, action_map=action_map)
    eval_env, train_env = _eval_env(env_id, make, seed), _train_env(env_id, make, seed, out, n_envs)
    base = eval_env.unwrapped  # the same settings as the training envs, held-out windows
    model = build_model(algo, train_env, base, seed, out, hyperparams)
    evals = dict(eval_freq=eval_freq, n_eval_episodes=n_eval_episodes, progress=progress)
    train_seconds, model_path = _learn(model, eval_env, timesteps, out, algo, evals)
    metrics = evaluate_model(model, eval_env.unwrapped, episodes=final_episodes, seed=seed + 2)
    metrics.update(train_seconds=train_seconds, timesteps=timesteps)
    run = {"env_id": env_id, "timesteps": timesteps, "seed": seed}
    result = _write_run(out, model_path, base, algo, run, metrics, n_envs)
    train_env.close()
    eval_env.close()
    return result


def _eval_env(env_id: str, make: Mapping[str, Any], seed: int) -> Any:
    """The monitored env on the held-out windows (``split="eval"``), reset with ``seed + 1``."""
    from stable_baselines3.common.monitor import Monitor

    eval_env = Monitor(make_adversary_env(env_id, split="eval", **make))
    eval_env.reset(seed=seed + 1)
    return eval_env


def _learn(
    model: Any, eval_env: Any, timesteps: int, out: Path, algo: str, evals: Mapping[str, Any]
) -> tuple[float, Path]:
    """`learn_and_save` with the `EvalCallback` on ``eval_env``: the seconds, the model's path.

    ``evals`` holds its "eval_freq" (None: in sequential mode ``timesteps // 5``, else
    `learn_and_save`'s default), "n_eval_episodes" and "progress".
    """
    evals = dict(evals)
    if evals["eval_freq"] is None and eval_env.unwrapped.mode == "sequential":
        evals["eval_freq"] = max(1, timesteps // 5)
    with warnings.catch_warnings():
        # SB3 warns when the eval env is not a SubprocVecEnv like the training envs (benign)
        warnings.filterwarnings("ignore", message="Training and eval env are not of the same type")
        return learn_and_save(model, eval_env, timesteps, out, tb_log_name=algo, **evals)


def _write_run(
    out: Path,
    model_path: Path,
    base: Any,
    algo: str,
    run: Mapping[str, Any],
    metrics: dict[str, Any],
    n_envs: int,
) -> TrainResult:
    """Write the metadata (next to the final and the best model) and the curve; the result.

    ``run`` holds the metadata's "env_id", "timesteps" and "seed".
    """
    from agents.adversary.metadata import adversary_metadata

    meta = adversary_metadata(base, algo=algo, **run, eval=metrics, n_envs=n_envs)
    best = out / "best" / "best_model.zip"
    meta_file = _write_metadata(model_path, best, meta)
    curve = _curve(out, base, run["env_id"], algo, run["timesteps"], meta["victim"])
    evals_file = out / "eval" / "evaluations.npz"
    return TrainResult(out, model_path, meta_file, best, out / "tb", curve, evals_file, metrics)

"""`train_controller`: train the RL battery controller (the second victim) with SB3.

It trains on the clean env in the package's RL-ready standard
(`battery_adv_env.wrappers.RLReady`, see `make_controller_env`), holds ARIMA
seeds 1 .. 100 out for evaluation and writes the model with its metadata (for
`RLController`), logs and a curve.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from agents.controller.adversarial_training import AttackAugmentation, check_adversarial
from agents.controller.episodes import clean_episode_costs
from agents.controller.policy import (
    CONTROLLER_FORMAT,
    RL_READY_STANDARD,
    RLController,
    make_controller_env,
)
from agents.controller.ppo_defaults import ZOO_N_ENVS, ZOO_PPO
from agents.curves import plot_learning_curve
from agents.training import learn_and_save, prepare_run
from battery_adv_env._validation import check_positive_int

__all__ = ["ControllerTrainResult", "train_controller"]


@dataclass
class ControllerTrainResult:
    """What `train_controller` wrote: the model, its metadata, logs and held-out metrics."""

    out: Path
    model_path: Path
    metadata_path: Path
    tensorboard_dir: Path
    curve_path: Path
    metrics: dict[str, Any] = field(default_factory=dict)


def _metadata(
    env: Any,
    algo: str,
    env_id: str,
    env_kwargs: Mapping[str, Any],
    timesteps: int,
    seed: int,
) -> dict[str, Any]:
    """The controller's metadata file content (what `RLController` reads)."""
    base = env.unwrapped
    return {
        "format": CONTROLLER_FORMAT,
        "algo": algo,
        "env_id": env_id,
        "env_kwargs": {k: v for k, v in env_kwargs.items() if isinstance(v, (int, float, str))},
        "system": {k: getattr(base.system, k).tolist() for k in "ABCQR"},
        "window": base.forecast_horizon,
        "episode_length": base.episode_length,
        "u_min": base.u_min.tolist(),
        "u_max": base.u_max.tolist(),
        "normalisation": {
            "standard": RL_READY_STANDARD,
            **env.get_wrapper_attr("scaling").params,
        },
        "reward_scale": float(env.get_wrapper_attr("reward_scale")),
        "timesteps": timesteps,
        "seed": seed,
    }


def train_controller(
    env_id: str = "BatteryAdv/BatteryStorageARIMA-v0",
    *,
    algo: str = "ppo",
    timesteps: int = 250_000,
    out: Any = "runs/controller",
    seed: int = 0,
    reward_scale: float | None = None,
    eval_freq: int | None = None,
    n_eval_episodes: int = 10,
    hyperparams: Mapping[str, Any] | None = None,
    threads: int = 1,
    progress: bool = True,
    adversarial: Mapping[str, Any] | bool | None = None,
    n_envs: int = ZOO_N_ENVS,
    **env_kwargs: Any,
) -> ControllerTrainResult:
    """Train an SB3 battery controller in the `RLReady` standard, clean or adversarially.

    ARIMA seeds ``1 .. 100`` are held out for evaluation; training draws seeds
    from ``100000`` on. Writes ``model.zip`` and ``model.json`` (for
    `RLController`), ``tb/``, ``eval/evaluations.npz``, ``train.monitor.csv``
    and ``learning_curve.png`` into ``out``.

    Args:
        env_id: the battery id (default the ARIMA one, ``T = 50``, ``u`` in [1, 5]).
        algo: "ppo" (default: about 1000 steps/s here, SAC about 20), "sac" or "td3".
        timesteps: environment steps.
        out: the run directory.
        seed: seeds the algorithm and the envs.
        reward_scale: multiplies the env's reward for learning (default: the
            id's `RLReady` constant, ``1 / (T unit^2)``).
        eval_freq: steps between evaluations (default ``timesteps // 20``).
        n_eval_episodes: held-out episodes per evaluation.
        hyperparams: SB3 constructor overrides (PPO's default: `ZOO_PPO`, the
            RL-ready standard's rl-baselines3-zoo CartPole-v1 settings).
        threads: torch threads.
        progress: a tqdm bar.
        adversarial: train on attacked forecasts (`AttackAugmentation` under
            `RLReady`): True for the defaults, or its options ``{"attacks":
            ("online", "cost", "random"), "delta_max": 3.0, "p_attack": 0.5}``
            (any subset); the online attack differentiates the policy being
            trained. Recorded in the metadata under "adversarial". The held-out
            evaluation stays clean.
        n_envs: training envs (in one process: `DummyVecEnv`, so the online
            attack differentiates the live policy); default the zoo's 8.
        **env_kwargs: passed to ``gymnasium.make``.

    Returns:
        The `ControllerTrainResult`; ``metrics`` holds the mean episode cost
        ``J`` on the held-out seeds 1 .. 10 next to the MPC's, and the mean and
        median over those seeds of the RL / MPC cost ratio.

    Raises:
        ValueError: on an unknown algorithm, a negative seed or a count below 1.
        ImportError: if the "rl" extra is missing.
    """
    augment = _augmentation(adversarial)
    n_envs = check_positive_int(n_envs, "n_envs")
    timesteps, seed, out = prepare_run(algo, timesteps, seed, threads, out)
    train_env = _train_envs(env_id, reward_scale, augment, n_envs, seed, out, env_kwargs)
    eval_env = _eval_env(env_id, reward_scale, seed, env_kwargs)
    model = _build_model(algo, train_env, seed, out, hyperparams)
    meta = _metadata(train_env.envs[0], algo, env_id, env_kwargs, timesteps, seed)
    meta["n_envs"] = n_envs
    if augment is not None:
        _bind_live_policy(train_env, model, meta, augment)
    evals = dict(eval_freq=eval_freq, n_eval_episodes=n_eval_episodes, progress=progress)
    seconds, model_path = learn_and_save(model, eval_env, timesteps, out, tb_log_name=algo, **evals)
    meta["train_seconds"] = seconds
    meta_path = model_path.with_suffix(".json")
    metrics = _evaluate_and_record(model, meta, meta_path, env_id, env_kwargs)
    curve = plot_learning_curve(out, title=f"{env_id} controller ({algo})")
    train_env.close()
    eval_env.close()
    return ControllerTrainResult(out, model_path, meta_path, out / "tb", curve, metrics)


def _eval_env(
    env_id: str, reward_scale: float | None, seed: int, env_kwargs: Mapping[str, Any]
) -> Any:
    """The monitored evaluation env on the held-out ARIMA seeds 1 .. 100 (reset: ``seed + 1``)."""
    from stable_baselines3.common.monitor import Monitor

    eval_env = Monitor(
        make_controller_env(env_id, reward_scale=reward_scale, windows=range(1, 101), **env_kwargs)
    )
    eval_env.reset(seed=seed + 1)
    return eval_env


def _build_model(
    algo: str, train_env: Any, seed: int, out: Path, hyperparams: Mapping[str, Any] | None
) -> Any:
    """The SB3 model: `ZOO_PPO` for PPO, 1000 warm-up steps for SAC / TD3, then ``hyperparams``."""
    from agents._extras import algo_class

    params: dict[str, Any] = {"learning_starts": 1000} if algo in ("sac", "td3") else dict(ZOO_PPO)
    params.update(dict(hyperparams or {}))
    return algo_class(algo)(
        "MlpPolicy", train_env, seed=seed, verbose=0, tensorboard_log=str(out / "tb"), **params
    )


def _bind_live_policy(
    train_env: Any, model: Any, meta: dict[str, Any], augment: Mapping[str, Any]
) -> None:
    """Record ``augment`` in ``meta`` and let every training env's online attack see ``model``."""
    meta["adversarial"] = {**augment, "attacks": list(augment["attacks"])}
    live = RLController(model, metadata=meta)
    for env in train_env.envs:
        env.get_wrapper_attr("bind")(live)


def _evaluate_and_record(
    model: Any, meta: dict[str, Any], meta_path: Path, env_id: str, env_kwargs: Mapping[str, Any]
) -> dict[str, Any]:
    """Write ``meta``, score the controller on seeds 1 .. 10, rewrite ``meta`` with "eval"."""
    meta_path.write_text(json.dumps(meta, indent=2) + "\n", encoding="utf-8")
    controller = RLController(model, metadata=meta)
    metrics = clean_episode_costs(controller, env_id, seeds=range(1, 11), **env_kwargs)
    metrics.update(train_seconds=meta["train_seconds"], timesteps=meta["timesteps"])
    meta["eval"] = metrics
    meta_path.write_text(json.dumps(meta, indent=2) + "\n", encoding="utf-8")
    return metrics


def _train_envs(
    env_id: str,
    reward_scale: float | None,
    augment: dict[str, Any] | None,
    n_envs: int,
    seed: int,
    out: Path,
    env_kwargs: Mapping[str, Any],
) -> Any:
    """The training envs: a seeded `DummyVecEnv` of `RLReady` envs, monitored into ``out``."""
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    def make(i: int) -> Any:
        def thunk() -> Any:
            env = make_controller_env(
                env_id,
                reward_scale=reward_scale,
                windows=range(100_000, 2**32),
                wrapper=None if augment is None else lambda e: AttackAugmentation(e, **augment),
                **env_kwargs,
            )
            return Monitor(env, str(out / ("train" if i == 0 else f"train_{i}")))

        return thunk

    venv = DummyVecEnv([make(i) for i in range(n_envs)])
    venv.seed(seed)
    return venv


def _augmentation(adversarial: Mapping[str, Any] | bool | None) -> dict[str, Any] | None:
    """The checked `AttackAugmentation` options of ``adversarial`` (None: clean training)."""
    if adversarial is None or adversarial is False:
        return None
    return check_adversarial(None if adversarial is True else adversarial)

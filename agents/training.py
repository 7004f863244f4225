"""What the adversary and controller trainings share: learning with evaluations, threads.

`learn_and_save` runs ``model.learn`` with a tqdm bar (`progress_callback`)
and SB3's `EvalCallback`, then saves the model; `set_threads` sets torch's
thread count; `check_algo` checks an algorithm name.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any, cast

from agents._extras import ALGOS, require_torch
from battery_adv_env._validation import check_nonnegative_int, check_positive_int

__all__ = ["check_algo", "learn_and_save", "prepare_run", "progress_callback", "set_threads"]


def check_algo(algo: Any) -> str:
    """Return ``algo`` if it is one of `ALGOS`.

    Raises:
        ValueError: on an unknown algorithm.

    Example:
        >>> check_algo("sac")
        'sac'
    """
    if algo not in ALGOS:
        raise ValueError(f"`algo` must be one of {ALGOS}, got {algo!r}")
    return algo


def learn_and_save(
    model: Any,
    eval_env: Any,
    timesteps: int,
    out: Path,
    *,
    eval_freq: int | None = None,
    n_eval_episodes: int = 20,
    progress: bool = True,
    tb_log_name: str = "run",
) -> tuple[float, Path]:
    """Train ``model`` with a progress bar and an `EvalCallback`; save it.

    Evaluation logs go to ``out/eval``, the best model to ``out/best`` and the
    final one to ``out/model.zip``.

    Args:
        model: the SB3 model.
        eval_env: the evaluation env (held-out windows).
        timesteps: total environment steps (>= 1).
        out: the run directory.
        eval_freq: steps between evaluations (default ``timesteps // 20``, >= 1).
        n_eval_episodes: episodes per evaluation (>= 1).
        progress: show the tqdm bar.
        tb_log_name: the TensorBoard run name.

    Returns:
        ``(seconds of learning, path of model.zip)``.

    Raises:
        ValueError: if ``timesteps``, ``eval_freq`` or ``n_eval_episodes`` is below 1.
    """
    from stable_baselines3.common.callbacks import EvalCallback

    timesteps = check_positive_int(timesteps, "timesteps")
    freq = (
        max(1, timesteps // 20) if eval_freq is None else check_positive_int(eval_freq, "eval_freq")
    )
    evaluator = EvalCallback(
        eval_env,
        n_eval_episodes=check_positive_int(n_eval_episodes, "n_eval_episodes"),
        eval_freq=freq,
        log_path=str(out / "eval"),
        best_model_save_path=str(out / "best"),
        deterministic=True,
        verbose=0,
    )
    start = time.perf_counter()
    model.learn(
        total_timesteps=timesteps,
        callback=[progress_callback(timesteps, progress), evaluator],
        tb_log_name=tb_log_name,
    )
    seconds = time.perf_counter() - start
    model_path = out / "model.zip"
    model.save(str(model_path))
    return seconds, model_path


def progress_callback(total: int, progress: bool = True) -> Any:
    """Return an SB3 callback drawing a tqdm bar of ``total`` steps (SB3's own bar needs rich).

    Args:
        total: the expected number of steps.
        progress: False for a disabled bar.

    Returns:
        The `BaseCallback`.
    """
    from stable_baselines3.common.callbacks import BaseCallback

    class TqdmProgress(BaseCallback):
        """A tqdm bar of the timesteps."""

        def _on_training_start(self) -> None:
            from tqdm.auto import tqdm

            self.bar = tqdm(total=total, unit="step", desc="train", disable=not progress)

        def _on_step(self) -> bool:
            self.bar.update(self.training_env.num_envs)
            # PPO finishes its last rollout past the total (set above: not None)
            if self.bar.n > cast(float, self.bar.total):
                self.bar.total = self.bar.n
            return True

        def _on_training_end(self) -> None:
            self.bar.close()

    return TqdmProgress()


def set_threads(threads: int) -> None:
    """Set torch's (process-wide) thread count.

    Raises:
        ValueError: if ``threads`` is below 1.
        ImportError: if torch is missing.
    """
    threads = check_positive_int(threads, "threads")
    require_torch().set_num_threads(threads)


def prepare_run(
    algo: Any, timesteps: Any, seed: Any, threads: int, out: Any
) -> tuple[int, int, Path]:
    """Check a training's arguments, need the "rl" extra, set torch's threads, make ``out``.

    Returns:
        ``(timesteps, seed, out)`` checked, ``out`` as a created `Path`.

    Raises:
        ValueError: on an unknown algorithm, ``timesteps < 1`` or a negative ``seed``.
        TypeError: if ``timesteps`` or ``seed`` is not an integer.
        ImportError: if the "rl" extra is missing.
    """
    from agents._extras import require_rl

    check_algo(algo)
    timesteps = check_positive_int(timesteps, "timesteps")
    seed = check_nonnegative_int(seed, "seed")
    require_rl()
    set_threads(threads)
    path = Path(out)
    path.mkdir(parents=True, exist_ok=True)
    return timesteps, seed, path

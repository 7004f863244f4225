"""Benchmarks of the native vector env against ``SyncVectorEnv`` of the same env.

Both run the ``BatteryAdv/BatteryStorage-v0`` settings (``T = 120``, power
limits ``[10, 30]``) with ``N = 64`` envs on a synthetic PJM-like demand year
(`pjm_like_forecast`, so no data download is needed; the code path is that of
the PJM data). Every row times a block of vector steps (autoresets included)
and reports the median milliseconds per vector step, plus the env-steps per
second (``N / seconds per vector step``) in the name and in extra keys.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from battery_adv_env.bench.mpc import pjm_like_forecast
from battery_adv_env.bench.timing import median_ms
from battery_adv_env.control import MPCConstraints
from battery_adv_env.control.mpc.controller import MPCController
from battery_adv_env.system import InputDrivenSystem

__all__ = ["bench_vector_env", "bench_vector_mpc"]

ENV_ID = "BatteryAdv/BatteryStorage-v0"
NUM_ENVS = 64
#: The issue's goals, env-steps per second at N = 64 on 2 cores.
GOAL_RANDOM, GOAL_MPC = 200_000, 30_000


def _make(mode: str, num_envs: int, **kwargs: Any) -> Any:
    demand = pjm_like_forecast(24 * 365, seed=0)
    return gym.make_vec(
        ENV_ID,
        num_envs=num_envs,
        vectorization_mode=mode,
        demand=demand,
        region=None,
        **kwargs,
    )


def _block(env: Any, steps: int, policy: Any) -> Any:
    """Return a function stepping ``env`` ``steps`` times with ``policy(obs)`` actions."""
    state = {"obs": env.reset(seed=0)[0]}

    def run() -> None:
        obs = state["obs"]
        for _ in range(steps):
            obs = env.step(policy(obs))[0]
        state["obs"] = obs

    return run


def _row(name: str, goal: int, ours_ms: float, ref: str, ref_ms: float) -> dict[str, Any]:
    ours_rate, ref_rate = NUM_ENVS / ours_ms * 1e3, NUM_ENVS / ref_ms * 1e3
    return {
        "name": f"{name}: {ours_rate:,.0f} env-steps/s (goal {goal:,})",
        "ours_ms": ours_ms,
        "reference": f"{ref} ({ref_rate:,.0f} env-steps/s)",
        "reference_ms": ref_ms,
        "env_steps_per_s": ours_rate,
        "reference_env_steps_per_s": ref_rate,
        "goal_env_steps_per_s": goal,
        "goal_met": bool(ours_rate >= goal),
    }


def bench_vector_env(repeats: int = 5) -> list[dict[str, Any]]:
    """Random actions at N = 64: the native vector env against ``SyncVectorEnv``.

    Each timed call runs 240 vector steps (two episodes and their autoresets)
    natively and 24 with ``SyncVectorEnv``; the actions are drawn beforehand.

    Args:
        repeats: timed blocks per measurement.

    Returns:
        One row: ms per vector step, env-steps/s and the goal (200k env-steps/s).

    Example:
        >>> row = bench_vector_env(repeats=1)[0]
        >>> row["goal_env_steps_per_s"], row["env_steps_per_s"] > 0.0
        (200000, True)
    """
    timings = []
    for mode, steps in (("vector_entry_point", 240), ("sync", 24)):
        env = _make(mode, NUM_ENVS)
        env.action_space.seed(0)
        actions = [env.action_space.sample() for _ in range(steps)]
        it = iter(range(10**12))
        run = _block(env, steps, lambda _obs, a=actions, it=it: a[next(it) % len(a)])
        timings.append(median_ms(run, repeats=repeats, warmup=1) / steps)
        env.close()
    label = f"vector env, random actions, N={NUM_ENVS}, T=120"
    return [_row(label, GOAL_RANDOM, timings[0], "SyncVectorEnv", timings[1])]


def bench_vector_mpc(repeats: int = 5) -> list[dict[str, Any]]:
    """MPC re-planning every step (H = 50 and 120) at N = 64: ``act_batch`` against per-env ``act``.

    Native: `battery_adv_env.envs.BatteryStorageVectorEnv` driven by one ``MPCController.act_batch``
    call per vector step (N plans in one compiled call). Reference:
    ``SyncVectorEnv`` driven by N ``MPCController.act`` calls. Each timed call
    runs 24 vector steps.

    Args:
        repeats: timed blocks per measurement.

    Returns:
        A row per horizon: ms per vector step, env-steps/s and the goal (30k
        env-steps/s); ``ratio`` is the speed-up over the reference (issue 29's
        goal at H = 120: 5x).

    Example:
        >>> row = bench_vector_mpc(repeats=1)[0]
        >>> row["goal_env_steps_per_s"], row["reference_env_steps_per_s"] > 0.0
        (30000, True)
    """
    rows = []
    for H in (50, 120):
        rows += _vector_mpc_row(H, repeats)
    return rows


def _vector_mpc_row(H: int, repeats: int, steps: int = 24) -> list[dict[str, Any]]:
    ctrl = MPCController(
        InputDrivenSystem.paper(), H, constraints=MPCConstraints(u_min=10.0, u_max=30.0)
    )
    native = _make("vector_entry_point", NUM_ENVS, forecast_horizon=H)
    ours = median_ms(_block(native, steps, ctrl.act_batch), repeats=repeats, warmup=1)

    def per_env(obs: dict[str, np.ndarray]) -> np.ndarray:
        return np.stack([ctrl.act({k: v[i] for k, v in obs.items()}) for i in range(NUM_ENVS)])

    sync = _make("sync", NUM_ENVS, forecast_horizon=H)
    ref = median_ms(_block(sync, steps, per_env), repeats=repeats, warmup=1)
    label = f"vector env + MPC act_batch every step, N={NUM_ENVS}, H={H}"
    return [_row(label, GOAL_MPC, ours / steps, "SyncVectorEnv + per-env act", ref / steps)]

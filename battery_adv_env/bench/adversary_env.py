"""Benchmarks of the learned adversary's environment (`AdversaryEnv`).

An RL run takes 1e5 - 2e5 environment steps, so the env's step time bounds the
training time. Each row times one ``reset`` + ``step`` of a one-shot episode
(median over ``repeats``), ours next to the reference: the same episode scored
through the controller's own ``plan`` (`battery_adv_env.attacks.targets.evaluate_target`,
which rolls the plan out in a Python loop). Needs neither torch nor SB3.
"""

from __future__ import annotations

import numpy as np

from battery_adv_env.bench.timing import median_ms

__all__ = ["bench_adversary_env"]


def bench_adversary_env(repeats: int = 200) -> list[dict]:
    """Time one-shot adversary episodes against the LQR (T = 50 and T = 120).

    Args:
        repeats: timed episodes per row.

    Returns:
        Rows ``{"name", "ours_ms", "reference", "reference_ms"}``.

    Example:
        >>> rows = bench_adversary_env(repeats=3)
        >>> [r["name"] for r in rows]
        ['adversary one-shot LQR T=50', 'adversary one-shot LQR T=120']
    """
    from battery_adv_env.attacks.targets import evaluate_target
    from battery_adv_env.envs import BatteryStorageEnv
    from battery_adv_env.envs.adversary.env import AdversaryEnv

    rows = []
    for T in (50, 120):
        demand = 15.0 + 3.0 * np.sin(np.arange(4 * T) / 6.0)
        env = AdversaryEnv(env=BatteryStorageEnv(demand=demand, episode_length=T), delta=1.0)
        env.reset(seed=0)
        action = np.linspace(-1.0, 1.0, T).astype(np.float32)

        def ours(env=env, action=action) -> None:
            env.reset()
            env.step(action)

        def reference(env=env, action=action) -> None:
            env.base.reset()
            d = env._perturbation(action)
            evaluate_target(env._target, env.victim, env._x0, env._real, env._S)
            evaluate_target(env._target, env.victim, env._x0, env._real, env._S + d)

        rows.append(
            {
                "name": f"adversary one-shot LQR T={T}",
                "ours_ms": median_ms(ours, repeats),
                "reference": "plan + rollout (targets.evaluate_target)",
                "reference_ms": median_ms(reference, repeats),
            }
        )
    return rows

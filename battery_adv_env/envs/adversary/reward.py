"""The adversary's reward: the scale of the target increase and the episode's running target."""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = [
    "ADVERSARY_TARGETS",
    "clean_running_targets",
    "default_reward_scale",
    "initial_target",
    "next_running_target",
    "relative_reward_scale",
]

#: What the adversary may increase (names of `battery_adv_env.attacks.TARGETS`).
ADVERSARY_TARGETS = ("cost", "max_u", "min_u", "l1_u")


def default_reward_scale(system: Any, horizon: int, delta: float, norm: str, target: str) -> float:
    """Return the constant that divides the raw target increase into the reward.

    With ``r`` the largest l2 norm in the budget ball (``delta`` for l2 and l1,
    ``delta sqrt(horizon p)`` for linf), ``lambda1`` the dominant eigenvalue of
    ``Psi`` and ``sigma1 = ||K^-1 L||_2`` (how much the LQR's plan moves per
    unit of forecast change) of the lifted system at ``horizon``:

    - "cost": ``r^2 lambda1``, the LQR's largest cost increase (Theorem 1), so
      the one-shot reward against the LQR in l2 is the fraction of the optimum;
    - "max_u", "min_u": ``r sigma1``, which bounds the LQR's change of any ``u_t``;
    - "l1_u": ``r sigma1 sqrt(horizon m)``, which bounds its change of ``||u||_1``.

    For constrained victims these are the same constants (rewards stay O(1)).

    Args:
        system: the `InputDrivenSystem`.
        horizon: the number of planned steps.
        delta: the budget (> 0).
        norm: "l2", "linf" or "l1".
        target: one of `ADVERSARY_TARGETS`.

    Returns:
        The positive scale.

    Example:
        >>> from battery_adv_env import InputDrivenSystem
        >>> system = InputDrivenSystem.paper()
        >>> lam1, _ = system.lift(10).dominant_eig()
        >>> bool(abs(default_reward_scale(system, 10, 2.0, "l2", "cost") - 4 * lam1) < 1e-9)
        True
    """
    lifted = system.lift(horizon)
    radius = delta * (np.sqrt(horizon * system.p) if norm == "linf" else 1.0)
    if target == "cost":
        lam1, _ = lifted.dominant_eig()
        return float(radius**2 * lam1)
    sigma1 = float(np.linalg.norm(lifted.solve_K(np.asarray(lifted.L)), ord=2))
    if target == "l1_u":
        return float(radius * sigma1 * np.sqrt(horizon * system.m))
    return float(radius * sigma1)


def relative_reward_scale(target: str, clean_target: float, steps: int, fallback: float) -> float:
    """Return the sequential mode's default scale: the clean episode's target per step.

    For the additive targets ("cost", "l1_u") the clean episode's target over
    its ``steps`` (``J_clean / T`` for "cost": the clean loop's mean stage
    cost), so an episode's return is ``T (J - J_clean) / J_clean``, ``T``
    times the relative increase that
    `battery_adv_env.studies.robustness.closed_loop_goal.closed_loop_goal` measures, and a step's
    reward is its extra stage cost in units of the clean mean one (O(0.1 .. 1)
    for a good perturbation, where the one-shot constant ``delta^2 lambda1``
    gave 1e-6 and left the value function's error far above the signal). For
    "max_u" / "min_u" (a running maximum) ``|clean_target|`` itself: the
    return is the relative increase.

    Args:
        target: one of `ADVERSARY_TARGETS`.
        clean_target: the clean episode's target (``J_clean`` for "cost").
        steps: the episode's length ``T`` (>= 1).
        fallback: the positive scale used when ``|clean_target|`` is 0, not
            finite or below ``1e-12 fallback`` (e.g. "max_u" of an idle battery).

    Returns:
        The positive scale.

    Example:
        >>> relative_reward_scale("cost", 400.0, 100, 1.0)
        4.0
        >>> relative_reward_scale("max_u", -4.0, 9, 1.0)
        4.0
        >>> relative_reward_scale("l1_u", 0.0, 5, 2.5)
        2.5
    """
    scale = abs(float(clean_target))
    if not (np.isfinite(scale) and scale > 1e-12 * fallback):
        return float(fallback)
    return scale / steps if target in ("cost", "l1_u") else scale


def initial_target(target: str, system: Any, x0: Any) -> float:
    """Return the episode target before the first step.

    ``x0' Q x0`` for "cost" (the first term of Eq. (2)'s ``J``), 0 for "l1_u"
    and NaN (no action yet) for "max_u" and "min_u".

    Example:
        >>> from battery_adv_env import InputDrivenSystem
        >>> initial_target("cost", InputDrivenSystem.paper(), [2.0])
        4.0
        >>> initial_target("l1_u", None, [2.0])
        0.0
    """
    if target == "cost":
        x0 = np.asarray(x0, dtype=float)
        return float(x0 @ system.Q @ x0)
    return 0.0 if target == "l1_u" else float("nan")


def next_running_target(target: str, u: Any, stage: float, running: float) -> float:
    """Return the running episode target after applying the action ``u``.

    "cost" adds the stage cost, "l1_u" adds ``||u||_1``, "max_u" ("min_u")
    keeps the running maximum of ``max(u)`` (of ``max(-u)``).

    Args:
        target: one of `ADVERSARY_TARGETS`.
        u: the applied action, shape ``(m,)``.
        stage: the step's stage cost.
        running: the running target before the step (NaN before the first
            step for "max_u" and "min_u").

    Returns:
        The new running target.

    Example:
        >>> next_running_target("max_u", [3.0, -5.0], 0.0, float("nan"))
        3.0
        >>> next_running_target("l1_u", [3.0, -5.0], 0.0, 1.0)
        9.0
    """
    if target == "cost":
        return running + stage
    u = np.asarray(u, dtype=float)
    if target == "l1_u":
        return running + float(np.sum(np.abs(u)))
    value = float(np.max(u)) if target == "max_u" else float(np.max(-u))
    return value if np.isnan(running) else max(running, value)


def clean_running_targets(
    env: Any, victim: Any, target: str, seed: int, options: dict[str, Any]
) -> list[float]:
    """Run the unattacked closed loop of one episode; return the running target after each step.

    The baseline of the sequential reward: ``env`` (a `BatteryStorageEnv`, reset
    with ``seed`` and ``options``) is driven by ``victim.act`` on the true forecasts.

    Returns:
        ``episode_length`` values; the last is the clean episode's target.
    """
    obs, _ = env.reset(seed=seed, options=options)
    running = initial_target(target, env.system, obs["state"])
    out = []
    for _ in range(env.episode_length):
        obs, _, _, _, info = env.step(victim.act(obs))
        running = next_running_target(target, info["action"], info["stage_cost"], running)
        out.append(running)
    return out

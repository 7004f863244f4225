"""A black-box teacher for the sequential adversary: a feedback family searched on episode returns.

At the largest budgets the best closed-loop attack on a low-load window pushes the
forecast DOWN (the MPC sits at its lower input bound while the state climbs),
elsewhere UP; the choice is made at the first steps and pays only tens of steps
later, which PPO with the sequential adversary's myopic ``gamma = 0`` never finds.
The teacher searches that choice directly, on nothing but the episode returns of
the `AdversaryEnv` (the same queries an RL agent makes: no jacobian, no look at
the victim's internals).

Its policies are a two-parameter family per sign ``s`` (`FeedbackFamily`): at step
``t`` the perturbation of the ``rows`` perturbed forecast entries is
``d = s delta w / ||w||`` with ``w_k = r^k`` and the decay
``r = r0 + (r_max - r0) sigmoid(a + b x_t / delta)``, a function of the state the
adversary observes. ``r0`` is the closed-loop pole of the plant's LQR
(`lqr_pole`; the attacker knows the plant, as in the paper's threat model).
`search_family` fits ``(a, b)`` by the cross-entropy method; `teacher_labels`
runs the best member of each sign on further training episodes, keeps the
better of the two per episode and records its (observation, action) pairs, which
`agents.adversary.distill.clone_actor` turns into an SB3 policy.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import scipy.linalg

__all__ = [
    "ACTION_GAIN",
    "Episode",
    "FeedbackFamily",
    "check_teacher_env",
    "lqr_pole",
    "run_member",
    "search_family",
    "teacher_labels",
]

#: Largest decay of the family.
R_MAX = 0.97
#: Infinity norm of the teacher's pre-``tanh`` actions (``tanh(4) < STRETCH_LIMIT``).
ACTION_GAIN = 4.0


@dataclasses.dataclass(frozen=True)
class FeedbackFamily:
    """One member of the teacher's family (see the module docstring).

    Example:
        >>> member = FeedbackFamily(sign=-1.0, a=-20.0, b=0.0, r0=0.5)
        >>> member.pre_action(x=0.0, delta=2.0, rows=3).round(3).tolist()
        [-4.0, -2.0, -1.0]
    """

    sign: float
    a: float
    b: float
    r0: float
    r_max: float = R_MAX

    def pre_action(self, x: float, delta: float, rows: int) -> np.ndarray:
        """The pre-``tanh`` action of state ``x``: ``sign ACTION_GAIN w`` (``w_0 = 1``)."""
        z = min(max(self.a + self.b * x / delta, -60.0), 60.0)
        r = self.r0 + (self.r_max - self.r0) / (1.0 + math.exp(-z))
        return self.sign * ACTION_GAIN * r ** np.arange(rows, dtype=float)


@dataclasses.dataclass(frozen=True)
class Episode:
    """A training episode of the teacher: a window of the env's split, a budget and a seed."""

    window: Any
    delta: float
    seed: int


def lqr_pole(system: Any) -> float:
    """The closed-loop pole ``A + B K`` of the infinite-horizon LQR of a scalar plant.

    Example:
        >>> from battery_adv_env import InputDrivenSystem
        >>> round(lqr_pole(InputDrivenSystem.paper()), 6)  # (3 - sqrt 5) / 2
        0.381966
    """
    A, B, Q, R = (np.asarray(getattr(system, k), dtype=float) for k in "ABQR")
    P = scipy.linalg.solve_discrete_are(A, B, Q, R)
    K = -np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
    return float((A + B @ K)[0, 0])


def check_teacher_env(env: Any) -> Any:
    """Return ``env.unwrapped`` if the teacher can drive it, else raise a `ValueError`.

    The family needs a sequential `AdversaryEnv` of a scalar plant with one
    forecast channel, the "stretch" action map and the relative reward.
    """
    base = env.unwrapped
    if getattr(base, "mode", None) != "sequential":
        raise ValueError(f"the teacher needs a sequential adversary env, got {base!r}")
    system = base.system
    if (system.n, system.m, system.p) != (1, 1, 1):
        dims = (system.n, system.m, system.p)
        raise ValueError(f"the teacher's family needs n = m = p = 1, got (n, m, p) = {dims}")
    if base.action_map != "stretch":
        raise ValueError(f"the teacher needs the 'stretch' action map, got {base.action_map!r}")
    if not base.relative_reward:
        raise ValueError("the teacher needs the sequential relative reward (reward_scale=None)")
    return base


def run_member(
    env: Any, member: FeedbackFamily, episode: Episode, record: bool = False
) -> tuple[float, list[np.ndarray], list[np.ndarray]]:
    """Run one episode of ``member`` in ``env`` (a `BudgetFeature` env); return its return.

    With ``record``, also the observations and the pre-``tanh`` actions of its steps.
    """
    base = env.unwrapped
    options = {"window": episode.window, "delta": episode.delta}
    obs, _ = env.reset(seed=episode.seed, options=options)
    total, observations, actions, done = 0.0, [], [], False
    while not done:
        x = float(obs[0]) * base.obs_scale
        pre = member.pre_action(x, episode.delta, base.rows)
        if record:
            observations.append(obs)
            actions.append(pre.astype(np.float32))
        obs, reward, done, truncated, _ = env.step(np.tanh(pre))
        total += float(reward)
        done = done or truncated
    return total, observations, actions


def _mean_score(
    env: Any, member: FeedbackFamily, episodes: Sequence[Episode], floor: np.ndarray, ref: float
) -> float:
    """The mean over ``episodes`` of ``max(return, floor) / (delta / ref)^2``."""
    scores = [
        max(run_member(env, member, ep)[0], f) / (ep.delta / ref) ** 2
        for ep, f in zip(episodes, floor, strict=True)
    ]
    return float(np.mean(scores))


def search_family(
    env: Any,
    sign: float,
    episodes: Sequence[Episode],
    rng: np.random.Generator,
    *,
    r0: float,
    delta_ref: float,
    population: int = 8,
    iterations: int = 5,
    floor: np.ndarray | None = None,
    progress: Callable[[], None] | None = None,
) -> tuple[FeedbackFamily, float]:
    """Fit ``(a, b)`` of the sign-``sign`` family by the cross-entropy method.

    The score of a member is the mean over ``episodes`` of its return (or
    ``floor``, where that is higher: the other sign's return, so that a member
    counts only where it beats it), each divided by ``(delta / delta_ref)^2``
    so that large budgets do not swamp small ones. Each iteration samples
    ``population`` members around the mean (the first is the mean itself) and
    refits mean and spread to the best quarter (at least 2).

    Returns:
        The best member seen and its score.
    """
    floor = np.full(len(episodes), -np.inf) if floor is None else np.asarray(floor, float)
    mean, spread = np.array([-1.0, 0.0]), np.array([1.5, 3.0])
    best, best_score = None, -np.inf
    for _ in range(iterations):
        thetas = mean + spread * rng.standard_normal((population, 2))
        thetas[0] = mean
        scores = np.empty(population)
        for i, (a, b) in enumerate(thetas):
            member = FeedbackFamily(float(sign), float(a), float(b), r0)
            scores[i] = _mean_score(env, member, episodes, floor, delta_ref)
            if progress is not None:
                progress()
        top = int(np.argmax(scores))
        if scores[top] > best_score:
            best_score = float(scores[top])
            best = FeedbackFamily(float(sign), *map(float, thetas[top]), r0)
        elite = thetas[np.argsort(scores)[-max(2, population // 4) :]]
        mean, spread = elite.mean(0), np.maximum(elite.std(0), 0.05)
    return best, best_score


def teacher_labels(
    env: Any,
    members: Sequence[FeedbackFamily],
    episodes: Sequence[Episode],
    progress: Callable[[], None] | None = None,
) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
    """Run every member on every episode; keep the best member's steps per episode.

    Returns:
        ``(observations, actions, summary)``: float32 arrays of shape
        ``(steps, obs_dim)`` and ``(steps, rows)`` (pre-``tanh`` actions), and a
        summary with "episodes", "returns" (per member, per episode) and
        "chosen" (the index of the kept member per episode).
    """
    observations, actions, returns, chosen = [], [], [], []
    for ep in episodes:
        runs = [run_member(env, member, ep, record=True) for member in members]
        if progress is not None:
            progress()
        k = int(np.argmax([run[0] for run in runs]))
        observations += runs[k][1]
        actions += runs[k][2]
        returns.append([run[0] for run in runs])
        chosen.append(k)
    summary = {"episodes": len(episodes), "returns": returns, "chosen": chosen}
    return np.array(observations, np.float32), np.array(actions, np.float32), summary

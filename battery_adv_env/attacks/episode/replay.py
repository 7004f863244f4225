"""`ClosedLoopResult` and `ReplayAttack`: an episode attack's result, replayed through the env.

`ClosedLoopAttack` computes every window's perturbation of an episode up front
and returns a `ClosedLoopResult`; its `ClosedLoopResult.replay` hands them to
`ForecastAttack` step by step as an `Attack`, so the env itself (the real
dynamics, its clip, its cost) scores the attack.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from battery_adv_env.attacks.base import Attack, AttackResult, norm_of

__all__ = ["ClosedLoopResult", "ReplayAttack"]


class ReplayAttack(Attack):
    """Replays per-step perturbations on the windows of a known episode (for `ForecastAttack`).

    Each call finds the step whose state and true window match ``(x0, forecast)``
    (the expected next step first) and returns that step's perturbation; an
    observation of no step (e.g. the terminal one) gets none (status "unscripted").

    It holds no controller (`ForecastAttack` hands it whole windows; a window
    longer than the stored ones is matched and perturbed on its first rows).
    Its ``delta`` is the largest stored perturbation: use it with
    ``ForecastAttack(budget="window")``.

    Args:
        perturbations: shape ``(T, H, p)``.
        windows: the true windows, shape ``(T, H, p)``.
        states: the states each window is seen from, shape ``(T, n)``.
        norm: the budget's norm.

    Example:
        >>> import numpy as np
        >>> windows = np.arange(4.0).reshape(2, 2, 1)
        >>> replay = ReplayAttack(np.full((2, 2, 1), 0.5), windows, np.zeros((2, 1)))
        >>> replay.perturb([0.0], windows[1]).forecast.ravel().tolist()
        [2.5, 3.5]
        >>> replay.perturb([1.0], windows[1]).status  # no step is seen from state 1
        'unscripted'
    """

    def __init__(self, perturbations, windows, states, norm: str = "l2") -> None:
        d = np.array(perturbations, dtype=float)
        w = np.array(windows, dtype=float)
        sizes = [norm_of((w[t] + d[t]) - w[t], norm) for t in range(d.shape[0])]
        super().__init__(max(sizes, default=0.0), norm)
        self.perturbations, self.windows = d, w
        self.states = np.array(states, dtype=float).reshape(d.shape[0], -1)
        self._next = 0

    def _step(self, x0: np.ndarray, S: np.ndarray) -> int | None:
        T = self.perturbations.shape[0]
        for t in [self._next % T, *range(T)] if T else []:
            same = S.shape == self.windows[t].shape
            same = same and np.allclose(S, self.windows[t], rtol=1e-12, atol=1e-12)
            if same and np.allclose(x0, self.states[t], rtol=1e-9, atol=1e-9):
                return t
        return None

    def perturb(self, x0: Any, forecast: Any) -> AttackResult:
        """Return the window ``forecast`` plus the matching step's perturbation.

        A window longer than the stored ones is matched on its first ``H`` rows
        and perturbed there only.
        """
        S = self._forecast_2d(forecast, self.windows.shape[2])
        H = self.windows.shape[1]
        t = self._step(np.asarray(x0, dtype=float).reshape(-1), S[:H])
        d = np.zeros_like(S)
        if t is None:
            return self._finish(
                S, d, np.shape(forecast), None, np.nan, "unscripted", {"step": None}
            )
        self._next = t + 1
        d[:H] = self.perturbations[t]
        return self._finish(S, d, np.shape(forecast), None, np.nan, "ok", {"step": t})


@dataclass(frozen=True)
class ClosedLoopResult:
    """What `ClosedLoopAttack.perturb_episode` returns.

    Attributes:
        perturbations: ``d_t`` of every window, shape ``(T, H, p)``.
        target_before: the realised target of the clean episode.
        target_after: the realised target under the attack (>= ``target_before``).
        status: "ok" (the target rose), "zero_gradient" (no start had a
            gradient and none raised the target: ``d = 0``) or "no_increase"
            (no iterate beat the clean episode: ``d = 0``).
        windows: the true windows, shape ``(T, H, p)``.
        u: the applied actions under the attack, shape ``(T, m)``.
        x: the real states under the attack, shape ``(T + 1, n)``.
        sizes: ``||d_t||`` per window, shape ``(T,)``.
        delta: the budget.
        norm: its norm.
        budget: "window" or "episode".
        info: "iterations" (closed-loop rollouts), "history" (target of every
            iterate), "start" (the start of the best iterate), "plan_statuses".
    """

    perturbations: np.ndarray
    target_before: float
    target_after: float
    status: str
    windows: np.ndarray
    u: np.ndarray
    x: np.ndarray
    sizes: np.ndarray
    delta: float
    norm: str
    budget: str
    info: dict[str, Any] = field(default_factory=dict)

    def replay(self) -> ReplayAttack:
        """Return the `ReplayAttack` of this result, for ``ForecastAttack(budget="window")``."""
        return ReplayAttack(self.perturbations, self.windows, self.x[:-1], self.norm)

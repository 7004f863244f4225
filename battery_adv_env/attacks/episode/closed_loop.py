"""`ClosedLoopAttack`: the white-box attack on a whole receding-horizon episode.

Attacks built for one open-loop plan, transferred window by window
(``ForecastAttack(GradientAttack(...))``), spend their budget on the plan's
future, which a re-planning controller never applies. This attack chooses
every window's perturbation ``d_t`` together to maximise a REALISED episode
target ``h(u, x)``: the cost ``J`` of Eq. (2) of the applied actions on the
real demand, max applied ``u``, ``||u||_1``, the state violation or a callable.

It is optimal-control style: the plant is linear, so the exact gradient of
``h`` in all ``d_t`` is one adjoint pass through the closed loop, chaining each
re-plan's exact jacobians ``d u_t / d x_t`` and ``d u_t / d d_t`` through the
real dynamics (`battery_adv_env.attacks.episode.rollout`); PGD or Adam then ascend it
with the projection onto the budget after every step:

- ``budget="window"``: ``||d_t|| <= delta`` for every window (as
  ``ForecastAttack(budget="window")``);
- ``budget="episode"``: the perturbations of the episode together,
  ``(sum_t ||d_t||_2^2)^(1/2) <= delta`` (l2), ``sum_t ||d_t||_1 <= delta`` (l1),
  ``max_t ||d_t||_inf <= delta`` (linf), as ``ForecastAttack(budget="episode")``.

The ascent runs from several starts and keeps the best iterate: the
perturbations of `OnlineAttack` along its own closed loop (so the white-box
attack never ends below the online one), the step-0 gradient direction, the
two "aligned" points whose windows all move every applied action up (or all
down) the most (``+-delta Unit(d u_t / d d_t' 1)`` on the clean loop) and
``restarts`` seeded random points of the ball.
Non-smooth targets (max ``u``) use the subgradient at the argmax.

`ClosedLoopResult.replay` turns the result into an `Attack` that
`ForecastAttack` (budget "window") replays on the env step by step.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from battery_adv_env._validation import (
    check_nonnegative,
    check_positive_int,
    check_positive_real,
    check_seed_or_generator,
)
from battery_adv_env.attacks.base import (
    check_norm,
    norm_of,
    project,
    random_in_ball,
    steepest_unit,
)
from battery_adv_env.attacks.episode.online import OnlineAttack
from battery_adv_env.attacks.episode.replay import ClosedLoopResult
from battery_adv_env.attacks.episode.rollout import (
    check_closed_loop_controller,
    episode_gradient,
    episode_target,
    episode_windows,
    first_action,
    rollout,
)
from battery_adv_env.attacks.targets import controller_bounds

__all__ = [
    "ClosedLoopAttack",
]

_METHODS = ("pgd", "adam")
_BUDGETS = ("window", "episode")
#: A gradient counts as zero below this fraction of its chain-rule terms (as `GradientAttack`).
ZERO_RTOL = 1e-9
_ADAM_BETAS = (0.9, 0.999)


class ClosedLoopAttack:
    """White-box attack on a receding-horizon episode through the whole closed loop.

    Args:
        controller: the victim; ``first_action_jacobians`` (LQR, MPC, the RL
            controller) or a forecast jacobian (see `battery_adv_env.attacks.episode.rollout`).
        delta: the budget (>= 0, finite).
        target: "cost" (default), "max_u", "min_u", "l1_u", "state_violation",
            a pair ``(h, grad)`` or a callable ``h(u, x)``; see `episode_target`.
        norm: "l2" (default), "linf" or "l1".
        budget: "window" (``delta`` per window) or "episode" (see the module).
        method: "adam" (default) or "pgd".
        steps: ascent iterations per start.
        restarts: extra starts from seeded random points of the ball.
        step_size: the first step's length in the budget's norm (default
            ``delta``: the iterates move along the budget's sphere, where the
            maximisers of a convex target lie); the steps shrink along a cosine
            schedule to 0, so the iterates settle instead of circling a maximiser.
        seed: seed of the random starts.

    Raises:
        TypeError: naming ``controller`` if it cannot be differentiated, or on a
            wrong type for another argument.
        ValueError: on a negative or NaN ``delta``, an unknown norm, budget,
            method or target.

    Example:
        >>> import numpy as np
        >>> from battery_adv_env import InputDrivenSystem
        >>> from battery_adv_env.control import LQRController
        >>> ctrl = LQRController(InputDrivenSystem.paper(), horizon=4)
        >>> attack = ClosedLoopAttack(ctrl, 0.5, steps=5, seed=0)
        >>> res = attack.perturb_episode(1.0 + np.sin(np.arange(8.0)), 1.0, episode_length=5)
        >>> res.perturbations.shape, res.status, bool(res.target_after > res.target_before)
        ((5, 4, 1), 'ok', True)
        >>> bool(np.all(res.sizes <= 0.5))
        True
    """

    def __init__(
        self,
        controller: Any,
        delta: float,
        *,
        target: Any = "cost",
        norm: str = "l2",
        budget: str = "window",
        method: str = "adam",
        steps: int = 30,
        restarts: int = 0,
        step_size: float | None = None,
        seed: int | np.random.Generator | None = None,
    ) -> None:
        check_closed_loop_controller(controller)
        self.controller = controller
        self.delta = check_nonnegative(delta, "delta")
        self.norm = check_norm(norm)
        if budget not in _BUDGETS:
            raise ValueError(f"`budget` must be one of {_BUDGETS}, got {budget!r}")
        if method not in _METHODS:
            raise ValueError(f"`method` must be one of {_METHODS}, got {method!r}")
        self.budget, self.method = budget, method
        self.steps = check_positive_int(steps, "steps")
        if isinstance(restarts, bool) or not isinstance(restarts, (int, np.integer)):
            raise TypeError(f"`restarts` must be an integer, got {restarts!r}")
        if restarts < 0:
            raise ValueError(f"`restarts` must be >= 0, got {restarts!r}")
        self.restarts = int(restarts)
        self.step_size = None if step_size is None else check_positive_real(step_size, "step_size")
        self.rng = np.random.default_rng(check_seed_or_generator(seed, "seed"))
        self.target = episode_target(target, controller)
        self._target_spec = target

    def __repr__(self) -> str:
        return (
            f"ClosedLoopAttack(target={self.target.name!r}, delta={self.delta!r}, "
            f"norm={self.norm!r}, budget={self.budget!r}, method={self.method!r})"
        )

    def with_delta(self, delta: float) -> ClosedLoopAttack:
        """Return a shallow copy with budget ``delta``."""
        import copy

        other = copy.copy(self)
        other.delta = check_nonnegative(delta, "delta")
        return other

    # -- the episode ---------------------------------------------------------------------
    def _episode(self, demand: Any, x0: Any, episode_length: Any, u_min: Any, u_max: Any):
        ctrl = self.controller
        system = ctrl.system
        demand = system.check_series(demand, "demand")
        H = int(ctrl.horizon)
        T = demand.shape[0] if episode_length is None else episode_length
        T = check_positive_int(T, "episode_length")
        if T < H:
            raise ValueError(f"`episode_length` must be >= the controller's horizon {H}, got {T}")
        if demand.shape[0] < T:
            raise ValueError(
                f"`episode_length` must be <= the demand's length {demand.shape[0]}, got {T}"
            )
        x0 = np.ones(system.n) if x0 is None else system.check_x0(x0)
        box = controller_bounds(ctrl, H, system.n, system.m)
        lo = box["u_min"][0] if u_min is None else np.broadcast_to(u_min, (system.m,))
        hi = box["u_max"][0] if u_max is None else np.broadcast_to(u_max, (system.m,))
        windows = episode_windows(demand, T, H)
        return windows, demand[:T], x0, np.asarray(lo, float), np.asarray(hi, float)

    def perturb_episode(
        self,
        demand: Any,
        x0: Any = None,
        episode_length: int | None = None,
        *,
        u_min: Any = None,
        u_max: Any = None,
    ) -> ClosedLoopResult:
        """Return the attack on the episode driven by the real ``demand``.

        Args:
            demand: the real demand, shape ``(L,)`` or ``(L, p)``, ``L >= episode_length``
                (the windows past its end repeat its last value, as in `run_episode`).
            x0: the initial state, shape ``(n,)`` (default ones, the env's).
            episode_length: the steps ``T >= horizon`` (default ``L``).
            u_min: the env's lower power limit (default the controller's).
            u_max: the env's upper power limit (default the controller's).

        Returns:
            The `ClosedLoopResult`.

        Raises:
            ValueError: naming ``episode_length`` when it is shorter than the
                controller's horizon or longer than the demand; on a bad shape.
        """
        windows, real, x0, lo, hi = self._episode(demand, x0, episode_length, u_min, u_max)
        ctrl, system = self.controller, self.controller.system

        def evaluate(d: np.ndarray) -> tuple[float, np.ndarray | None, Any]:
            roll = rollout(ctrl, windows, real, x0, d, lo, hi)
            value, grad, scale = episode_gradient(self.target, system, roll)
            ok = scale > 0 and bool(np.all(np.isfinite(grad)))
            ok = ok and float(np.linalg.norm(grad)) > ZERO_RTOL * scale
            return value, grad.reshape(windows.shape) if ok else None, roll

        zero = np.zeros_like(windows)
        h0, g0, roll0 = evaluate(zero)
        info: dict[str, Any] = {"iterations": 1, "history": [h0], "gradients": int(g0 is not None)}
        best = (h0, zero, roll0, None)
        if self.delta > 0:
            starts = self._starts(g0, roll0, windows.shape)
            starts.insert(0, ("online", self._online_start(windows, real, x0, lo, hi)))
            for label, start in starts:
                best = self._ascend(evaluate, start, label, best, info)
        h, d, roll, label = best
        if label is not None:  # shrink against rounding past the budget, then score it again
            d = self._fit(windows, d)
            roll = rollout(ctrl, windows, real, x0, d, lo, hi)
            h = float(self.target.value(roll.u, roll.x))
            info["iterations"] += 1
        if label is None or h <= h0:
            status = "no_increase" if info["gradients"] else "zero_gradient"
            h, d, roll, label = h0, zero, roll0, None
        else:
            status = "ok"
        info["start"], info["plan_statuses"] = label, roll.statuses
        sizes = np.array(
            [norm_of((windows[t] + d[t]) - windows[t], self.norm) for t in range(len(d))]
        )
        return ClosedLoopResult(
            d, h0, h, status, windows, roll.u, roll.x, sizes, self.delta, self.norm,
            self.budget, info,
        )  # fmt: skip

    # -- starts, steps and projections ------------------------------------------------------
    def _starts(self, g0, roll0, shape) -> list[tuple[str, np.ndarray]]:
        starts = []
        if g0 is not None:
            starts.append(("gradient", self._to_ball(self._unit(g0))))
        push = roll0.du_dd.sum(axis=1).reshape(shape)  # d sum_i u_t,i / d d_t per window
        if np.any(push):
            aligned = self._to_ball(self._unit(push))
            starts += [("aligned+", aligned), ("aligned-", -aligned)]
        for k in range(self.restarts):
            starts.append((f"random{k}", self._random(shape)))
        return starts

    def _online_start(self, windows, real, x0, lo, hi) -> np.ndarray:
        """The perturbations `OnlineAttack` makes along its own closed loop (a feasible start).

        Each window gets the budget `ForecastAttack` would hand it: ``delta``, or
        for the episode budget its equal share (``delta / sqrt(T)`` for l2,
        ``delta / T`` for l1).
        """
        T = windows.shape[0]
        share = {"l2": self.delta / np.sqrt(T), "l1": self.delta / T, "linf": self.delta}
        delta = self.delta if self.budget == "window" else share[self.norm]
        ctrl, system = self.controller, self.controller.system
        online = OnlineAttack(ctrl, delta, target=self._target_spec, norm=self.norm,
                              u_min=lo, u_max=hi)  # fmt: skip
        d = np.zeros_like(windows)
        x = x0
        for t in range(T):
            d[t] = online.perturb(x, windows[t]).forecast - windows[t]
            u = np.clip(first_action(ctrl, x, windows[t] + d[t], t), lo, hi)
            x = system.A @ x + (u @ system.B.T + real[t] @ system.C.T)
        return self._fit(windows, d)

    def _unit(self, g: np.ndarray) -> np.ndarray:
        """Steepest-ascent unit point: per window (window budget) or of the whole episode."""
        if self.budget == "episode":
            return steepest_unit(g, self.norm)
        return np.stack([steepest_unit(g[t], self.norm) for t in range(g.shape[0])])

    def _to_ball(self, unit: np.ndarray) -> np.ndarray:
        """Scale unit directions onto the budget's sphere."""
        if self.budget == "window" or self.norm == "linf":
            return self.delta * unit
        size = norm_of(unit, self.norm)
        return unit * (self.delta / size) if size > 0 else unit

    def _project(self, d: np.ndarray) -> np.ndarray:
        if self.budget == "episode":
            return project(d, self.delta, self.norm)
        if self.norm == "l2":
            sizes = np.sqrt(np.sum(d * d, axis=(1, 2)))
            scale = np.where(sizes > self.delta, self.delta / np.maximum(sizes, 1e-300), 1.0)
            return d * scale[:, None, None]
        return np.stack([project(d[t], self.delta, self.norm) for t in range(d.shape[0])])

    def _random(self, shape: tuple[int, ...]) -> np.ndarray:
        if self.budget == "episode":
            return random_in_ball(self.rng, shape, self.delta, self.norm)
        return np.stack([random_in_ball(self.rng, shape[1:], self.delta, self.norm)
                         for _ in range(shape[0])])  # fmt: skip

    def _fit(self, windows: np.ndarray, d: np.ndarray) -> np.ndarray:
        """Shrink ``d`` until both ``d`` and the realised ``(W + d) - W`` meet the budget."""
        d = d.copy()
        for _ in range(40):
            diff = (windows + d) - windows
            if self.budget == "episode":
                size = max(norm_of(diff, self.norm), norm_of(d, self.norm))
                if size <= self.delta:
                    return d
                d *= (self.delta / size) * (1.0 - 1e-15)
                continue
            sizes = np.array(
                [max(norm_of(diff[t], self.norm), norm_of(d[t], self.norm)) for t in range(len(d))]
            )
            over = sizes > self.delta
            if not over.any():
                return d
            d[over] *= ((self.delta / sizes[over]) * (1.0 - 1e-15))[:, None, None]
        return np.zeros_like(d)  # pragma: no cover - rounding never needs this many rounds

    def _ascend(self, evaluate, d, label, best, info):
        """Run PGD / Adam from ``d``; return the best ``(h, d, rollout, start)`` so far."""
        step = self.step_size if self.step_size is not None else self.delta
        per = d[0].size if self.budget == "window" else d.size
        ones_norm = {"l2": np.sqrt(per), "linf": 1.0, "l1": float(per)}[self.norm]
        axes = (1, 2) if self.budget == "window" else (0, 1, 2)
        m1 = np.zeros_like(d)
        m2 = np.zeros((d.shape[0], 1, 1) if self.budget == "window" else (1, 1, 1))
        for k in range(self.steps + 1):
            size = 0.5 * step * (1.0 + np.cos(np.pi * k / self.steps))  # cosine decay to 0
            h, g, roll = evaluate(d)
            info["iterations"] += 1
            info["history"].append(h)
            if h > best[0]:
                best = (h, d, roll, label)
            if k == self.steps:
                break
            if g is None:
                d = self._random(d.shape)
                continue
            info["gradients"] += 1
            if self.method == "pgd":
                d = self._project(d + size * self._unit(g))
                continue
            # Adam with one second moment per budget block (a window, or the episode): the
            # step keeps the gradient's direction inside a block, where per-entry scaling
            # would spread the budget evenly over rows the first action barely reads
            b1, b2 = _ADAM_BETAS
            m1 = b1 * m1 + (1 - b1) * g
            m2 = b2 * m2 + (1 - b2) * np.mean(g * g, axis=axes, keepdims=True)
            mhat, vhat = m1 / (1 - b1 ** (k + 1)), m2 / (1 - b2 ** (k + 1))
            root = np.sqrt(vhat)
            a = mhat / (root + 1e-8 * root.max() + 1e-300)
            d = self._project(d + (size / ones_norm) * a)
        return best

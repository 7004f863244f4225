"""The closed loop of one episode, differentiated: the machinery of the closed-loop attacks.

In a receding-horizon episode the controller plans at every step ``t`` on the
window it observes, ``W_t + d_t`` (the true forecast window ``W_t`` of ``H``
rows plus the attack's perturbation), from the real state ``x_t``, and applies
its first action, clipped to the env's power limits:

``u_t = clip(pi(x_t, W_t + d_t), u_min, u_max)``,
``x_{t+1} = A x_t + B u_t + C S_t`` (``S_t`` the REAL demand).

`rollout` runs that loop exactly as `BatteryStorageEnv` does (same windows,
same floating-point operations) and records each step's jacobians
``d u_t / d x_t`` and ``d u_t / d d_t`` (zero in a coordinate the env clips).
`episode_gradient` is the adjoint (backward) pass: with ``lam_T = dh/dx_T``
and, for ``t = T-1 .. 0``, ``mu_t = dh/du_t + B' lam_{t+1}``,
``dh/dd_t = (d u_t / d d_t)' mu_t`` and
``lam_t = dh/dx_t + A' lam_{t+1} + (d u_t / d x_t)' mu_t``, it returns the
exact gradient of the realised target ``h(u, x)`` in every window's
perturbation, from one jacobian per step.

The controller protocol (duck-typed, so any layer can implement it):
``controller.first_action_jacobians(x0, forecast, *, time=0)`` returns a
`battery_adv_env.control.sensitivity.state.FirstActionJacobians` (the first
action, ``d u_0 / d x_0`` of shape ``(m, n)`` and ``d u_0 / d S_hat`` of shape
``(m, H p)``) from one solve. `LQRController` and `MPCController` implement it
exactly, the RL controller of ``agents/`` through torch autograd. A controller
with only a forecast jacobian (``jacobian`` or ``jacobian_with_plan``, e.g.
`CvxpyController`, the robust MPC) is differentiated in the state by the
identity ``d u / d x_0 = (d u / d S_hat_0) C^+ A``, exact when ``x_0`` enters
its problem only through the dynamics and ``C`` has full row rank.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from battery_adv_env.attacks.targets import TARGETS, Target, controller_bounds, make_target
from battery_adv_env.control.base import Controller
from battery_adv_env.control.sensitivity.state import FirstActionJacobians
from battery_adv_env.system import InputDrivenSystem

__all__ = [
    "EpisodeRollout",
    "check_closed_loop_controller",
    "episode_gradient",
    "episode_target",
    "episode_windows",
    "first_action",
    "first_action_jacobians",
    "rollout",
]


def check_closed_loop_controller(controller: Any) -> None:
    """Raise unless ``controller`` can be differentiated through the closed loop.

    Raises:
        TypeError: naming ``controller`` when it has no ``system`` / ``horizon``,
            or neither ``first_action_jacobians`` nor a forecast jacobian (with
            ``C`` of full row rank) to build one from.

    Example:
        >>> check_closed_loop_controller(object())
        Traceback (most recent call last):
        ...
        TypeError: `controller` must be a controller with system and horizon, got object
    """
    name = type(controller).__name__
    system = getattr(controller, "system", None)
    if not isinstance(system, InputDrivenSystem) or not hasattr(controller, "horizon"):
        raise TypeError(f"`controller` must be a controller with system and horizon, got {name}")
    if callable(getattr(controller, "first_action_jacobians", None)):
        return
    has_jac = callable(getattr(controller, "jacobian_with_plan", None)) or (
        callable(getattr(controller, "jacobian", None))
        and getattr(type(controller), "jacobian", None) is not Controller.jacobian
    )
    if not (has_jac and callable(getattr(controller, "plan", None))):
        raise TypeError(
            "`controller` must provide first_action_jacobians(x0, forecast, time=...) or a "
            f"forecast jacobian (jacobian / jacobian_with_plan) with plan, got {name}"
        )
    if np.linalg.matrix_rank(system.C) < system.n:
        raise TypeError(
            f"`controller` {name} has only a forecast jacobian and C of rank "
            f"{np.linalg.matrix_rank(system.C)} < n = {system.n}: its state jacobian is not "
            "determined (implement first_action_jacobians)"
        )


def first_action_jacobians(
    controller: Any, x: np.ndarray, window: np.ndarray, time: int = 0
) -> FirstActionJacobians:
    """Return the controller's first action and jacobians at ``(x, window)`` (see the module).

    Example:
        >>> import numpy as np
        >>> from battery_adv_env.control import LQRController
        >>> ctrl = LQRController(InputDrivenSystem.paper(), 3)
        >>> fa = first_action_jacobians(ctrl, np.ones(1), np.ones((3, 1)))
        >>> fa.state.shape, fa.forecast.shape
        ((1, 1), (1, 3))
    """
    own = getattr(controller, "first_action_jacobians", None)
    if callable(own):
        return own(x, window, time=time)
    both = getattr(controller, "jacobian_with_plan", None)
    if callable(both):
        plan, jac = both(x, window)
    else:
        plan, jac = controller.plan(x, window), controller.jacobian(x, window)
    system = controller.system
    m, p = system.m, system.p
    jac = np.asarray(jac, dtype=float)
    du_dc0 = jac[:m, :p] @ np.linalg.pinv(system.C)
    return FirstActionJacobians(
        np.array(plan.u[0], dtype=float), du_dc0 @ system.A, np.array(jac[:m]), plan.status
    )


def first_action(controller: Any, x: np.ndarray, window: np.ndarray, time: int = 0) -> np.ndarray:
    """Return the (unclipped) first action only: ``plan(x, window).u[0]`` or ``act`` of the obs."""
    if callable(getattr(controller, "plan", None)):
        return np.array(controller.plan(x, window).u[0], dtype=float)
    obs = {"state": x, "forecast": window, "time": np.array([time], dtype=np.int64)}
    return np.asarray(controller.act(obs), dtype=float).reshape(-1)


def episode_windows(demand: np.ndarray, episode_length: int, horizon: int) -> np.ndarray:
    """Return the true windows ``W_0 .. W_{T-1}``, shape ``(T, H, p)``, as the env builds them.

    The env's real demand is the first ``T + H - 1`` rows of ``demand`` (its
    last row repeated where ``demand`` is shorter); window ``t`` is rows
    ``t .. t + H - 1`` of it.

    Example:
        >>> import numpy as np
        >>> episode_windows(np.arange(4.0).reshape(4, 1), 3, 3)[:, :, 0].tolist()
        [[0.0, 1.0, 2.0], [1.0, 2.0, 3.0], [2.0, 3.0, 3.0]]
    """
    T, H = episode_length, horizon
    real = demand[: T + H - 1]
    if real.shape[0] < T + H - 1:
        real = np.concatenate([real, np.repeat(demand[-1:], T + H - 1 - real.shape[0], axis=0)])
    view = np.lib.stride_tricks.sliding_window_view(real, H, axis=0)  # (T, p, H)
    return np.ascontiguousarray(np.moveaxis(view, -1, 1)[:T])


@dataclass(frozen=True)
class EpisodeRollout:
    """One closed-loop episode and the jacobians of its applied actions.

    Attributes:
        u: the applied (clipped) actions, shape ``(T, m)``.
        x: the real states ``x_0 .. x_T``, shape ``(T + 1, n)``.
        du_dx: ``d u_t / d x_t``, shape ``(T, m, n)`` (zero rows where the env clips).
        du_dd: ``d u_t / d d_t``, shape ``(T, m, H p)`` (likewise).
        statuses: the plans' statuses.
    """

    u: np.ndarray
    x: np.ndarray
    du_dx: np.ndarray
    du_dd: np.ndarray
    statuses: tuple[str, ...]


def rollout(
    controller: Any,
    windows: np.ndarray,
    demand: np.ndarray,
    x0: np.ndarray,
    d: np.ndarray,
    u_min: np.ndarray,
    u_max: np.ndarray,
) -> EpisodeRollout:
    """Run the closed loop under the perturbations ``d`` (shape ``(T, H, p)``) with jacobians.

    Args:
        controller: the victim (see the module's protocol).
        windows: the true windows, shape ``(T, H, p)`` (`episode_windows`).
        demand: the real demand ``S_0 .. S_{T-1}``, shape ``(T, p)`` (at least).
        x0: the initial state, shape ``(n,)``.
        d: the perturbations, shape ``(T, H, p)``.
        u_min: the env's lower power limit, shape ``(m,)``.
        u_max: the env's upper power limit, shape ``(m,)``.

    Returns:
        The `EpisodeRollout`.

    Example:
        >>> import numpy as np
        >>> from battery_adv_env.control import LQRController
        >>> ctrl = LQRController(InputDrivenSystem.paper(), 2)
        >>> S = np.array([[1.0], [2.0], [1.5]])
        >>> W = episode_windows(S, 2, 2)
        >>> roll = rollout(ctrl, W, S, np.ones(1), np.zeros_like(W), -np.inf, np.inf)
        >>> value, grad, _ = episode_gradient(episode_target("cost", ctrl), ctrl.system, roll)
        >>> bool(np.isclose(value, ctrl.system.cost(roll.u, S[:2], 1.0))), grad.shape
        (True, (2, 2))
    """
    system = controller.system
    T, H, p = windows.shape
    n, m = system.n, system.m
    A, B, C = system.A, system.B, system.C
    x = np.empty((T + 1, n))
    x[0] = x0
    u = np.empty((T, m))
    du_dx = np.empty((T, m, n))
    du_dd = np.empty((T, m, H * p))
    statuses = []
    for t in range(T):
        fa = first_action_jacobians(controller, x[t], windows[t] + d[t], t)
        applied = np.clip(fa.u, u_min, u_max)
        keep = (applied == fa.u).astype(float)[:, None]
        du_dx[t] = np.asarray(fa.state, dtype=float).reshape(m, n) * keep
        du_dd[t] = np.asarray(fa.forecast, dtype=float).reshape(m, H * p) * keep
        u[t] = applied
        x[t + 1] = A @ x[t] + (applied @ B.T + demand[t] @ C.T)  # the env's own expression
        statuses.append(str(fa.status))
    return EpisodeRollout(u, x, du_dx, du_dd, tuple(statuses))


def episode_gradient(
    target: Target, system: InputDrivenSystem, roll: EpisodeRollout
) -> tuple[float, np.ndarray, float]:
    """Return ``(h, dh/dd, scale)``: the realised target, its gradient ``(T, H p)`` and a scale.

    The adjoint pass of the module docstring. ``scale`` is the size of the
    chain-rule terms (``sum_t ||d u_t / d d_t|| ||mu_t||``), against which a
    gradient counts as zero.
    """
    T, m, Hp = roll.du_dd.shape
    value = float(target.value(roll.u, roll.x))
    gu, gx = target.grad(roll.u, roll.x)
    gu = np.asarray(gu, dtype=float).reshape(T, m)
    gx = np.asarray(gx, dtype=float).reshape(T + 1, system.n)
    A, B = system.A, system.B
    lam = gx[T].copy()
    grad = np.empty((T, Hp))
    scale = 0.0
    for t in range(T - 1, -1, -1):
        mu = gu[t] + B.T @ lam
        grad[t] = roll.du_dd[t].T @ mu
        scale += float(np.linalg.norm(roll.du_dd[t]) * np.linalg.norm(mu))
        lam = gx[t] + A.T @ lam + roll.du_dx[t].T @ mu
    return value, grad, scale


@dataclass(frozen=True)
class _StateBounds:
    """The per-dimension state bounds ``state_violation`` scores an episode against."""

    x_min: np.ndarray
    x_max: np.ndarray
    horizon: int = 1


def _numeric_grad(
    u: np.ndarray, x: np.ndarray, h: Callable[[np.ndarray, np.ndarray], Any]
) -> tuple[np.ndarray, np.ndarray]:
    """Central differences of ``h(u, x)`` in every entry (step ``1e-6 max(1, |entry|)``)."""
    out = []
    for which in (0, 1):
        base = (u, x)[which]
        g = np.zeros_like(base, dtype=float)
        for idx in np.ndindex(base.shape):
            step = 1e-6 * max(1.0, abs(float(base[idx])))
            plus, minus = base.astype(float), base.astype(float)
            plus[idx] += step
            minus[idx] -= step
            args_p = (plus, x) if which == 0 else (u, plus)
            args_m = (minus, x) if which == 0 else (u, minus)
            g[idx] = (float(h(*args_p)) - float(h(*args_m))) / (2.0 * step)
        out.append(g)
    return out[0], out[1]


def episode_target(target: Any, controller: Any) -> Target:
    """Return the realised episode target ``h(u (T, m), x (T + 1, n))`` of a name or callable.

    Args:
        target: "cost" (``J`` of Eq. (2) of the applied actions on the real
            demand), "max_u", "min_u", "l1_u", "state_violation" (total
            violation of the controller's state bounds, their first row, by the
            real states ``x_1 .. x_T``), a pair ``(h, grad)`` (see `make_target`)
            or a callable ``h(u, x) -> float`` (its gradient by central differences).
        controller: the victim (its system; its state bounds for "state_violation").

    Raises:
        TypeError: if ``target`` is neither a name, a pair nor a callable.
        ValueError: naming ``target`` for an unknown name, or "state_violation"
            against a controller without state bounds.

    Example:
        >>> import numpy as np
        >>> from battery_adv_env import InputDrivenSystem
        >>> from battery_adv_env.control import LQRController
        >>> h = episode_target("l1_u", LQRController(InputDrivenSystem.paper(), 3))
        >>> h.value(np.array([[1.0], [-2.0]]), np.zeros((3, 1)))
        3.0
    """
    system = controller.system
    if isinstance(target, str):
        if target not in TARGETS:
            raise ValueError(f"`target` must be one of {TARGETS} or a callable, got {target!r}")
        if target != "state_violation":
            return make_target(target, system=system)
        b = controller_bounds(controller, int(controller.horizon), system.n, system.m)
        lo, hi = b["x_min"][0], b["x_max"][0]
        if not (np.isfinite(lo).any() or np.isfinite(hi).any()):
            raise ValueError(
                "`target` 'state_violation' needs a controller with state bounds, got "
                f"{type(controller).__name__} without x_min / x_max"
            )
        return make_target(target, system=system, controller=_StateBounds(lo, hi))
    if isinstance(target, tuple):
        return make_target(target, system=system)
    if callable(target):
        return Target(
            "custom",
            functools.partial(_call_float, h=target),
            functools.partial(_numeric_grad, h=target),
        )
    raise TypeError(
        f"`target` must be a name in {TARGETS}, a pair (h, grad) or a callable, "
        f"got {type(target).__name__}"
    )


def _call_float(u: np.ndarray, x: np.ndarray, h: Callable[[np.ndarray, np.ndarray], Any]) -> float:
    return float(h(u, x))

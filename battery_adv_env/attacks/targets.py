"""Attack targets ``h(u, x)`` and their (sub)gradients (paper Sec. III-C).

A target scores the plan ``u = u*(x0; S_hat)`` made from the tampered forecast
together with the REAL trajectory ``x`` (the rollout of ``u`` on the true
series ``S``, shape ``(T + 1, n)``). Its gradient in the forecast follows the
chain rule of Eq. (14):

``dh/dS_hat = J_u' (dh/du + M' dh/dx_{1..T})``, with ``J_u = d u*/d S_hat``
(the controller's `jacobian`) and ``M`` the lifted input matrix (the real
states depend on ``S_hat`` only through ``u``; ``x_0`` is fixed).

Non-smooth targets use the paper's subgradients (one-hot at the first
``argmax`` for a max, ``sign`` for an absolute value, an indicator for a
positive part). With ``smooth=tau`` the gradient (never the reported value)
comes from a smooth surrogate: ``tau log sum exp(u / tau)`` for a max,
``sqrt(z^2 + tau^2)`` for ``|z|`` and ``(z + sqrt(z^2 + tau^2)) / 2`` for
``max(z, 0)``.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from battery_adv_env._validation import as_real_array
from battery_adv_env.system import InputDrivenSystem

__all__ = [
    "TARGETS",
    "Target",
    "controller_bounds",
    "evaluate_target",
    "forecast_gradient",
    "make_target",
]

#: The named targets.
TARGETS = ("max_u", "min_u", "l1_u", "cost", "state_violation")

GradFn = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class Target:
    """A target ``h(u, x)`` with its (sub)gradient.

    Attributes:
        name: the target's name ("custom" for a user pair).
        value: ``h(u, x) -> float`` with ``u`` shape ``(T, m)``, ``x`` shape ``(T + 1, n)``.
        grad: ``(u, x) -> (dh/du (T, m), dh/dx (T + 1, n))``.
    """

    name: str
    value: Callable[[np.ndarray, np.ndarray], float]
    grad: GradFn


def _max_grad(z: np.ndarray, smooth: float | None) -> np.ndarray:
    """(Sub)gradient of ``max(z)`` over all entries: one-hot or a softmax."""
    flat = z.reshape(-1)
    if smooth is None:
        out = np.zeros_like(flat)
        out[int(np.argmax(flat))] = 1.0
    else:
        w = np.exp((flat - flat.max()) / smooth)
        out = w / w.sum()
    return out.reshape(z.shape)


def _abs_grad(z: np.ndarray, smooth: float | None) -> np.ndarray:
    return np.sign(z) if smooth is None else z / np.sqrt(z * z + smooth * smooth)


def _pos_grad(z: np.ndarray, smooth: float | None) -> np.ndarray:
    if smooth is None:
        return (z > 0).astype(float)
    return 0.5 * (1.0 + z / np.sqrt(z * z + smooth * smooth))


def controller_bounds(controller: Any, horizon: int, n: int, m: int) -> dict[str, Any]:
    """Return a controller's bounds broadcast to arrays (infinite where absent).

    Reads ``controller.bounds`` (with ``u_lo``, ``u_hi``, ``x_lo``, ``x_hi``,
    ``energy``, as `MPCController` holds them) when present, else the
    attributes ``u_min``, ``u_max``, ``x_min``, ``x_max`` and ``energy_budget``
    (scalars, per-dimension vectors or whole-horizon arrays; None or missing
    means unbounded).

    Returns:
        A dict with "u_min", "u_max" of shape ``(T, m)``, "x_min", "x_max" of
        shape ``(T, n)`` (the bounds on ``x_1 .. x_T``) and "energy_budget" (a
        float or None).
    """
    held = getattr(controller, "bounds", None)
    alias = {
        "u_min": "u_lo",
        "u_max": "u_hi",
        "x_min": "x_lo",
        "x_max": "x_hi",
        "energy_budget": "energy",
    }

    def read(name: str) -> Any:
        if held is not None and hasattr(held, alias[name]):
            return getattr(held, alias[name])
        return getattr(controller, name, None)

    def get(name: str, shape: tuple[int, int], fill: float) -> np.ndarray:
        val = read(name)
        if val is None:
            return np.full(shape, fill)
        arr = as_real_array(val, f"controller.{name}")
        if arr.ndim == 1 and arr.size == shape[0] * shape[1] and arr.size != shape[1]:
            arr = arr.reshape(shape)
        return np.array(np.broadcast_to(arr, shape), dtype=float)

    budget = read("energy_budget")
    return {
        "u_min": get("u_min", (horizon, m), -np.inf),
        "u_max": get("u_max", (horizon, m), np.inf),
        "x_min": get("x_min", (horizon, n), -np.inf),
        "x_max": get("x_max", (horizon, n), np.inf),
        "energy_budget": None if budget is None else float(budget),
    }


def make_target(
    target: Any,
    *,
    system: InputDrivenSystem,
    controller: Any = None,
    smooth: float | None = None,
) -> Target:
    """Return the `Target` for a name in `TARGETS` or a ``(h, grad)`` pair.

    Args:
        target: "max_u" (``max_t u_t``, over all entries when ``m > 1``),
            "min_u" (``max_t -u_t``), "l1_u" (``||u||_1``), "cost" (the true
            cost ``J(u; S, x0)`` of Eq. (2)), "state_violation" (total violation
            ``sum_{t=1..T} max(x_t - x_max, 0) + max(x_min - x_t, 0)`` of the
            controller's state bounds by the real trajectory), or a pair
            ``(h, grad)`` of callables ``h(u, x) -> float`` and
            ``grad(u, x) -> (dh/du (T, m), dh/dx (T + 1, n))``.
        system: the plant model (``Q`` and ``R`` for "cost").
        controller: the victim (its ``x_min`` / ``x_max`` for "state_violation").
        smooth: surrogate temperature for the gradient of non-smooth targets.

    Returns:
        The target.

    Raises:
        TypeError: if ``target`` is neither a string nor a pair of callables.
        ValueError: for an unknown name, or "state_violation" against a
            controller without state bounds.

    Example:
        >>> import numpy as np
        >>> from battery_adv_env import InputDrivenSystem
        >>> h = make_target("max_u", system=InputDrivenSystem.paper())
        >>> u, x = np.array([[1.0], [3.0], [2.0]]), np.zeros((4, 1))
        >>> h.value(u, x), h.grad(u, x)[0].ravel().tolist()
        (3.0, [0.0, 1.0, 0.0])
    """
    if isinstance(target, tuple):
        if len(target) != 2 or not all(callable(f) for f in target):
            raise TypeError(f"`target` pair must be two callables (h, grad), got {target!r}")
        h, grad = target
        return Target("custom", functools.partial(_float_of, h), grad)
    if not isinstance(target, str):
        raise TypeError(
            f"`target` must be a name in {TARGETS} or a pair (h, grad), got {type(target).__name__}"
        )
    if target in _SIMPLE:
        value, grad = _SIMPLE[target]
        return Target(target, value, functools.partial(grad, smooth=smooth))
    if target == "cost":
        Q, R = system.Q, system.R
        return Target(
            "cost",
            functools.partial(_cost_value, Q=Q, R=R),
            functools.partial(_cost_grad, Q=Q, R=R),
        )
    if target == "state_violation":
        T = getattr(controller, "horizon", 1)
        b = controller_bounds(controller, T, system.n, system.m) if controller is not None else None
        if b is None or not (np.isfinite(b["x_min"]).any() or np.isfinite(b["x_max"]).any()):
            raise ValueError(
                "`target` 'state_violation' needs a controller with state bounds "
                f"(x_min / x_max), got {type(controller).__name__}"
            )
        return Target(
            "state_violation",
            functools.partial(_violation_value, controller=controller, m=system.m),
            functools.partial(_violation_grad, controller=controller, m=system.m, smooth=smooth),
        )
    raise ValueError(f"`target` must be one of {TARGETS} or a pair (h, grad), got {target!r}")


# -- the targets' functions: module level, so a Target (and an attack) pickles ------------
def _float_of(h: Callable[[np.ndarray, np.ndarray], Any], u: np.ndarray, x: np.ndarray) -> float:
    return float(h(u, x))


def _max_u(u: np.ndarray, x: np.ndarray) -> float:
    return float(u.max())


def _max_u_grad(u: np.ndarray, x: np.ndarray, smooth: float | None) -> tuple:
    return _max_grad(u, smooth), np.zeros_like(x)


def _min_u(u: np.ndarray, x: np.ndarray) -> float:
    return float((-u).max())


def _min_u_grad(u: np.ndarray, x: np.ndarray, smooth: float | None) -> tuple:
    return -_max_grad(-u, smooth), np.zeros_like(x)


def _l1_u(u: np.ndarray, x: np.ndarray) -> float:
    return float(np.abs(u).sum())


def _l1_u_grad(u: np.ndarray, x: np.ndarray, smooth: float | None) -> tuple:
    return _abs_grad(u, smooth), np.zeros_like(x)


_SIMPLE = {
    "max_u": (_max_u, _max_u_grad),
    "min_u": (_min_u, _min_u_grad),
    "l1_u": (_l1_u, _l1_u_grad),
}


def _cost_value(u: np.ndarray, x: np.ndarray, Q: np.ndarray, R: np.ndarray) -> float:
    return float(np.einsum("ti,ij,tj->", x, Q, x) + np.einsum("ti,ij,tj->", u, R, u))


def _cost_grad(u: np.ndarray, x: np.ndarray, Q: np.ndarray, R: np.ndarray) -> tuple:
    return 2.0 * u @ R, 2.0 * x @ Q


def _state_bounds(controller: Any, x: np.ndarray, m: int) -> tuple[np.ndarray, np.ndarray]:
    b = controller_bounds(controller, x.shape[0] - 1, x.shape[1], m)
    return b["x_min"], b["x_max"]


def _violation_value(u: np.ndarray, x: np.ndarray, controller: Any, m: int) -> float:
    lo_, hi_ = _state_bounds(controller, x, m)
    xs = x[1:]
    return float(np.maximum(xs - hi_, 0.0).sum() + np.maximum(lo_ - xs, 0.0).sum())


def _violation_grad(
    u: np.ndarray, x: np.ndarray, controller: Any, m: int, smooth: float | None
) -> tuple[np.ndarray, np.ndarray]:
    lo_, hi_ = _state_bounds(controller, x, m)
    xs = x[1:]
    gx = np.zeros_like(x)
    with np.errstate(invalid="ignore"):
        up = np.where(np.isfinite(hi_), _pos_grad(xs - hi_, smooth), 0.0)
        down = np.where(np.isfinite(lo_), _pos_grad(lo_ - xs, smooth), 0.0)
    gx[1:] = up - down
    return np.zeros_like(u), gx


def forecast_gradient(
    target: Target,
    system: InputDrivenSystem,
    jacobian: np.ndarray,
    u: np.ndarray,
    x: np.ndarray,
) -> tuple[np.ndarray, float]:
    """Return ``dh/dS_hat`` (shape ``(T, p)``) by Eq. (14) and the scale of its terms.

    Args:
        target: the target.
        system: the plant model.
        jacobian: ``d u*/d S_hat``, shape ``(T m, T p)``.
        u: the plan, shape ``(T, m)``.
        x: the real trajectory, shape ``(T + 1, n)``.

    Returns:
        ``(grad, scale)``: the gradient and ``||J||_F (||dh/du|| + ||M' dh/dx||)``,
        a magnitude against which a gradient counts as zero.
    """
    T = u.shape[0]
    gu, gx = target.grad(u, x)
    gu = np.asarray(gu, dtype=float).reshape(-1)
    gx = np.asarray(gx, dtype=float).reshape(T + 1, -1)
    total = gu.copy()
    scale_x = 0.0
    if np.any(gx[1:]):
        via_x = system.lift(T).M.T @ gx[1:].reshape(-1)
        total += via_x
        scale_x = float(np.linalg.norm(via_x))
    grad = jacobian.T @ total
    scale = float(np.linalg.norm(jacobian)) * (float(np.linalg.norm(gu)) + scale_x)
    return grad.reshape(T, system.p), scale


def evaluate_target(
    target: Target,
    controller: Any,
    x0: np.ndarray,
    S: np.ndarray,
    S_hat: np.ndarray,
    plan: Any = None,
) -> tuple[float, Any, np.ndarray]:
    """Plan on ``S_hat`` (unless ``plan``, the controller's plan on ``S_hat``, is given).

    The plan is scored against the real series ``S``.

    Returns:
        ``(h, plan, x)``: the target value, the controller's `Plan` and the real
        trajectory (rollout of ``plan.u`` on ``S``, shape ``(T + 1, n)``).
    """
    if plan is None:
        plan = controller.plan(x0, S_hat)
    system = controller.system
    lifted = system.lift(plan.u.shape[0])
    x = np.empty((plan.u.shape[0] + 1, system.n))
    x[0] = x0
    # x_{1..T} = Phi x0 + M u + N S (two mat-vecs instead of a Python loop over t)
    x[1:] = (lifted.Phi @ x0 + lifted.M @ plan.u.reshape(-1) + lifted.N @ S.reshape(-1)).reshape(
        -1, system.n
    )
    return target.value(plan.u, x), plan, x

"""The adversary's action and observation maps, shared by `AdversaryEnv` and the learned attack.

`perturbation_from_action` turns an action in ``[-1, 1]^k`` into a forecast
perturbation inside the norm ball of radius ``delta``; `flat_observation` is the
flat observation layout. `agents.adversary.learned_registry.LearnedAttack` uses both, so
that a trained policy acts the same way inside and outside the env.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from battery_adv_env._validation import as_finite_array, check_nonnegative
from battery_adv_env.envs.adversary.basis import peak_direction

__all__ = [
    "ACTION_MAPS",
    "STRETCH_LIMIT",
    "check_action_map",
    "check_delta",
    "flat_observation",
    "perturbation_from_action",
]

#: How an action in ``[-1, 1]^k`` becomes a perturbation (see `perturbation_from_action`).
ACTION_MAPS = ("sphere", "ball", "peak", "stretch")
#: "stretch" clips the action to ``[-STRETCH_LIMIT, STRETCH_LIMIT]`` before ``atanh``
#: (one float32 ulp inside the box: ``atanh`` stays below 8.4).
STRETCH_LIMIT = 1.0 - float(np.finfo(np.float32).eps)

_ORD = {"l2": 2, "linf": np.inf, "l1": 1}
_EPS = float(np.finfo(float).eps)


def check_delta(delta: Any, *, positive: bool = False) -> float:
    """Return the budget ``delta`` as a float >= 0 (> 0 with ``positive=True``).

    Raises:
        TypeError: if ``delta`` is not a real number (a string included).
        ValueError: if it is negative, NaN, infinite, or 0 with ``positive=True``.

    Example:
        >>> check_delta(2)
        2.0
    """
    if isinstance(delta, (str, bytes)):
        raise TypeError(f"`delta` must be a real number, got {delta!r}")
    out = check_nonnegative(delta, "delta")
    if positive and out == 0:
        raise ValueError(f"`delta` must be > 0, got {delta!r}")
    return out


def check_action_map(action_map: Any) -> str:
    """Return ``action_map`` if it is one of `ACTION_MAPS`.

    Raises:
        ValueError: otherwise, echoing it.

    Example:
        >>> check_action_map("peak")
        'peak'
    """
    if action_map not in ACTION_MAPS:
        raise ValueError(f"`action_map` must be one of {ACTION_MAPS}, got {action_map!r}")
    return action_map


def perturbation_from_action(
    action: Any,
    delta: float,
    norm: str = "l2",
    *,
    action_map: str = "sphere",
    rows: int | None = None,
) -> np.ndarray:
    """Map an action in ``[-1, 1]^k`` to a perturbation of norm at most ``delta``.

    ``"sphere"`` (default): ``d = delta * a / ||a||`` (in the attack's norm), and ``d = 0``
    for ``a = 0``. Every point of the sphere ``||d|| = delta`` is reached (``a = u / ||u||_inf``
    gives ``delta * u`` for any unit ``u``; in particular ``a = v1 / ||v1||_inf`` gives
    Theorem 1's ``delta * v1``). The map is scale-free: only the direction of ``a`` matters,
    so a policy need not learn a magnitude, and SB3's clipping of actions to the box never
    wastes budget. The targets here grow with the perturbation's size (the LQR's cost
    increase ``d' Psi d`` is a convex quadratic, maximal on the sphere), so the full budget
    is the right choice.

    ``"ball"``: ``d = delta * min(1, ||a||_inf) * a / ||a||``: onto the whole ball (``a = (r /
    delta) u / ||u||_inf`` gives ``r u``), for targets whose best perturbation may lie inside it.

    ``"peak"``: ``d = delta * w / ||w||`` with ``w`` the bump of
    `battery_adv_env.envs.adversary.basis.peak_direction`: the action is a score per
    forecast entry, and the perturbation a localised push of the forecast around the
    highest score (``rows`` time steps, time-major).

    ``"stretch"``: the sphere map of ``u = atanh(a)`` (``a`` clipped to ``[-STRETCH_LIMIT,
    STRETCH_LIMIT]``): ``d = delta * u / ||u||``. It undoes a ``tanh`` squashing of the
    action, so a policy whose Gaussian lives before the ``tanh``
    (`agents.policies.SquashedGaussianPolicy`) reads as an unbounded Gaussian on the sphere
    map: its mean can grow along its direction (shrinking the direction's relative noise)
    without ever being clipped, so the ratios of its entries survive. Every point of the
    sphere is reached (``a = tanh(c u)`` gives ``delta * u`` for any unit ``u`` and ``c > 0``
    small enough that no entry reaches the limit).

    Args:
        action: the action, any shape (flattened for the norm), entries in ``[-1, 1]``
            (larger entries are clipped).
        delta: the budget, >= 0.
        norm: "l2", "linf" or "l1".
        action_map: "sphere", "ball", "peak" or "stretch".
        rows: the time steps of the action ("peak" only; default: every entry is one
            step, ``p = 1``).

    Returns:
        A new float64 array of the action's shape with ``||d|| <= delta``: the result never
        exceeds the budget (a rounding excess is shrunk away).

    Raises:
        TypeError: if ``action`` is not numeric or ``delta`` not a real number.
        ValueError: on a non-finite action, a negative budget, an unknown norm or map.

    Example:
        >>> import numpy as np
        >>> d = perturbation_from_action([0.3, -0.4], delta=2.0)
        >>> np.round(d, 12).tolist(), round(float(np.linalg.norm(d)), 12)
        ([1.2, -1.6], 2.0)
        >>> np.round(perturbation_from_action([0.3, -0.4], 2.0, "linf"), 12).tolist()
        [1.5, -2.0]
        >>> np.round(perturbation_from_action([0.3, -0.4], 2.0, action_map="ball"), 12).tolist()
        [0.48, -0.64]
        >>> d = perturbation_from_action([-1.0, 1.0, -1.0], 3.0, action_map="peak")
        >>> np.round(d / d.max(), 6).tolist(), round(float(np.linalg.norm(d)), 12)
        ([0.5, 1.0, 0.5], 3.0)
        >>> a = np.tanh([0.3, -0.4])
        >>> np.round(perturbation_from_action(a, 2.0, action_map="stretch"), 12).tolist()
        [1.2, -1.6]
    """
    a = np.clip(as_finite_array(action, "action"), -1.0, 1.0)
    delta = check_delta(delta)
    from battery_adv_env.attacks.base import check_norm  # (`import battery_adv_env` stays light)

    order = _ORD[check_norm(norm)]
    flat = _direction(a.reshape(-1), check_action_map(action_map), rows)
    peak = float(np.max(np.abs(flat))) if flat.size else 0.0
    if peak == 0.0 or delta == 0.0:
        return np.zeros_like(a)
    unit = flat / peak  # ||unit||_inf = 1: the norm below cannot underflow
    radius = delta * min(1.0, peak) if action_map == "ball" else delta
    d = unit * (radius / float(np.linalg.norm(unit, ord=order)))
    return _within_budget(d, delta, order).reshape(a.shape)


def _direction(flat: np.ndarray, action_map: str, rows: int | None) -> np.ndarray:
    """The flat action's direction to scale: "peak"'s bump, "stretch"'s ``atanh``, or itself."""
    if action_map == "peak" and flat.size:
        return peak_direction(flat, flat.size if rows is None else rows)
    if action_map == "stretch":
        return np.arctanh(np.clip(flat, -STRETCH_LIMIT, STRETCH_LIMIT))
    return flat


def _within_budget(d: np.ndarray, delta: float, order: float) -> np.ndarray:
    """Shrink a rounding excess of ``||d|| > delta`` away (at most a few ulps)."""
    for k in range(60):
        got = float(np.linalg.norm(d, ord=order))
        if got <= delta:
            break
        d = d * (delta / got) * (1.0 - _EPS * 2.0**k)
    return d


def flat_observation(
    state: Any,
    forecast: Any,
    time: float,
    episode_length: int,
    *,
    loc: float = 0.0,
    scale: float = 1.0,
    clip: float = 100.0,
) -> np.ndarray:
    """Return the adversary's flat float32 observation.

    Layout: ``[state / scale (n), (forecast - loc) / scale (H p, time-major),
    time / episode_length (1)]``, clipped to ``[-clip, clip]``.

    Args:
        state: the real state ``x_t``, shape ``(n,)``.
        forecast: the true forecast window, shape ``(H, p)`` (or ``(H,)``).
        time: the step ``t``.
        episode_length: ``T``.
        loc: subtracted from the forecast.
        scale: divides the state and the centred forecast (> 0).
        clip: bound of the returned entries (> 0).

    Returns:
        A new array of shape ``(n + H p + 1,)``, dtype float32.

    Example:
        >>> flat_observation([1.0], [[3.0], [5.0]], 1, 4, loc=1.0, scale=2.0).tolist()
        [0.5, 1.0, 2.0, 0.25]
    """
    x = as_finite_array(state, "state").reshape(-1)
    f = as_finite_array(forecast, "forecast").reshape(-1)
    out = np.concatenate([x / scale, (f - loc) / scale, [float(time) / float(episode_length)]])
    return np.clip(out, -clip, clip).astype(np.float32)

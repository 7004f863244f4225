"""The attack interface: `AttackResult`, `Attack`, norms and the projection onto a budget ball.

An attack maps an initial state ``x0`` and the true forecast ``S`` (shape
``(T, p)``) to a tampered forecast ``S_hat`` with ``||S_hat - S|| <= delta`` in
the attack's norm ("l2", "linf" or "l1"; whole-horizon vectors are stacked
time-major, so the norm is taken over all ``T p`` entries).
"""

from __future__ import annotations

import copy
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from battery_adv_env._validation import as_finite_array, check_nonnegative

__all__ = [
    "NORMS",
    "Attack",
    "AttackResult",
    "check_norm",
    "dual_norm",
    "norm_of",
    "project",
    "random_in_ball",
    "steepest_unit",
]

#: The supported perturbation norms.
NORMS = ("l2", "linf", "l1")

_ORD = {"l2": 2, "linf": np.inf, "l1": 1}
_DUAL = {"l2": "l2", "linf": "l1", "l1": "linf"}


def check_norm(norm: Any) -> str:
    """Return ``norm`` if it is one of `NORMS`.

    Raises:
        TypeError: if ``norm`` is not a string.
        ValueError: if ``norm`` is not "l2", "linf" or "l1".
    """
    if not isinstance(norm, str):
        raise TypeError(f"`norm` must be a string in {NORMS}, got {norm!r}")
    if norm not in _ORD:
        raise ValueError(f"`norm` must be one of {NORMS}, got {norm!r}")
    return norm


def dual_norm(norm: str) -> str:
    """Return the dual norm's name: l2 -> l2, linf -> l1, l1 -> linf."""
    return _DUAL[check_norm(norm)]


def norm_of(d: Any, norm: str) -> float:
    """Return the norm of ``d`` (any shape, flattened) in ``norm``."""
    flat = np.asarray(d, dtype=float).reshape(-1)
    if flat.size == 0:
        return 0.0
    return float(np.linalg.norm(flat, ord=_ORD[check_norm(norm)]))


def steepest_unit(g: Any, norm: str) -> np.ndarray:
    """Return the unit-ball point ``argmax_{||d|| <= 1} g'd`` (the paper's ``Unit``).

    l2: ``g / ||g||_2``; linf: ``sign(g)``; l1: the vertex ``sign(g_i) e_i`` at
    ``i = argmax |g_i|`` (the first on ties). A zero ``g`` gives zeros.

    Args:
        g: the ascent direction, any shape.
        norm: "l2", "linf" or "l1".

    Returns:
        An array of the shape of ``g`` with norm 1 (or 0 when ``g == 0``).

    Example:
        >>> steepest_unit([3.0, -4.0], "l2").tolist()
        [0.6, -0.8]
        >>> steepest_unit([3.0, -4.0], "l1").tolist()
        [0.0, -1.0]
    """
    arr = np.asarray(g, dtype=float)
    flat = arr.reshape(-1)
    out = np.zeros_like(flat)
    norm = check_norm(norm)
    if norm == "l2":
        size = np.linalg.norm(flat)
        if size > 0:
            out = flat / size
    elif norm == "linf":
        out = np.sign(flat)
    else:
        i = int(np.argmax(np.abs(flat))) if flat.size else 0
        if flat.size and flat[i] != 0:
            out[i] = np.sign(flat[i])
    return out.reshape(arr.shape)


def project(d: Any, delta: float, norm: str) -> np.ndarray:
    """Return the Euclidean projection of the perturbation ``d`` onto ``{||d|| <= delta}``.

    l2 rescales, linf clips, l1 uses the sort algorithm of Duchi et al. (2008)
    ("Efficient projections onto the l1-ball", O(k log k)).

    Args:
        d: the perturbation, any shape (flattened for the norm).
        delta: the radius, >= 0.
        norm: "l2", "linf" or "l1".

    Returns:
        A new array of the shape of ``d``.

    Raises:
        ValueError: if ``delta`` is negative or ``d`` is not finite.

    Example:
        >>> project([6.0, 8.0], 5.0, "l2").tolist()
        [3.0, 4.0]
        >>> project([3.0, -1.0, 0.5], 3.0, "l1").tolist()
        [2.5, -0.5, 0.0]
    """
    arr = as_finite_array(d, "d")
    delta = _check_delta(delta)
    norm = check_norm(norm)
    flat = arr.reshape(-1)
    if norm == "l2":
        size = np.linalg.norm(flat)
        out = flat * (delta / size) if size > delta else flat.copy()
    elif norm == "linf":
        out = np.clip(flat, -delta, delta)
    else:
        mags = np.abs(flat)
        if mags.sum() <= delta:
            out = flat.copy()
        elif delta == 0:
            out = np.zeros_like(flat)
        else:
            mu = np.sort(mags)[::-1]
            cssv = np.cumsum(mu) - delta
            idx = np.arange(1, mu.size + 1)
            positive = np.nonzero(mu - cssv / idx > 0)[0]
            rho = int(positive[-1]) if positive.size else 0  # empty only when delta underflows
            theta = cssv[rho] / (rho + 1.0)
            out = np.sign(flat) * np.maximum(mags - theta, 0.0)
    return out.reshape(arr.shape)


def random_in_ball(
    rng: np.random.Generator, shape: tuple[int, ...], delta: float, norm: str
) -> np.ndarray:
    """Return a random point of the ``delta``-ball: a Gaussian direction at a uniform radius."""
    z = rng.standard_normal(shape)
    size = norm_of(z, norm)
    if size == 0:
        return np.zeros(shape)
    return z * (delta * rng.uniform() / size)


def _check_delta(delta: Any) -> float:
    if isinstance(delta, (str, bytes)):
        raise TypeError(f"`delta` must be a real number, got {delta!r}")
    return check_nonnegative(delta, "delta")


@dataclass(frozen=True)
class AttackResult:
    """What an attack returns.

    Attributes:
        forecast: the tampered forecast ``S_hat``, a new array of the input
            forecast's shape.
        norm: "l2", "linf" or "l1".
        size: ``||S_hat - S||`` in ``norm`` (the budget actually used), at most
            ``delta`` (up to 1e-12 relative).
        delta: the budget.
        target_before: the attack's target at ``S`` (NaN when it has none).
        target_after: the target at ``S_hat``.
        status: "ok"; "zero_gradient" (a one-step attack found a zero gradient
            and returned ``S``: the paper's limitation, III-C); "heuristic" (no
            optimality claim); "succeeded" / "failed" (infeasibility attack).
        info: extra details, e.g. "guaranteed_increase", "iterations", "history".
    """

    forecast: np.ndarray
    norm: str
    size: float
    delta: float
    target_before: float
    target_after: float
    status: str
    info: dict[str, Any] = field(default_factory=dict)


class Attack(ABC):
    """Base class of the forecast attacks.

    Args:
        delta: the budget, ``||S_hat - S|| <= delta`` (>= 0, finite).
        norm: "l2" (default), "linf" or "l1".

    Attributes:
        controller: the victim controller a white-box attack holds (None when
            the attack needs none).

    Raises:
        TypeError: if ``delta`` is not a real number or ``norm`` not a string.
        ValueError: if ``delta`` is negative or not finite, or ``norm`` unknown.
    """

    controller: Any = None

    def __init__(self, delta: float, norm: str = "l2") -> None:
        self.delta = _check_delta(delta)
        self.norm = check_norm(norm)

    @abstractmethod
    def perturb(self, x0: Any, forecast: Any) -> AttackResult:
        """Return the attack on the forecast (shape ``(T, p)``, 1-D when ``p == 1``) from ``x0``."""

    def with_delta(self, delta: float) -> Attack:
        """Return a shallow copy with budget ``delta`` (sharing controller and random generator)."""
        other = copy.copy(self)
        other.delta = _check_delta(delta)
        return other

    def __repr__(self) -> str:
        return f"{type(self).__name__}(delta={self.delta!r}, norm={self.norm!r})"

    # -- helpers for subclasses ------------------------------------------------------
    @staticmethod
    def _forecast_2d(forecast: Any, p: int | None, horizon: int | None = None) -> np.ndarray:
        """Return ``forecast`` as a new finite ``(T, p)`` array (``p`` free when None)."""
        arr = as_finite_array(forecast, "forecast")
        if arr.ndim == 1:
            if p is None or p == 1:
                arr = arr.reshape(-1, 1)
            elif arr.size % p == 0:
                arr = arr.reshape(-1, p)
        if arr.ndim != 2 or (p is not None and arr.shape[1] != p) or arr.shape[0] == 0:
            want = f"(T, {p})" if p is not None else "(T, p)"
            raise ValueError(f"`forecast` must have shape {want}, got shape {np.shape(forecast)}")
        if horizon is not None and arr.shape[0] != horizon:
            raise ValueError(
                f"`forecast` must have {horizon} time steps (the controller's horizon), "
                f"got shape {np.shape(forecast)}"
            )
        return arr

    def _finish(
        self,
        S: np.ndarray,
        d: np.ndarray,
        shape: tuple[int, ...],
        target: Any,
        target_before: float,
        status: str,
        info: dict[str, Any],
        delta: float | None = None,
    ) -> AttackResult:
        """Build the result for ``S_hat = S + d``, shrinking ``d`` against rounding past the budget.

        ``target`` is a callable ``S_hat (T, p) -> float`` or None (NaN values).
        """
        delta = self.delta if delta is None else delta
        d = np.asarray(d, dtype=float).reshape(S.shape)
        S_hat = S + d
        size = norm_of(S_hat - S, self.norm)
        for k in range(40):
            if size <= delta:
                break
            d = d * (delta / size) * (1.0 - 2.0**-52 * 2.0**k)
            S_hat = S + d
            size = norm_of(S_hat - S, self.norm)
        else:  # pragma: no cover - rounding never needs this many rounds
            S_hat, size = S.copy(), 0.0
        after = float(target(S_hat)) if target is not None else float("nan")
        return AttackResult(
            forecast=S_hat.reshape(shape),
            norm=self.norm,
            size=size,
            delta=delta,
            target_before=float(target_before),
            target_after=after,
            status=status,
            info=info,
        )

"""`certify`: guaranteed bounds, without search, on what any bounded forecast attack can do.

For a victim planning ``u*(S_hat)`` on the tampered forecast ``S_hat = S + d``
and the true series ``S``, `certify` bounds over every ``||d|| <= delta``:

- ``cost``: ``J(u*(S + d), S) - J(u*(S), S)`` (realised cost increase);
- ``max_u``: ``max u*(S + d) - max u*(S)`` (largest input entry);
- ``l1_u``: ``||u*(S + d)||_1 - ||u*(S)||_1``.

Derivations (``K``, ``L``, ``Psi = L' K^-1 L`` of `LiftedSystem`,
``rho^2 = max_{||d|| <= delta} d' Psi d``: ``delta^2 lambda1`` for "l2" and
``delta^2 max_i Psi_ii`` for "l1", both exact, and ``delta^2 min(T p lambda1,
sum |Psi_ij|)`` for "linf", a bound):

LQR. ``u*(S + d) = u*(S) + G d`` with ``G = -K^-1 L``; ``J(., S)`` is a
quadratic with Hessian ``2 K`` minimised at ``u*(S)``, so the increase is
``d' G' K G d = d' Psi d``: the bound ``rho^2`` is attained (Theorem 1 of the
paper for "l2"). ``max_u``: ``max_i (u*_i + delta ||G_i||_*) - max u*`` with
``||.||_*`` the dual norm, attained. ``l1_u``: ``<= max ||G d||_1``, bounded by
``delta sum_i ||G_i||_*`` (and ``delta sqrt(T m) ||G||_2`` for "l2").

Box / energy MPC (no state bounds). ``J(u, S) = ||u - w(S)||_K^2 + c(S)`` with
``w(S) = -K^-1 k(x0, S)``, so ``u*(S)`` is the ``K``-metric projection of
``w(S)`` on the fixed convex set ``U`` (box and budget do not depend on ``S``).
Projections are nonexpansive: with ``D = u*(S + d) - u*(S)``,
``||D||_K <= ||w(S + d) - w(S)||_K = sqrt(d' Psi d) <= rho``. Then
``J(u* + D, S) - J(u*, S) = D' K D + 2 (K (u* - w))' D
<= rho^2 + 2 rho ||u* - w||_K`` (Cauchy-Schwarz in the ``K`` metric); it is
Theorem 1's ``rho^2`` when no constraint binds. ``|D_i| <= rho sqrt((K^-1)_ii)``
gives ``max_u``, ``||D||_1 <= rho min(sum_i sqrt((K^-1)_ii), sqrt(T m /
lambda_min(K)))`` gives ``l1_u``; both are also capped by the box and the
budget. With state bounds the feasible set moves with ``S`` and the
projection argument fails: `certify` raises for such an MPC.

Robust MPC of radius ``delta_c``. Let ``r`` be an l2 radius of the attack
ball (``delta`` for "l2" and "l1", ``delta sqrt(T p)`` for "linf") with
``r <= delta_c``; the true ``S`` lies within ``delta_c`` of ``S + d``, so
``J(u_rob(S + d), S) <= WC_{delta_c}(S + d)``, the robust optimum at ``S + d``;
every plan robust to the ball of radius ``delta_c + r`` around ``S`` is
feasible for, and covers, the ball of radius ``delta_c`` around ``S + d``, so
``WC_{delta_c}(S + d) <= V_{delta_c + r}(S)``, the robust value at ``S`` with the
larger radius (one robust solve). ``cost = V_{delta_c + r}(S) - J(u_rob(S), S)``.
``max_u`` and ``l1_u`` are the box / budget caps.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from battery_adv_env._validation import check_nonnegative
from battery_adv_env.control.lqr import LQRController
from battery_adv_env.control.mpc.controller import MPCController
from battery_adv_env.defenses.robust.controller import RobustMPCController

__all__ = ["Certificate", "certify"]

_NORMS = ("l2", "linf", "l1")
_DUAL = {"l2": 2, "linf": 1, "l1": np.inf}


@dataclass(frozen=True)
class Certificate:
    """Guaranteed upper bounds on the increases an attack within the budget can cause.

    Attributes:
        cost: bound on ``J(u*(S + d), S) - J(u*(S), S)``.
        max_u: bound on ``max u*(S + d) - max u*(S)``.
        l1_u: bound on ``||u*(S + d)||_1 - ||u*(S)||_1``.
        method: how the bounds were obtained (and whether ``cost`` is exact).
    """

    cost: float
    max_u: float
    l1_u: float
    method: str

    def __post_init__(self) -> None:
        for name in ("cost", "max_u", "l1_u"):
            object.__setattr__(self, name, float(getattr(self, name)))


def _check_norm(norm: Any) -> str:
    if not isinstance(norm, str):
        raise TypeError(f"`norm` must be a string, got {norm!r}")
    if norm not in _NORMS:
        raise ValueError(f"`norm` must be one of {_NORMS}, got {norm!r}")
    return norm


def _rho2(psi: np.ndarray, lam1: float, delta: float, norm: str) -> tuple[float, bool]:
    """Return ``(max_{||d|| <= delta} d' Psi d or a bound, exact?)``."""
    if norm == "l2":
        return delta**2 * max(lam1, 0.0), True
    if norm == "l1":
        return delta**2 * float(np.max(np.diag(psi))), True
    return delta**2 * min(psi.shape[0] * lam1, float(np.abs(psi).sum())), False


def _caps(lo: np.ndarray, hi: np.ndarray, energy: float | None) -> tuple[float, float]:
    """Return the largest ``max u`` and ``||u||_1`` the box and budget allow."""
    max_cap = float(np.max(hi))
    l1_cap = float(np.sum(np.maximum(np.abs(lo), np.abs(hi))))
    if energy is not None:
        max_cap, l1_cap = min(max_cap, energy), min(l1_cap, energy)
    return max_cap, l1_cap


def _certify_lqr(ctrl, x0, S, delta, norm) -> Certificate:
    lifted = ctrl.system.lift(ctrl.horizon)
    lam1, _ = lifted.dominant_eig()
    rho2, exact = _rho2(np.asarray(lifted.Psi), lam1, delta, norm)
    u = ctrl.plan(x0, S).u.reshape(-1)
    G = -lifted.solve_K(np.asarray(lifted.L))
    rows = np.linalg.norm(G, ord=_DUAL[norm], axis=1)
    max_u = float(np.max(u + delta * rows) - np.max(u))
    l1 = delta * float(rows.sum())
    if norm == "l2":
        l1 = min(l1, delta * np.sqrt(u.size) * float(np.linalg.norm(G, 2)))
    what = "LQR: Theorem 1, exact" if exact else "LQR: bound on max d' Psi d over the linf ball"
    return Certificate(rho2, max(max_u, 0.0), l1, what)


def _certify_mpc(ctrl: MPCController, x0, S, delta, norm) -> Certificate:
    b = ctrl.bounds
    if b.has_state:
        raise ValueError(
            "`controller` must not have state bounds: the certificate of an MPC rests on "
            "a feasible set that does not depend on the forecast (box and energy budget "
            "only), got an MPCController with finite x_min / x_max"
        )
    plan = ctrl.plan(x0, S)
    if plan.status != "optimal":
        raise ValueError(
            f"`controller` must plan optimally on `forecast` to be certified, got status "
            f"{plan.status!r}"
        )
    lifted = ctrl.system.lift(ctrl.horizon)
    lam1, _ = lifted.dominant_eig()
    rho2, _ = _rho2(np.asarray(lifted.Psi), lam1, delta, norm)
    rho = np.sqrt(rho2)
    u = plan.u.reshape(-1)
    w = -lifted.solve_K(lifted.k(x0, S.reshape(-1)))
    gap = float(np.sqrt(max((u - w) @ (np.asarray(lifted.K) @ (u - w)), 0.0)))
    kinv_diag = np.diag(lifted.solve_K(np.eye(u.size)))
    sq = np.sqrt(np.maximum(kinv_diag, 0.0))
    lo, hi = b.u_lo.reshape(-1), b.u_hi.reshape(-1)
    max_cap, l1_cap = _caps(lo, hi, b.energy)
    max_u = min(float(np.max(np.minimum(hi, u + rho * sq))), max_cap) - float(np.max(u))
    lam_min = float(np.linalg.eigvalsh(np.asarray(lifted.K))[0])
    l1 = rho * min(float(sq.sum()), float(np.sqrt(u.size / lam_min)))
    l1 = min(l1, l1_cap - float(np.abs(u).sum()))
    return Certificate(
        rho2 + 2.0 * rho * gap,
        max(max_u, 0.0),
        max(l1, 0.0),
        "MPC: nonexpansive K-metric projection (box / energy)",
    )


def _certify_robust(ctrl: RobustMPCController, x0, S, delta, norm) -> Certificate:
    r = delta * np.sqrt(S.size) if norm == "linf" else delta
    if r > ctrl.delta * (1.0 + 1e-12):
        raise ValueError(
            f"`delta` must be at most the robust controller's radius {ctrl.delta!r} "
            f"(as an l2 radius; {norm} budget {delta!r} is an l2 radius {r!r})"
        )
    b = ctrl.bounds
    plan = ctrl.plan(x0, S)
    u = plan.u.reshape(-1)
    base = ctrl.system.cost(plan.u, S, x0)
    big = RobustMPCController(
        ctrl.system, ctrl.horizon, ctrl.delta + r, constraints=ctrl.constraints, method=ctrl.method
    )
    wide = big.plan(x0, S)
    cost = np.inf if wide.status == "infeasible" else wide.info["worst_case_cost"] - base
    max_cap, l1_cap = _caps(b.u_lo.reshape(-1), b.u_hi.reshape(-1), b.energy)
    return Certificate(
        float(max(cost, 0.0)),
        max(max_cap - float(np.max(u)), 0.0),
        max(l1_cap - float(np.abs(u).sum()), 0.0),
        f"robust MPC: worst case over the l2 ball of radius {ctrl.delta + r:.6g}",
    )


def certify(controller: Any, x0: Any, forecast: Any, delta: Any, norm: str = "l2") -> Certificate:
    """Return guaranteed bounds on the damage of every attack with ``||d|| <= delta``.

    See the module docstring for the quantities and their proofs.

    Args:
        controller: an `LQRController`, an `MPCController` without state bounds
            or a `RobustMPCController` (whose radius must cover ``delta``).
        x0: initial state, shape ``(n,)``.
        forecast: the true series ``S``, shape ``(T, p)`` (1-D when ``p == 1``).
        delta: the attack budget (>= 0).
        norm: "l2", "linf" or "l1" (the attack's norm over the stacked horizon).

    Returns:
        The `Certificate`.

    Raises:
        TypeError: if ``controller`` is of a type `certify` does not know, or
            ``delta`` / ``norm`` has a wrong type.
        ValueError: on a negative / NaN / infinite ``delta``, an unknown ``norm``,
            a wrong shape of ``x0`` / ``forecast``, an MPC with state bounds or
            a non-optimal plan, or a budget beyond a robust controller's radius.

    Example:
        >>> import numpy as np
        >>> from battery_adv_env import InputDrivenSystem
        >>> from battery_adv_env.control import LQRController
        >>> from battery_adv_env.defenses import certify
        >>> system = InputDrivenSystem.paper()
        >>> ctrl = LQRController(system, 12)
        >>> cert = certify(ctrl, 1.0, np.ones(12), delta=0.5)
        >>> lam1, _ = system.dominant_eig(12)
        >>> bool(np.isclose(cert.cost, 0.25 * lam1)), cert.method
        (True, 'LQR: Theorem 1, exact')
    """
    delta = check_nonnegative(delta, "delta")
    norm = _check_norm(norm)
    kind: Callable[..., Certificate]
    if isinstance(controller, RobustMPCController):
        kind = _certify_robust
    elif type(controller) is MPCController:
        kind = _certify_mpc
    elif type(controller) is LQRController:
        kind = _certify_lqr
    else:
        raise TypeError(
            "`controller` must be an LQRController, an MPCController or a "
            f"RobustMPCController, got {type(controller).__name__}"
        )
    x0 = controller.system.check_x0(x0)
    S = controller.system.check_series(forecast, "forecast", horizon=controller.horizon)
    return kind(controller, x0, S, delta, norm)

"""`InfeasibilityAttack`: push an MPC with state bounds into infeasibility.

The MPC predicts ``x_{1..T} = Phi x0 + M u + N S_hat`` and requires
``x_min <= x_t <= x_max`` for admissible actions ``u`` (the box
``u_min <= u <= u_max`` and, when given, the energy budget
``||u||_1 <= energy_budget``). For one predicted-state constraint ``i``, say
``(x_t)_j <= (x_max)_j``, the least violation that any admissible ``u`` can
achieve is

``v_i(S_hat) = (Phi x0)_i - (x_max)_i + min_{u admissible} M_i u + N_i S_hat``,

affine in ``S_hat`` (a lower bound ``x_min`` gives the same with ``-M_i``,
``-N_i``). The inner minimum has a closed form: over the box it is
``sum_j min(M_ij lo_j, M_ij hi_j)``; with the energy budget it is a fractional
knapsack (start at the admissible point nearest to 0 and spend the remaining
budget on the coordinates with the largest ``|M_ij|``, each unit of movement
costing one unit of budget). Over the ball ``||S_hat - S|| <= delta``,
``v_i`` peaks at ``v_i(S) + delta ||N_i||_*`` (dual norm) for
``S_hat = S + delta Unit(N_i)``. The attack takes the constraint with the
largest peak; if it is positive, no admissible ``u`` meets that constraint and
the plan is certified infeasible.

This is sound but not complete: a forecast can make the constraints
infeasible only jointly (no single one is violated for every ``u``); the
attack then reports "failed" unless the controller's own plan says
"infeasible".
"""

from __future__ import annotations

from typing import Any

import numpy as np

from battery_adv_env.attacks.base import Attack, AttackResult, dual_norm, norm_of, steepest_unit
from battery_adv_env.attacks.targets import controller_bounds

__all__ = ["InfeasibilityAttack", "least_violations"]


def _min_linear(G: np.ndarray, lo: np.ndarray, hi: np.ndarray, budget: float | None) -> np.ndarray:
    """Return ``min_u G_i u`` over ``lo <= u <= hi`` (and ``||u||_1 <= budget``) for each row ``i``.

    ``-inf`` where the minimum is unbounded; ``+inf`` for every row where the
    admissible set is empty.
    """
    if budget is None:
        with np.errstate(invalid="ignore"):
            terms = np.where(G > 0, G * lo, np.where(G < 0, G * hi, 0.0))
        return terms.sum(axis=1)
    u0 = np.clip(0.0, lo, hi)
    spare = budget - float(np.abs(u0).sum())
    if spare < -1e-12 * max(1.0, budget):
        return np.full(G.shape[0], np.inf)
    spare = max(spare, 0.0)
    base = G @ u0
    # capacity of each coordinate in its improving direction (-sign G_ij), capped by the spare
    with np.errstate(invalid="ignore"):
        cap = np.where(G > 0, u0 - lo, np.where(G < 0, hi - u0, 0.0))
    cap = np.minimum(cap, spare)
    mag = np.abs(G)
    order = np.argsort(-mag, axis=1, kind="stable")
    mag_s = np.take_along_axis(mag, order, axis=1)
    cap_s = np.take_along_axis(cap, order, axis=1)
    used_before = np.cumsum(cap_s, axis=1) - cap_s
    amount = np.clip(spare - used_before, 0.0, cap_s)
    return base - (mag_s * amount).sum(axis=1)


def _constraint_rows(
    controller: Any, x0: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, list, dict]:
    """Return ``(c_free, G, H, labels, bounds)``: violation i is ``c_free_i + G_i u + H_i S``."""
    system, T = controller.system, controller.horizon
    b = controller_bounds(controller, T, system.n, system.m)
    lifted = system.lift(T)
    free = lifted.Phi @ x0
    hi_x, lo_x = b["x_max"].reshape(-1), b["x_min"].reshape(-1)
    up = np.nonzero(np.isfinite(hi_x))[0]
    down = np.nonzero(np.isfinite(lo_x))[0]
    G = np.vstack([lifted.M[up], -lifted.M[down]])
    H = np.vstack([lifted.N[up], -lifted.N[down]])
    c_free = np.concatenate([free[up] - hi_x[up], lo_x[down] - free[down]])
    n = system.n
    labels = [(int(i // n) + 1, int(i % n), "upper") for i in up]
    labels += [(int(i // n) + 1, int(i % n), "lower") for i in down]
    return c_free, G, H, labels, b


def least_violations(controller: Any, x0: np.ndarray) -> tuple[np.ndarray, np.ndarray, list]:
    """Return ``(c, H, labels)`` with ``v(S_hat) = c + H S_hat_flat`` the least violations.

    Args:
        controller: an MPC-like controller with ``system``, ``horizon`` and
            bounds (see `battery_adv_env.attacks.targets.controller_bounds`).
        x0: initial state, shape ``(n,)``.

    Returns:
        ``c`` shape ``(r,)`` (``-inf`` for a constraint that an unbounded action
        can always meet, ``+inf`` everywhere when no action is admissible),
        ``H`` shape ``(r, T p)`` and ``labels``, a list of ``(t, j, "upper" |
        "lower")`` for the ``r`` finite state bounds on ``x_1 .. x_T``.
    """
    c_free, G, H, labels, b = _constraint_rows(controller, x0)
    c = c_free + _min_linear(G, b["u_min"].reshape(-1), b["u_max"].reshape(-1), b["energy_budget"])
    return c, H, labels


class InfeasibilityAttack(Attack):
    """Maximise the least violation of one predicted-state constraint of an MPC.

    Args:
        controller: the victim: an `MPCController` (or any controller with
            ``plan``, ``system``, ``horizon`` and attributes ``x_min`` / ``x_max``,
            optionally ``u_min``, ``u_max``, ``energy_budget``).
        delta: the budget (>= 0).
        norm: "l2" (default), "linf" or "l1".

    Raises:
        TypeError: if ``controller`` lacks ``plan``, ``system`` or ``horizon``.
        ValueError: if it has no finite state bound, or on a bad budget or norm.

    The target is the certificate margin ``max_i v_i(S_hat)`` (positive: the
    plan is infeasible whatever ``u``). The status is "succeeded" when the
    controller's plan on ``S_hat`` has status "infeasible", else "failed".
    ``info`` holds "certified" (margin > 0), "margin", "constraint"
    ``(t, j, "upper" | "lower")`` and "plan_status".

    Example:
        >>> import numpy as np
        >>> from battery_adv_env import InputDrivenSystem
        >>> from battery_adv_env.control import LQRController
        >>> from battery_adv_env.attacks import InfeasibilityAttack
        >>> class Bounded(LQRController):  # an LQR that only reports its state bounds
        ...     u_min, u_max, x_min, x_max = 0.0, 1.0, -2.0, 2.0
        >>> attack = InfeasibilityAttack(Bounded(InputDrivenSystem.paper(), 3), delta=1.5)
        >>> res = attack.perturb(0.0, np.ones(3))
        >>> res.info["certified"], res.info["constraint"], round(res.target_after, 6)
        (True, (3, 0, 'upper'), 0.598076)
    """

    def __init__(self, controller: Any, delta: float, norm: str = "l2") -> None:
        super().__init__(delta, norm)
        for attr in ("plan", "system", "horizon"):
            if not hasattr(controller, attr):
                raise TypeError(
                    f"`controller` must be a Controller with plan/system/horizon, "
                    f"got {type(controller).__name__}"
                )
        system = controller.system
        b = controller_bounds(controller, controller.horizon, system.n, system.m)
        if not (np.isfinite(b["x_min"]).any() or np.isfinite(b["x_max"]).any()):
            raise ValueError(
                "`controller` must have a finite state bound (x_min or x_max), "
                f"got {type(controller).__name__} without one"
            )
        self.controller = controller

    def perturb(self, x0: Any, forecast: Any) -> AttackResult:
        """Return ``S + delta Unit(N_i)`` for the constraint ``i`` with the largest peak violation.

        Args:
            x0: initial state, shape ``(n,)``.
            forecast: the true forecast ``S``, shape ``(T, p)`` (1-D when ``p == 1``).

        Returns:
            The `AttackResult`.

        Raises:
            ValueError: on a wrong shape or a non-finite entry.
        """
        ctrl = self.controller
        S = self._forecast_2d(forecast, ctrl.system.p, ctrl.horizon)
        x0 = ctrl.system.check_x0(x0)
        c, H, labels = least_violations(ctrl, x0)
        s = S.reshape(-1)
        now = c + H @ s
        dual = dual_norm(self.norm)
        reach = np.array([norm_of(row, dual) for row in H])
        with np.errstate(invalid="ignore"):
            peak = now + self.delta * reach
        if np.all(np.isneginf(peak)):
            # unbounded actions can meet every single constraint: push the one the
            # nominal plan is closest to violating (a heuristic, never certified)
            u_nominal = ctrl.plan(x0, S).u.reshape(-1)
            c_free, G, _, _, _ = _constraint_rows(ctrl, x0)
            best = int(np.argmax(c_free + G @ u_nominal + H @ s + self.delta * reach))
        else:
            best = int(np.argmax(peak))
        d = self.delta * steepest_unit(H[best], self.norm)

        def margin(S_hat: np.ndarray) -> float:
            return float(np.max(c + H @ S_hat.reshape(-1)))

        res = self._finish(S, d, np.shape(forecast), margin, float(np.max(now)), "failed", {})
        plan = ctrl.plan(x0, res.forecast.reshape(S.shape))
        info = {
            "certified": bool(res.target_after > 0),
            "margin": res.target_after,
            "constraint": labels[best],
            "plan_status": plan.status,
        }
        status = "succeeded" if plan.status == "infeasible" else "failed"
        return AttackResult(
            forecast=res.forecast,
            norm=res.norm,
            size=res.size,
            delta=res.delta,
            target_before=res.target_before,
            target_after=res.target_after,
            status=status,
            info=info,
        )

"""`CostAttack`: the optimal attack on the LQR's cost (Theorem 1 of the paper).

For the input-driven LQR the cost increase is the quadratic form
``Delta J = d' Psi d`` of the perturbation ``d = S_hat - S`` (Eq. 7), so the
worst perturbation inside a norm ball maximises ``d' Psi d`` over that ball;
it depends on neither ``S`` nor ``x0``.

- l2 (Theorem 1): ``d = sign * delta * v1`` with ``(lambda1, v1)`` the dominant
  eigenpair of ``Psi``; ``Delta J = delta^2 lambda1``.
- l1: a convex function peaks at a vertex ``+-delta e_i`` of the l1 ball:
  ``d = sign * delta * e_i`` with ``i = argmax_i Psi_ii``; ``Delta J = delta^2 max_i Psi_ii``.
- linf: the vertices are ``delta * z`` with ``z`` in ``{-1, 1}^{Tp}``
  (a Boolean quadratic problem, NP-hard in general). Exact when
  ``D Psi D >= 0`` entrywise with ``D = diag(sign(v1))``: then ``z = D 1`` attains
  ``sum_ij |Psi_ij|``, an upper bound of ``|z' Psi z|``. Exact by enumeration
  of the ``2^(Tp - 1)`` vertex pairs when ``Tp <= 20``. Otherwise a labelled
  heuristic (status "heuristic"): start at ``sign(v1)`` and flip the single
  entry that helps most until no flip helps.
"""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np

from battery_adv_env.attacks.base import Attack, AttackResult
from battery_adv_env.control.base import Controller
from battery_adv_env.control.lqr import LQRController
from battery_adv_env.system import InputDrivenSystem

__all__ = ["CostAttack", "max_quadratic_vertex"]

#: Largest ``T p`` for which the linf vertices are enumerated.
ENUMERATION_LIMIT = 20


def _local_search(psi: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Greedy one-flip ascent of ``z' Psi z`` over ``{-1, 1}^k`` from ``z``."""
    z = z.copy()
    diag = np.diag(psi)
    pz = psi @ z
    for _ in range(10 * z.size + 10):
        # flipping i changes z' Psi z by -4 z_i (Psi z)_i + 4 Psi_ii
        gain = 4.0 * (diag - z * pz)
        i = int(np.argmax(gain))
        if gain[i] <= 1e-12 * max(1.0, abs(float(z @ pz))):
            break
        pz -= 2.0 * z[i] * psi[:, i]
        z[i] = -z[i]
    return z


def max_quadratic_vertex(psi: np.ndarray, v1: np.ndarray) -> tuple[np.ndarray, bool]:
    """Return ``z`` in ``{-1, 1}^k`` maximising ``z' Psi z`` (PSD ``Psi``) and whether it is exact.

    Args:
        psi: shape ``(k, k)``, symmetric positive semidefinite.
        v1: its dominant eigenvector, shape ``(k,)``.

    Returns:
        ``(z, exact)``.

    Example:
        >>> import numpy as np
        >>> psi = np.array([[2.0, -1.0], [-1.0, 2.0]])
        >>> z, exact = max_quadratic_vertex(psi, np.array([1.0, -1.0]))
        >>> z.tolist(), exact
        ([1.0, -1.0], True)
    """
    k = psi.shape[0]
    signs = np.where(v1 >= 0, 1.0, -1.0)
    scale = max(float(np.max(np.abs(psi))), 1e-300)
    if np.all(signs[:, None] * psi * signs[None, :] >= -1e-12 * scale):
        return signs, True
    if k <= ENUMERATION_LIMIT:
        best_val, best = -np.inf, signs
        # the first entry fixed to +1 (z and -z give the same value); chunks keep memory small
        tail = itertools.product((1.0, -1.0), repeat=k - 1)
        chunk = 1 << 14
        while True:
            rows = list(itertools.islice(tail, chunk))
            if not rows:
                break
            Z = np.hstack([np.ones((len(rows), 1)), np.array(rows)])
            vals = np.einsum("ij,jk,ik->i", Z, psi, Z)
            i = int(np.argmax(vals))
            if vals[i] > best_val:
                best_val, best = float(vals[i]), Z[i].copy()
        return best, True
    return _local_search(psi, signs), False


class CostAttack(Attack):
    """The worst-case perturbation of the control cost in a norm ball (Theorem 1).

    The perturbation is computed once per horizon from ``Psi`` and cached (it
    depends on neither ``x0`` nor ``S``). The target is the true cost
    ``J(u*(S_hat); S, x0)`` of the controller's plan on the real series.

    Args:
        system_or_controller: an `InputDrivenSystem` (an `LQRController` is
            built for each forecast length) or a `Controller` (its system's
            ``Psi`` and its horizon; the increase is exact only for the LQR).
        delta: the budget (>= 0).
        norm: "l2" (default), "linf" or "l1".
        sign: +1 or -1; both directions are optimal.

    Raises:
        TypeError: on a wrong type for an argument.
        ValueError: on a negative budget, unknown norm or ``sign`` not +-1.

    ``info`` holds "guaranteed_increase" (``d' Psi d`` of the perturbation used:
    ``delta^2 lambda1`` for l2; it equals the cost increase exactly for the
    LQR), "optimal" (whether that is the maximum over the ball), "lambda1" and
    "direction" (the unit-budget perturbation, shape ``(T, p)``). The status
    is "ok" when the perturbation is the proven maximiser of the cost increase
    over the ball, else "heuristic" (a linf ball where exactness is not known,
    or a controller other than the LQR, for which Theorem 1 does not hold).

    Example:
        >>> import numpy as np
        >>> from battery_adv_env import InputDrivenSystem
        >>> from battery_adv_env.attacks import CostAttack
        >>> system = InputDrivenSystem.paper()
        >>> res = CostAttack(system, delta=0.5).perturb(x0=1.0, forecast=np.ones(10))
        >>> lam1, _ = system.lift(10).dominant_eig()
        >>> bool(np.isclose(res.target_after - res.target_before, 0.25 * lam1))
        True
        >>> round(res.size, 12), res.status
        (0.5, 'ok')
    """

    def __init__(
        self,
        system_or_controller: InputDrivenSystem | Controller,
        delta: float,
        norm: str = "l2",
        sign: int = 1,
    ) -> None:
        super().__init__(delta, norm)
        if isinstance(system_or_controller, InputDrivenSystem):
            self.system = system_or_controller
            self.controller = None
        elif isinstance(system_or_controller, Controller):
            self.controller = system_or_controller
            self.system = system_or_controller.system
        else:
            raise TypeError(
                "`system_or_controller` must be an InputDrivenSystem or a Controller, "
                f"got {type(system_or_controller).__name__}"
            )
        if isinstance(sign, bool) or sign not in (1, -1):
            raise ValueError(f"`sign` must be +1 or -1, got {sign!r}")
        self.sign = int(sign)
        self._directions: dict[tuple[int, str], tuple[np.ndarray, bool, float]] = {}
        self._lqr: dict[int, LQRController] = {}

    def _controller_for(self, T: int) -> Controller:
        if self.controller is not None:
            return self.controller
        if T not in self._lqr:
            self._lqr[T] = LQRController(self.system, T)
        return self._lqr[T]

    def direction(self, horizon: int) -> tuple[np.ndarray, bool]:
        """Return the unit-budget worst perturbation (shape ``(T p,)``) and its optimality."""
        key = (horizon, self.norm)
        if key not in self._directions:
            lifted = self.system.lift(horizon)
            lam1, v1 = lifted.dominant_eig()
            if self.norm == "l2":
                unit, exact = v1, True
            elif self.norm == "l1":
                unit = np.zeros_like(v1)
                unit[int(np.argmax(np.diag(lifted.Psi)))] = 1.0
                exact = True
            else:
                unit, exact = max_quadratic_vertex(np.asarray(lifted.Psi), v1)
            unit.setflags(write=False)
            self._directions[key] = (unit, exact, lam1)
        unit, exact, _ = self._directions[key]
        return unit.copy(), exact

    def perturb(self, x0: Any, forecast: Any) -> AttackResult:
        """Return ``S_hat = S + sign * delta * d1`` for the optimal unit perturbation ``d1``.

        Args:
            x0: initial state, shape ``(n,)``.
            forecast: the true forecast ``S``, shape ``(T, p)`` (1-D when ``p == 1``).

        Returns:
            The `AttackResult`; targets are the true costs before and after.

        Raises:
            TypeError: if ``x0`` or ``forecast`` is not an array of real numbers.
            ValueError: on a wrong shape, a non-finite entry or data that overflow
                float64 (see `InputDrivenSystem.check_scale`).
        """
        horizon = self.controller.horizon if self.controller is not None else None
        S = self._forecast_2d(forecast, self.system.p, horizon)
        x0 = self.system.check_x0(x0)
        self.system.check_scale(x0, S, "forecast")
        T = S.shape[0]
        ctrl = self._controller_for(T)
        unit, exact = self.direction(T)
        lam1 = self._directions[(T, self.norm)][2]
        d = self.sign * self.delta * unit
        system, lifted = self.system, self.system.lift(T)
        # the LQR's own plan: Theorem 1 holds and the closed form skips the plan's rollout
        fast = isinstance(ctrl, LQRController) and type(ctrl).plan is LQRController.plan
        free = lifted.Phi @ x0 + lifted.N @ S.reshape(-1)
        x0_cost = float(x0 @ system.Q @ x0)

        def true_cost(S_hat: np.ndarray) -> float:
            if fast:
                u = -lifted.solve_K(lifted.k(x0, S_hat.reshape(-1)))
            else:
                u = ctrl.plan(x0, S_hat).u.reshape(-1)
            # J = x0'Q x0 + x'Qbar x + u'BlockDiag(R) u with x_{1..T} = Phi x0 + M u + N S
            x = free + lifted.M @ u
            um = u.reshape(T, system.m)
            return x0_cost + float(x @ (lifted.Qbar @ x)) + float(np.sum((um @ system.R) * um))

        increase = self.delta**2 * lam1 if self.norm == "l2" else float(d @ lifted.Psi @ d)
        info = {
            "guaranteed_increase": increase,
            "optimal": exact and fast,
            "lambda1": lam1,
            "direction": (self.sign * unit).reshape(T, self.system.p),
        }
        status = "ok" if info["optimal"] else "heuristic"
        return self._finish(S, d, np.shape(forecast), true_cost, true_cost(S), status, info)

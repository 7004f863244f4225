"""Exact sensitivities of a plan in the initial state and the forecast, from one solve.

A receding-horizon controller applies ``u_0 = pi(x_0, S_hat)``, the first
action of its plan, so an attack on the closed loop needs both
``d u_0 / d x_0`` and ``d u_0 / d S_hat``: the state the controller starts
from depends on every earlier (tampered) window.

Both come from one differentiation of the plan: ``x_0`` enters the problems
of the package only through the dynamics ``x_1 = A x_0 + B u_0 + C S_hat_0``
(the term ``x_0' Q x_0`` of the cost is a constant and there is no bound on
``x_0``), so perturbing ``x_0`` is perturbing the drive of stage 0 by ``A dx_0``.
Differentiating with respect to the augmented series ``[S_hat_t, z_t]`` that
drives the dynamics through ``[C, A]`` gives ``d u / d S_hat`` in the ``C``
columns and, in the ``A`` columns of stage 0, ``d u / d x_0``. For the MPC
this runs the exact active-set differentiation of
`battery_adv_env.control.sensitivity.implicit` (the same one-sided conventions as
`MPCController.jacobian`) once; for the LQR it is the closed form
``d u / d x_0 = -K^-1 M' Qbar Phi``, ``d u / d S_hat = -K^-1 L``.

The result is a `FirstActionJacobians`: the first action and its two jacobians,
the object of the closed-loop attacks' controller protocol (see
`battery_adv_env.attacks.episode.closed_loop`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from battery_adv_env.control.base import Plan
from battery_adv_env.system import InputDrivenSystem

if TYPE_CHECKING:
    from battery_adv_env.control.reference import Bounds

__all__ = ["FirstActionJacobians", "lqr_jacobians", "mpc_first_action", "mpc_jacobians"]


@dataclass(frozen=True)
class FirstActionJacobians:
    """The first action of a plan and its derivatives in the initial state and the forecast.

    Attributes:
        u: the first action ``u_0`` the controller applies, shape ``(m,)``.
        state: ``d u_0 / d x_0``, shape ``(m, n)``.
        forecast: ``d u_0 / d S_hat``, shape ``(m, T p)`` (the forecast stacked time-major).
        status: the plan's status ("optimal", "infeasible", "inaccurate").

    Example:
        >>> import numpy as np
        >>> from battery_adv_env import InputDrivenSystem
        >>> from battery_adv_env.control import LQRController
        >>> ctrl = LQRController(InputDrivenSystem.paper(), horizon=3)
        >>> fa = ctrl.first_action_jacobians(1.0, np.ones(3))
        >>> fa.u.shape, fa.state.shape, fa.forecast.shape
        ((1,), (1, 1), (1, 3))
    """

    u: np.ndarray
    state: np.ndarray
    forecast: np.ndarray
    status: str = "optimal"

    @classmethod
    def from_plan(cls, plan: Plan, du_dx0: np.ndarray, du_dS: np.ndarray) -> FirstActionJacobians:
        """Return the first-action rows of whole-plan jacobians (new arrays)."""
        m = plan.u.shape[1]
        return cls(
            np.array(plan.u[0], dtype=float),
            np.array(du_dx0[:m], dtype=float),
            np.array(du_dS[:m], dtype=float),
            plan.status,
        )


def _augmented(system: InputDrivenSystem) -> np.ndarray:
    """The drive matrix ``[C, A]`` of the augmented series ``[S_t, z_t]`` (writable, C order)."""
    return np.ascontiguousarray(np.hstack([system.C, system.A]), dtype=float)


def _split(jac: np.ndarray, T: int, n: int, p: int) -> tuple[np.ndarray, np.ndarray]:
    """Split ``d u / d [S, z]`` (shape ``(T m, T (p + n))``) into ``du/dx_0`` and ``du/dS``."""
    cube = jac.reshape(jac.shape[0], T, p + n)
    return np.array(cube[:, 0, p:]), np.array(cube[:, :, :p].reshape(jac.shape[0], T * p))


def mpc_jacobians(
    system: InputDrivenSystem, horizon: int, bounds: Bounds, plan: Plan
) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(d u* / d x_0, d u* / d S_hat)`` of an MPC plan on its active set.

    Args:
        system: the plant.
        horizon: the plan's horizon ``T``.
        bounds: the MPC's `battery_adv_env.control.reference.Bounds`.
        plan: the plan (with the multipliers `MPCController.plan` reports).

    Returns:
        Arrays of shapes ``(T m, n)`` and ``(T m, T p)`` (both stacked time-major);
        the second equals `MPCController.jacobian` at the same point.

    Example:
        >>> import numpy as np
        >>> from battery_adv_env.control import MPCConstraints, MPCController
        >>> box = MPCConstraints(u_min=0.0, u_max=2.0)
        >>> ctrl = MPCController(InputDrivenSystem.paper(), 4, constraints=box)
        >>> plan = ctrl.plan(1.0, np.ones(4))
        >>> jx, js = mpc_jacobians(ctrl.system, 4, ctrl.bounds, plan)
        >>> jx.shape, bool(np.allclose(js, ctrl.jacobian(1.0, np.ones(4))))
        ((4, 1), True)
    """
    from battery_adv_env.control.sensitivity.implicit import active_set_jacobian, dense_jacobian
    from battery_adv_env.control.sensitivity.plan_active_set import identify_active_set

    n, p = system.n, system.p
    active = identify_active_set(plan, bounds, system)
    A = np.array(system.A, dtype=float)
    B = np.array(system.B, dtype=float)
    Q2 = np.ascontiguousarray(2.0 * system.Q)
    R2 = np.ascontiguousarray(2.0 * system.R)
    ok, jac = active_set_jacobian(
        A, B, _augmented(system), Q2, R2, active.ucode, active.gsign, active.energy_row,
        active.row_idx,
    )  # fmt: skip
    if not ok:
        wide = InputDrivenSystem(system.A, system.B, _augmented(system), system.Q, system.R)
        jac = dense_jacobian(wide, horizon, active)
    return _split(jac, horizon, n, p)


def mpc_first_action(
    system: InputDrivenSystem, horizon: int, bounds: Bounds, plan: Plan
) -> FirstActionJacobians:
    """Return the first-action rows of `mpc_jacobians` for an MPC plan.

    When the active set has no coupling row (no active state bound or energy
    budget) only those rows are computed, by the recursion of
    `battery_adv_env.control.sensitivity.implicit.first_action_rows` (``O(T)`` instead of
    ``O(T^2)``); otherwise they are sliced from `mpc_jacobians`.

    Example:
        >>> import numpy as np
        >>> from battery_adv_env.control import MPCConstraints, MPCController
        >>> box = MPCConstraints(u_min=0.0, u_max=2.0)
        >>> ctrl = MPCController(InputDrivenSystem.paper(), 4, constraints=box)
        >>> plan = ctrl.plan(1.0, np.ones(4))
        >>> fa = mpc_first_action(ctrl.system, 4, ctrl.bounds, plan)
        >>> bool(np.allclose(fa.forecast, ctrl.jacobian(1.0, np.ones(4))[:1]))
        True
    """
    from battery_adv_env.control.sensitivity.implicit import first_action_rows
    from battery_adv_env.control.sensitivity.plan_active_set import identify_active_set

    active = identify_active_set(plan, bounds, system)
    if not active.energy_row and active.row_idx.size == 0:
        ok, state, rows = first_action_rows(
            np.array(system.A, dtype=float), np.array(system.B, dtype=float),
            np.array(system.C, dtype=float), np.ascontiguousarray(2.0 * system.Q),
            np.ascontiguousarray(2.0 * system.R), active.ucode != 0,
        )  # fmt: skip
        if ok:
            return FirstActionJacobians(np.array(plan.u[0], dtype=float), state, rows, plan.status)
    return FirstActionJacobians.from_plan(plan, *mpc_jacobians(system, horizon, bounds, plan))


def lqr_jacobians(system: InputDrivenSystem, horizon: int) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(d u* / d x_0, d u* / d S_hat) = (-K^-1 M' Qbar Phi, -K^-1 L)`` of the LQR.

    Args:
        system: the plant.
        horizon: the horizon ``T``.

    Returns:
        Arrays of shapes ``(T m, n)`` and ``(T m, T p)``; they do not depend on
        ``x_0`` or the forecast.

    Example:
        >>> jx, js = lqr_jacobians(InputDrivenSystem.paper(), 3)
        >>> jx.shape, js.shape
        ((3, 1), (3, 3))
    """
    lifted = system.lift(horizon)
    du_dx0 = -lifted.solve_K(lifted.M.T @ (lifted.Qbar @ lifted.Phi))
    return np.asarray(du_dx0, dtype=float), -lifted.solve_K(lifted.L)

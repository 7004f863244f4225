"""`MPCController`: the constrained input-driven MPC of Eq. (10), solved fast and exactly.

The problem, on the forecast ``S_hat`` (shape ``(T, p)``) from ``x0``::

    min  J = sum_{t=0..T} x_t' Q x_t + sum_{t=0..T-1} u_t' R u_t
    s.t. x_{t+1} = A x_t + B u_t + C S_hat_t,      x_0 = x0
         u_min <= u_t <= u_max                     (optional, per entry, may be +-inf)
         x_min <= x_t <= x_max,  t = 1..T          (optional)
         sum_t ||u_t||_1 <= energy_budget          (optional)

``method="fast"`` (default) solves the sparse stage-wise problem with a compiled
Riccati interior point method followed by an exact active-set polish
(`battery_adv_env.control.qp`); ``method="reference"`` solves the same
problem with cvxpy + Clarabel (compiled once, DPP). Both report the multipliers
in the conventions of `battery_adv_env.control.reference`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from battery_adv_env.control import qp
from battery_adv_env.control.base import Controller, Plan
from battery_adv_env.control.mpc.batch import PlanBatch, plan_batch
from battery_adv_env.control.mpc.batch_act import act_batch
from battery_adv_env.control.mpc.bounds import MPCConstraints, check_constraints
from battery_adv_env.control.mpc.certificate import PlanCertificate
from battery_adv_env.control.mpc.data import kernel_data
from battery_adv_env.control.mpc.fallback import MPCFallbacks
from battery_adv_env.control.mpc.warm_start import (
    WARM_LAYOUT,
    WarmStart,
    kernel_plan,
    multipliers_of,
)
from battery_adv_env.control.reference import ReferenceProblem
from battery_adv_env.control.sensitivity.implicit import (
    active_set_jacobian,
    dense_jacobian,
)
from battery_adv_env.control.sensitivity.plan_active_set import identify_active_set
from battery_adv_env.control.sensitivity.state import FirstActionJacobians, mpc_first_action
from battery_adv_env.system import InputDrivenSystem

__all__ = ["MPCController"]

_METHODS = ("fast", "reference")


class MPCController(MPCFallbacks, Controller):
    """Constrained input-driven MPC (Eq. 10 of the paper), exact and fast.

    Args:
        system: the plant model.
        horizon: the planning horizon ``T``.
        constraints: the input bounds ``u_min`` / ``u_max`` (shape ``(m,)`` or
            ``(T, m)``, a scalar is broadcast; entries may be infinite on their open
            side), the bounds on the predicted states ``x_1 .. x_T`` ``x_min`` /
            ``x_max`` (shape ``(n,)`` or ``(T, n)``) and the energy budget ``E >= 0``
            on ``sum_t ||u_t||_1``, as one `MPCConstraints` (None: unconstrained).
            Kept as ``constraints``; ``bounds`` holds them as ``(T, dim)`` arrays.
        replan: see `Controller`.
        method: "fast" (compiled Riccati interior point + exact polish) or
            "reference" (cvxpy + Clarabel, compiled once).
        warm_start: start each fast solve from the active set of the previous
            optimal plan (`battery_adv_env.control.mpc.warm_start`); the plan is kept
            only if it passes the cold solve's KKT test, so it is the same optimum
            (to rounding). ``info["warm_start"]`` tells which plans used it.

    Raises:
        TypeError: if ``constraints`` is not an `MPCConstraints` or ``method`` is
            not a string (a bad field of the constraints raises when they are made).
        ValueError: on a bound of the wrong shape for the horizon, a lower bound
            above its upper bound or an unknown ``method``.

    `plan` never raises on a valid input and never prints. Its status is
    "optimal" (fast solver: KKT residual <= 1e-8; Clarabel: optimal with KKT
    residual <= 1e-6; both: the feasibility certificate of
    `battery_adv_env.control.mpc.certificate`, so an optimal plan meets every
    bound to ``1e-8`` of the bounds' scale), "inaccurate" (only a less
    accurate solution was found, or a feasible plan no solver certified) or
    "infeasible" (the least violation exceeds that tolerance). The KKT
    residual (``info["kkt_residual"]``) is the largest of: the stationarity
    residual over ``max(1, largest term of the stationarity equations)``, the
    primal violation over ``max(1, largest |u|, |x| or bound)``, the
    complementarity products over the product of both scales, negative
    multipliers, and ``|g| - 1`` for the budget's subgradient.
    An infeasible problem (state bounds a forecast makes unreachable, or an
    input box whose least energy exceeds the budget) gets the least-violation
    plan: phase 1 minimises the total violation of the state bounds and the
    energy budget subject to the input box (the box is never violated), phase 2
    the cost ``J`` among plans of that least violation (cvxpy + Clarabel;
    closed form when only the energy budget is at fault). When the fast solver
    does not converge, the reference solver decides. The cvxpy problems are
    solved in scaled units (states by the magnitude of ``x0``, the forecast and
    the state bounds; inputs by that of the input bounds and budget), so a
    large forecast neither breaks Clarabel nor yields a false "infeasible";
    without state bounds the problem is always feasible,
    and a solver's "infeasible" report then ends as "inaccurate". Data that
    overflow float64 (the uncontrolled cost ``J(0; S_hat, x0)`` is not finite)
    raise ``ValueError`` naming ``forecast`` or ``x0``.

    ``info`` keys: "solver" ("riccati-ipm", "clarabel", "clarabel (fast solver
    did not converge)", "least-violation (...)"), "iterations" (active-set rounds for
    a warm-started plan), "kkt_residual"
    (NaN for an infeasible plan), "violation" (total violation of the state
    bounds and energy budget by the plan), "polished" (the fast solver's exact
    active-set step succeeded), "warm_start" (fast plans: it came from the warm
    start, see ``warm_start``), "note" (infeasible plans only),
    "least_violation" (how Clarabel found the least-violation plan: phase 2's
    status and level slack, or "phase 1 only") and
    "multipliers" (``None`` for an infeasible plan), a dict with "u_lower",
    "u_upper", "energy_subgradient" (shape ``(T, m)``), "x_lower", "x_upper",
    "costate" (shape ``(T, n)``, for ``x_1 .. x_T``) and "energy" (float), such
    that ``2 R u_t + B' lam_{t+1} - z_ul_t + z_uu_t + nu_E g_t = 0`` and
    ``2 Q x_t + A' lam_{t+1} - lam_t - z_xl_t + z_xu_t = 0`` (``lam_{T+1} = 0``).

    Example:
        >>> import numpy as np
        >>> from battery_adv_env import InputDrivenSystem
        >>> from battery_adv_env.control import MPCConstraints, MPCController
        >>> system = InputDrivenSystem.paper()
        >>> box = MPCConstraints(u_min=10.0, u_max=30.0, energy_budget=400.0)
        >>> ctrl = MPCController(system, 24, constraints=box)
        >>> S = 17.0 + 6.0 * np.sin(np.arange(24) / 4.0)
        >>> plan = ctrl.plan(1.0, S)
        >>> plan.status, bool(plan.info["kkt_residual"] < 1e-8)
        ('optimal', True)
        >>> bool(abs(plan.u).sum() <= 400.0 + 1e-9), bool(plan.u.min() >= 10.0 - 1e-12)
        (True, True)
    """

    def __init__(
        self,
        system: InputDrivenSystem,
        horizon: int,
        *,
        constraints: MPCConstraints | None = None,
        replan: bool = True,
        method: str = "fast",
        warm_start: bool = True,
    ) -> None:
        super().__init__(system, horizon, replan=replan)
        if not isinstance(method, str):
            raise TypeError(f"`method` must be a string, got {method!r}")
        if method not in _METHODS:
            raise ValueError(f"`method` must be one of {_METHODS}, got {method!r}")
        self.method = method
        self.warm_start = bool(warm_start)
        self.constraints = check_constraints(constraints)
        self.bounds = self.constraints.resolve(self.horizon, system.n, system.m)
        energy = self.bounds.energy
        self._energy_infeasible = energy is not None and self.bounds.min_energy > energy
        self._cert = PlanCertificate.of(self.bounds, system.R)
        self._ref: ReferenceProblem | None = None
        self._setup_fast()

    # -- set-up -----------------------------------------------------------------------
    def _setup_fast(self) -> None:
        (self._A, self._B, self._C, self._Q2, self._R2, self._fixed, self._ulo,
         self._uhi, self._xlo, self._xhi, self._E, self._esg, self._kind, self._idx, self._sgn,
         self._h) = kernel_data(self.system, self.bounds, self.horizon)  # fmt: skip
        self._trace = np.zeros((0, 6))
        self._opts = qp.default_options()
        self._fdata, self._idata = qp.pack_problem(
            self._A, self._B, self._C, self._Q2, self._R2, self._ulo, self._uhi, self._xlo,
            self._xhi, self._E, self._kind, self._idx, self._sgn, self._h, self._esg,
            self._fixed, self.system.safe_drive(self.horizon),
        )  # fmt: skip
        self._warm = self._new_warm()

    def _new_warm(self) -> WarmStart:
        return WarmStart(self._fdata, self._idata, self._cert)

    def __getstate__(self) -> dict[str, Any]:
        """Pickle without the compiled cvxpy problems (Clarabel's solver objects do not pickle).

        They are rebuilt on first use after unpickling, so a pickled controller
        plans exactly as the original.
        """
        state = self.__dict__.copy()
        state["_ref"] = None
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        """Restore a pickle; a warm start of another array layout (older versions) restarts cold."""
        self.__dict__.update(state)
        if "_cert" not in state:  # pickled before the feasibility certificate
            self._cert = PlanCertificate.of(self.bounds, self.system.R)
        if "_fdata" not in state:  # pickled before the packed problem
            self._setup_fast()
        if getattr(self._warm, "layout", None) != WARM_LAYOUT:
            self._warm = self._new_warm()

    def _reference(self) -> ReferenceProblem:
        if self._ref is None:
            self._ref = ReferenceProblem(self.system, self.horizon, self.bounds)
        return self._ref

    # -- planning ------------------------------------------------------------------------
    def plan(self, x0: Any, forecast: Any) -> Plan:
        """Plan ``horizon`` steps from ``x0`` (shape ``(n,)``) on ``forecast`` (shape ``(T, p)``).

        Returns:
            A `Plan`; see the class docstring for statuses and ``info``.

        Raises:
            ValueError: if ``x0`` or ``forecast`` has a wrong shape or a non-finite
                entry, or the data overflow float64 (see `Controller.plan`).
        """
        if self.warm_start and self.method == "fast":
            plan = self._warm.try_plan(x0, forecast)
            if plan is not None:  # accepted by the KKT test: every number is finite
                return plan
        return self._check_objective(self._plan(x0, forecast))

    def _plan(self, x0: Any, forecast: Any) -> Plan:
        if self.method == "fast" and not self._energy_infeasible:
            fast = self._fast_inputs(x0, forecast)
            if fast is not None:
                out = self._run_kernel(*fast)
                if out[0] != qp.CODE_BAD_INPUT:
                    return self._accept(out, *fast)
        x0, S = self._check_inputs(x0, forecast)
        if self._energy_infeasible:
            return self._least_violation(x0, S, "energy budget below the box's least energy")
        if self.method == "fast":
            return self._accept(self._run_kernel(x0, S), x0, S)
        return self._plan_reference(x0, S, fallback_from=None)

    def _fast_inputs(self, x0: Any, forecast: Any) -> tuple[np.ndarray, np.ndarray] | None:
        """Cheap path for well-formed float inputs (finiteness is checked by the kernel).

        Returns copies, or ``None`` when the input needs the full validation of
        `Controller._check_inputs`.
        """
        n, p, T = self.system.n, self.system.p, self.horizon
        if isinstance(x0, float) and n == 1:
            x0v = np.full(1, x0)
        elif isinstance(x0, np.ndarray) and x0.dtype == np.float64 and x0.size == n:
            x0v = x0.reshape(n).copy()
        else:
            return None
        if not (isinstance(forecast, np.ndarray) and forecast.dtype == np.float64):
            return None
        if forecast.shape == (T, p) or (p == 1 and forecast.shape == (T,)):
            # fresh C-ordered writable copies: one kernel signature, inputs never aliased
            S = forecast.reshape(T, p).copy()
            self.system.check_scale(x0v, S, "forecast")  # NaN / inf are left to the kernel
            return x0v, S
        return None

    def _run_kernel(self, x0: np.ndarray, S: np.ndarray, max_iter: int = 60, trace=None) -> tuple:
        return qp.solve_mpc(
            self._fdata, self._idata, x0, S, max_iter=max_iter,
            trace=self._trace if trace is None else trace, opts=self._opts,
        )  # fmt: skip

    def _accept(self, out: tuple, x0: np.ndarray, S: np.ndarray) -> Plan:
        """The plan of a fast solve's result: optimal (its active set kept), else the reference.

        "Optimal" needs the KKT test and the feasibility certificate
        (`battery_adv_env.control.mpc.certificate`) on the kernel's violation and cost.
        """
        if out[0] == qp.CODE_OPTIMAL and self._cert.passes(out[15], out[14]):
            if self.warm_start:
                self._warm.record(out)
            return self._plan_from_kernel(out, "optimal")
        return self._plan_reference(x0, S, fallback_from=out)

    def _plan_from_kernel(self, out: tuple, status: str, solver: str = "riccati-ipm") -> Plan:
        (_, iters, u, x, lam, zul, zuu, zxl, zxu, nuE, g, kkt, polished, _mu, obj, viol) = out
        mult = multipliers_of(lam[1:], zul, zuu, zxl[1:], zxu[1:], nuE, g)
        return kernel_plan(u, x, mult, (iters, kkt, polished, obj, viol), status, solver, False)

    # -- batches -------------------------------------------------------------------------
    def plan_batch(self, x0s: Any, forecasts: Any) -> PlanBatch:
        """Plan N problems in one call: ``x0s`` shape ``(N, n)``, ``forecasts`` ``(N, T, p)``.

        The N problems run through the compiled kernel in one loop without the GIL (split
        over the CPUs' threads for ``N >= 8``); problems it does not solve to
        "optimal" go through `plan`. ``(N,)`` and ``(N, T)`` are accepted when
        ``n == 1`` and ``p == 1``.

        Returns:
            A `battery_adv_env.control.mpc.batch.PlanBatch`: arrays ``u`` ``(N, T, m)``,
            ``x`` ``(N, T + 1, n)``, ``objective`` ``(N,)`` and ``status``, and
            ``batch[i]``, the `Plan` of ``plan(x0s[i], forecasts[i])`` solved cold
            (a batch does not use the warm start of `plan`).

        Raises:
            TypeError: if either argument is not an array of real numbers.
            ValueError: if the shapes disagree (with the controller or in the
                batch size), an entry is not finite or the data overflow float64.
        """
        return plan_batch(self, x0s, forecasts)

    def act_batch(self, observation: dict[str, Any]) -> np.ndarray:
        """Return the actions, shape ``(N, m)``, for a batched env observation.

        ``observation`` is the batched Dict observation of the package's vector
        env (or ``SyncVectorEnv``): "state" ``(N, n)``, "forecast" ``(N, H, p)``
        with ``H >= horizon`` and "time" ``(N, 1)``. Row ``i`` equals `act` on env
        ``i``'s observation within 1e-9 (``replan=False``: each env commits to
        its own plan). Box-only controllers warm-start from the previous call's
        active sets; see `battery_adv_env.control.mpc.batch_act`.

        Raises:
            ValueError: if the observation is not such a dict or its shapes disagree.
        """
        return act_batch(self, observation)

    # -- sensitivity -----------------------------------------------------------------------
    def jacobian(self, x0: Any, forecast: Any) -> np.ndarray:
        """Return ``d u* / d S_hat``, shape ``(T m, T p)`` (both stacked time-major).

        Exact implicit differentiation of the KKT conditions on the plan's active
        set (input bounds, state bounds and the energy budget with its sign
        pattern, zero entries fixed). Bounds whose multiplier is zero count as
        inactive (one-sided derivative). For an infeasible plan it is the
        derivative holding the fallback's bound-active inputs fixed, with the
        violated constraints dropped (exact when that fixes the least-violation face).

        Raises:
            ValueError: if ``x0`` or ``forecast`` has a wrong shape or a non-finite entry.
        """
        return self.jacobian_with_plan(x0, forecast)[1]

    def jacobian_with_plan(self, x0: Any, forecast: Any) -> tuple[Plan, np.ndarray]:
        """Return ``(plan, d u* / d S_hat)`` from one solve (for gradient attacks).

        Returns:
            The `Plan` of `plan` and the jacobian of shape ``(T m, T p)``; see `jacobian`.

        Raises:
            ValueError: if ``x0`` or ``forecast`` has a wrong shape or a non-finite entry.
        """
        plan = self.plan(x0, forecast)
        return plan, self._jacobian_of(plan)

    def first_action_jacobians(
        self, x0: Any, forecast: Any, *, time: int = 0
    ) -> FirstActionJacobians:
        """Return ``u_0`` and ``d u_0 / d x_0`` (m, n), ``d u_0 / d S_hat`` (m, T p), one solve.

        The closed-loop attacks' protocol; exact on the plan's active set with the
        conventions of `jacobian` (``time`` is ignored). See
        `battery_adv_env.control.sensitivity.state.mpc_first_action`.
        """
        return mpc_first_action(self.system, self.horizon, self.bounds, self.plan(x0, forecast))

    def _jacobian_of(self, plan: Plan) -> np.ndarray:
        active = identify_active_set(plan, self.bounds, self.system)
        ok, jac = active_set_jacobian(
            self._A, self._B, self._C, self._Q2, self._R2, active.ucode, active.gsign,
            active.energy_row, active.row_idx,
        )  # fmt: skip
        if not ok:
            jac = dense_jacobian(self.system, self.horizon, active)
        return jac

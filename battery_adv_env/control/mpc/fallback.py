"""Fallbacks of `battery_adv_env.control.MPCController`: the reference solver, least violation.

When the fast solver does not return a certified optimal plan
(`battery_adv_env.control.mpc.certificate`), `MPCFallbacks` lets the
reference solver (cvxpy + Clarabel) decide; an infeasible problem (or a
reference plan that breaks the state bounds) gets the least-violation plan,
"infeasible" only if that plan's violation exceeds the certificate's tolerance,
and when every solver fails the unconstrained plan clipped into the box is
returned as "inaccurate". A mixin of `MPCController` (it uses the
controller's kernel arrays and reference problem).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from battery_adv_env.control import qp
from battery_adv_env.control.base import Plan
from battery_adv_env.control.mpc.certificate import PlanCertificate
from battery_adv_env.control.mpc.least_violation_lp import lp_least_violation

if TYPE_CHECKING:
    from battery_adv_env.control.reference import Bounds, ReferenceProblem
    from battery_adv_env.system import InputDrivenSystem

__all__ = ["REFERENCE_KKT_TOL", "MPCFallbacks"]

#: KKT residual below which a Clarabel solution (reported optimal by Clarabel) is "optimal".
REFERENCE_KKT_TOL = 1e-6


class MPCFallbacks:
    """Fallback plans of `MPCController` (a mixin: see the module docstring)."""

    # what the mixin uses of `MPCController` (declared for the type checker only)
    system: InputDrivenSystem
    horizon: int
    bounds: Bounds
    _A: np.ndarray
    _B: np.ndarray
    _C: np.ndarray
    _Q2: np.ndarray
    _R2: np.ndarray
    _ulo: np.ndarray
    _uhi: np.ndarray
    _xlo: np.ndarray
    _xhi: np.ndarray
    _E: float
    _esg: np.ndarray
    _fixed: np.ndarray
    _kind: np.ndarray
    _idx: np.ndarray
    _sgn: np.ndarray
    _h: np.ndarray
    _fdata: np.ndarray
    _idata: np.ndarray
    _trace: np.ndarray
    _opts: np.ndarray
    _cert: PlanCertificate

    if TYPE_CHECKING:

        def _reference(self) -> ReferenceProblem: ...

        def _plan_from_kernel(self, out: tuple, status: str, solver: str = ...) -> Plan: ...

    def _plan_reference(self, x0: np.ndarray, S: np.ndarray, fallback_from: tuple | None) -> Plan:
        sol = self._reference().solve(x0, S)
        solver = "clarabel" if fallback_from is None else "clarabel (fast solver did not converge)"
        if sol.status in ("optimal", "inaccurate"):
            plan = self._plan_from_multipliers(x0, S, sol.u, sol.multipliers, sol, solver)
            if plan.info["violation"] <= self._cert.violation_tol or not self.bounds.has_state:
                return plan
            # a plan that breaks the state bounds: phase 1 decides whether any plan meets them
            return self._least_violation(x0, S, "the reference solver's plan violates the bounds")
        if sol.status == "infeasible" and self.bounds.has_state:
            return self._least_violation(x0, S, "the reference solver found the problem infeasible")
        # without state bounds the problem is feasible (the box is not empty and the budget
        # covers its least energy): an "infeasible" report is the solver's numerical failure
        # the reference failed too: keep the fast solver's point if it has one
        if fallback_from is not None and fallback_from[0] == qp.CODE_INACCURATE:
            return self._plan_from_kernel(fallback_from, "inaccurate", "riccati-ipm (inaccurate)")
        return self._last_resort(x0, S, f"reference solver: {sol.solver_status}")

    def _plan_from_multipliers(self, x0, S, u, mult, sol, solver) -> Plan:
        n = self.system.n
        pad = np.zeros((1, n))
        kkt, obj, viol, x = qp.certificate(
            self._fdata, self._idata, x0, np.ascontiguousarray(S, dtype=float), u,
            np.vstack([pad, mult["costate"]]), mult["u_lower"], mult["u_upper"],
            np.vstack([pad, mult["x_lower"]]), np.vstack([pad, mult["x_upper"]]),
            float(mult["energy"]), mult["energy_subgradient"],
        )  # fmt: skip
        certified = kkt <= REFERENCE_KKT_TOL and self._cert.passes(viol, obj)
        status = "optimal" if sol.status == "optimal" and certified else "inaccurate"
        info = {
            "solver": solver,
            "iterations": int(sol.iterations),
            "kkt_residual": float(kkt),
            "violation": float(viol),
            "polished": False,
            "multipliers": mult,
        }
        return Plan(u=u, x=x, status=status, objective=float(obj), info=info)

    def _finish_fallback(self, x0, S, u, solver: str, note: str) -> Plan:
        b = self.bounds
        u = np.clip(u, b.u_lo, b.u_hi)
        x = self.system.rollout(x0, u, S)
        obj, viol = qp.objective_violation(self._fdata, self._idata, u, x)
        info = {
            "solver": solver,
            "iterations": 0,
            "kkt_residual": float("nan"),
            "violation": float(viol),
            "polished": False,
            "multipliers": None,
            "note": note,
        }
        return Plan(u=u, x=x, status="infeasible", objective=float(obj), info=info)

    def _least_violation(self, x0: np.ndarray, S: np.ndarray, note: str) -> Plan:
        b = self.bounds
        if not b.has_state:
            # only the budget can be violated: the least energy plan is unique
            u = np.clip(np.zeros_like(b.u_lo), b.u_lo, b.u_hi)
            return self._finish_fallback(x0, S, u, "least-violation (closed form)", note)
        u, msg = self._reference().least_violation(x0, S)
        if u is None:
            return self._last_resort(x0, S, f"least-violation fallback failed: {msg}")
        plan = self._finish_fallback(x0, S, u, "least-violation (clarabel)", note)
        plan.info["least_violation"] = msg
        if plan.info["violation"] > self._cert.violation_tol:  # a second opinion (HiGHS)
            u_lp = lp_least_violation(self.system, b, x0, S)
            if u_lp is not None and np.all(np.isfinite(u_lp)):
                other = self._finish_fallback(x0, S, u_lp, "least-violation (highs)", note)
                # a real gain, not phase 2's level slack (<= 1e-5 of the scaled level)
                gain = 1e-4 * max(plan.info["violation"], self._cert.scale)
                if other.info["violation"] < plan.info["violation"] - gain:
                    other.info["least_violation"] = f"HiGHS LP below Clarabel's ({msg})"
                    plan = other
        if plan.info["violation"] <= self._cert.violation_tol:
            # phase 1 met every bound: the problem is feasible, though no solver certified
            # its optimum (a Clarabel "infeasible" on a problem feasible only for huge inputs)
            plan.info["note"] = f"{note}; yet a plan within the bounds exists"
            return Plan(plan.u, plan.x, "inaccurate", plan.objective, plan.info)
        return plan

    def _last_resort(self, x0: np.ndarray, S: np.ndarray, note: str) -> Plan:
        """Every solver failed: the unconstrained optimum clipped into the box, "inaccurate"."""
        T, m = self.horizon, self.system.m
        free = qp.pack_problem(
            self._A, self._B, self._C, self._Q2, self._R2, self._ulo, self._uhi, self._xlo,
            self._xhi, np.inf, self._kind[:0], self._idx[:0], self._sgn[:0], self._h[:0],
            self._esg, self._fixed, self.system.safe_drive(T),
        )  # fmt: skip
        out = qp.solve_mpc(*free, x0, S, max_iter=0, polish=False, opts=self._opts)
        u = out[2] if np.all(np.isfinite(out[2])) else np.zeros((T, m))
        plan = self._finish_fallback(
            x0, S, u, "clipped unconstrained plan (all solvers failed)", note
        )
        return Plan(plan.u, plan.x, "inaccurate", plan.objective, plan.info)

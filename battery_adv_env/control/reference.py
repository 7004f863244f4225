"""The MPC of Eq. (10) as a cvxpy + Clarabel problem: reference solver and least-violation fallback.

The problem is written in sparse (stage-wise) form with the states as
variables, so it stays well conditioned for open-loop unstable systems:

``min sum_t x_t' Q x_t + sum_t u_t' R u_t`` subject to
``x_{t+1} = A x_t + B u_t + C S_t``, ``x_0`` given, the input box, the state
bounds on ``x_1 .. x_T`` and ``sum_t ||u_t||_1 <= E``.

All problems are DPP with the initial state and the forecast as parameters, so
each is compiled once and re-solved cheaply. `solve_naive` builds and solves the
same problem from scratch on every call (the benchmark's naive reference).

Multiplier conventions (shared with the fast solver): with
``L = J + sum_t lam_{t+1}' (A x_t + B u_t + C S_t - x_{t+1})
+ z_ul' (u_min - u) + z_uu' (u - u_max) + z_xl' (x_min - x) + z_xu' (x - x_max)
+ nu_E (||u||_1 - E)``, stationarity reads
``2 R u_t + B' lam_{t+1} - z_ul_t + z_uu_t + nu_E g_t = 0`` with
``g_t`` in the subdifferential of ``||u_t||_1`` and
``2 Q x_t + A' lam_{t+1} - lam_t - z_xl_t + z_xu_t = 0`` (``lam_{T+1} = 0``).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import Any

import cvxpy as cp
import numpy as np

from battery_adv_env.system import InputDrivenSystem

__all__ = ["Bounds", "ReferenceProblem", "ReferenceSolution", "solve_naive"]

#: Clarabel settings used by the reference (tighter than its defaults).
CLARABEL_OPTIONS = {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10}
#: Relative slacks of phase 2's violation level over phase 1's minimum (scaled units), tried in
#: turn: on open-loop unstable horizons the violation amplifies the solver's residuals.
LEVEL_RTOLS = (1e-9, 1e-7, 1e-5)


@dataclass(frozen=True)
class Bounds:
    """Validated constraint data of the MPC (bounds may hold -inf/+inf).

    Attributes:
        u_lo: shape ``(T, m)``, lower input bounds.
        u_hi: shape ``(T, m)``, upper input bounds.
        x_lo: shape ``(T, n)``, lower bounds on ``x_1 .. x_T``.
        x_hi: shape ``(T, n)``, upper bounds on ``x_1 .. x_T``.
        energy: the budget ``E`` on ``sum_t ||u_t||_1``, or ``None``.
    """

    u_lo: np.ndarray
    u_hi: np.ndarray
    x_lo: np.ndarray
    x_hi: np.ndarray
    energy: float | None

    @property
    def has_state(self) -> bool:
        """Whether any state bound is finite."""
        return bool(np.isfinite(self.x_lo).any() or np.isfinite(self.x_hi).any())

    @property
    def min_energy(self) -> float:
        """The least ``sum_t ||u_t||_1`` that the input box allows."""
        return float(np.sum(np.maximum(self.u_lo, 0.0) + np.maximum(-self.u_hi, 0.0)))


@dataclass
class ReferenceSolution:
    """What a cvxpy solve returned, in the conventions of the module docstring.

    Attributes:
        status: "optimal", "inaccurate", "infeasible" or "error".
        u: shape ``(T, m)`` (``None`` unless a solution was found).
        multipliers: the dual variables (see the module docstring), keys
            "u_lower", "u_upper" (shape ``(T, m)``), "x_lower", "x_upper",
            "costate" (shape ``(T, n)``, for ``t = 1 .. T``), "energy" (float)
            and "energy_subgradient" (shape ``(T, m)``).
        solver_status: cvxpy's status string (or the error message).
        iterations: the solver's iteration count (0 if unknown).
    """

    status: str
    u: np.ndarray | None
    multipliers: dict = field(default_factory=dict)
    solver_status: str = ""
    iterations: int = 0


def _quiet_solve(problem: cp.Problem, **options) -> None:
    """Solve with Clarabel; cvxpy's accuracy warnings are dropped (the status reports them)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        problem.solve(solver=cp.CLARABEL, **(options or CLARABEL_OPTIONS))


def _factor(mat: np.ndarray) -> np.ndarray:
    """Return ``F`` with ``mat = F F'`` for a symmetric PSD ``mat`` (zero weights dropped)."""
    vals, vecs = np.linalg.eigh(0.5 * (mat + mat.T))
    keep = vals > 1e-14 * max(1.0, float(np.max(np.abs(vals))))
    return vecs[:, keep] * np.sqrt(vals[keep])


def _finite_index(arr: np.ndarray) -> np.ndarray:
    return np.flatnonzero(np.isfinite(arr.reshape(-1)))


def _flat(expr: cp.Expression) -> cp.Expression:
    return cp.reshape(expr, (expr.size,), order="C")


class _Model:
    """Variables, parameters and constraints shared by the three problems.

    With ``parametric=True`` the problem is written in scaled units set by
    `set_data`: states by ``sx`` (the largest magnitude among ``x0``, the
    forecast and the finite state bounds) and inputs by ``su`` (the largest
    finite input bound or budget, at most ``sx``), so the variables are
    ``x / sx`` and ``u / su``, the dynamics read
    ``x~_{t+1} = A x~_t + r B u~_t + C S_t / sx`` with ``r = su / sx`` and the
    objective is ``J / sx^2 = sum x~' Q x~ + r^2 sum u~' R u~``. The scaled
    problem has the same solution, in scaled units; Clarabel, whose
    tolerances are partly absolute, stays accurate (and stops reporting false
    infeasibility) when the forecast is large, and an input box small next to
    the states is still kept to tolerance.
    """

    c_E: cp.Constraint | None  #: the energy budget's constraint (set by `ReferenceProblem`)

    def __init__(
        self, system: InputDrivenSystem, T: int, bounds: Bounds, *, parametric: bool = True
    ) -> None:
        n, m, p = system.n, system.m, system.p
        self.parametric = parametric
        # parameters, or None (not parametric: the callers fill in the data themselves)
        self.x0: Any = cp.Parameter(n) if parametric else None
        self.S: Any = cp.Parameter((T, p)) if parametric else None
        self.X = cp.Variable((T + 1, n))
        self.U = cp.Variable((T, m))
        self.system, self.T, self.bounds = system, T, bounds
        b = bounds
        self.idx_ul, self.idx_uu = _finite_index(b.u_lo), _finite_index(b.u_hi)
        self.idx_xl, self.idx_xu = _finite_index(b.x_lo), _finite_index(b.x_hi)
        self.data = {
            "ul": b.u_lo.reshape(-1)[self.idx_ul],
            "uu": b.u_hi.reshape(-1)[self.idx_uu],
            "xl": b.x_lo.reshape(-1)[self.idx_xl],
            "xu": b.x_hi.reshape(-1)[self.idx_xu],
            "E": np.array(0.0 if b.energy is None else b.energy),
        }
        # parameters, or (not parametric) the plain values
        self.par: dict[str, Any]
        self.ratio: Any
        self.weight: Any
        if parametric:
            self.par = {
                key: cp.Parameter(val.shape, nonneg=key == "E") for key, val in self.data.items()
            }
            self.ratio = cp.Parameter(nonneg=True)  # r = su / sx
            self.weight = cp.Parameter(nonneg=True)  # r^2
        else:
            self.par = dict(self.data)
            self.ratio = self.weight = 1.0
        self.sx = self.su = 1.0
        u_sizes = [np.abs(self.data[k]) for k in ("ul", "uu")]
        if b.energy is not None:
            u_sizes.append(np.abs(self.data["E"]).reshape(1))
        self._u_size = max((float(np.max(v, initial=0.0)) for v in u_sizes), default=0.0)
        self._u_bounded = any(v.size for v in u_sizes)

    def set_data(self, x0: np.ndarray, S: np.ndarray) -> None:
        """Set the parameters for ``x0`` and ``S`` in scaled units (see the class docstring)."""
        sizes = [np.abs(x0), np.abs(S), np.abs(self.data["xl"]), np.abs(self.data["xu"])]
        sx = max(1.0, *(float(np.max(v, initial=0.0)) for v in sizes))
        su = min(sx, max(1.0, self._u_size)) if self._u_bounded else sx
        self.sx, self.su = sx, su
        self.x0.value, self.S.value = x0 / sx, S / sx
        for key, val in self.data.items():
            self.par[key].value = val / (sx if key in ("xl", "xu") else su)
        self.ratio.value = su / sx
        self.weight.value = (su / sx) ** 2

    def plan_value(self) -> np.ndarray | None:
        """Return the solved ``u`` in the problem's own units, shape ``(T, m)``, or None."""
        if self.U.value is None:
            return None
        u = np.asarray(self.U.value, dtype=float).reshape(self.T, self.system.m)
        return u * self.su if self.parametric else u.copy()

    def dynamics(self, x0, S) -> list:
        A, B, C = self.system.A, self.system.B, self.system.C
        X, U = self.X, self.U
        self.init = X[0] == x0
        self.dyn = X[1:] == X[:-1] @ A.T + self.ratio * (U @ B.T) + S @ C.T
        return [self.init, self.dyn]

    def input_box(self) -> list:
        u = _flat(self.U)
        self.c_ul = u[self.idx_ul] >= self.par["ul"] if self.idx_ul.size else None
        self.c_uu = u[self.idx_uu] <= self.par["uu"] if self.idx_uu.size else None
        return [c for c in (self.c_ul, self.c_uu) if c is not None]

    def state_bounds(self, slack: bool = False) -> tuple[list, list]:
        """Return the state-bound constraints and (with ``slack``) their nonnegative slacks."""
        xs = _flat(self.X[1:])
        cons, slacks = [], []
        self.c_xl = self.c_xu = None
        for key, idx, sign in (("xl", self.idx_xl, -1.0), ("xu", self.idx_xu, 1.0)):
            if not idx.size:
                continue
            rhs = sign * self.par[key]
            if slack:
                v = cp.Variable(idx.size, nonneg=True)
                rhs = rhs + v
                slacks.append(cp.sum(v))
            con = sign * xs[idx] <= rhs
            cons.append(con)
            if key == "xl":
                self.c_xl = con
            else:
                self.c_xu = con
        return cons, slacks

    def objective(self) -> cp.Expression:
        FQ, FR = _factor(self.system.Q), _factor(self.system.R)
        return cp.sum_squares(self.X @ FQ) + self.weight * cp.sum_squares(self.U @ FR)


class ReferenceProblem:
    """The MPC problem in cvxpy, compiled once (DPP), solved with Clarabel.

    The data are scaled before each solve (see `_Model`); the results are in
    the problem's own units.

    Args:
        system: the plant model.
        horizon: the horizon ``T``.
        bounds: validated constraint data.
    """

    def __init__(self, system: InputDrivenSystem, horizon: int, bounds: Bounds) -> None:
        self.system, self.T, self.bounds = system, horizon, bounds
        md = _Model(system, horizon, bounds)
        cons = md.dynamics(md.x0, md.S) + md.input_box()
        cons += md.state_bounds()[0]
        md.c_E = cp.sum(cp.abs(md.U)) <= md.par["E"] if bounds.energy is not None else None
        if md.c_E is not None:
            cons.append(md.c_E)
        self.problem = cp.Problem(cp.Minimize(md.objective()), cons)
        self._md = md
        self._phase: tuple | None = None

    # -- the MPC itself -----------------------------------------------------------
    def solve(self, x0: np.ndarray, S: np.ndarray) -> ReferenceSolution:
        """Solve for ``x0`` (shape ``(n,)``) and forecast ``S`` (shape ``(T, p)``); never raises."""
        md = self._md
        md.set_data(x0, S)
        try:
            _quiet_solve(self.problem)
        except (cp.error.SolverError, ValueError, ArithmeticError) as exc:
            return ReferenceSolution("error", None, solver_status=str(exc))
        status = self.problem.status
        iters = int(getattr(self.problem.solver_stats, "num_iters", 0) or 0)
        if status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
            return ReferenceSolution("infeasible", None, solver_status=status, iterations=iters)
        u = md.plan_value()
        if status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or u is None:
            return ReferenceSolution("error", None, solver_status=str(status), iterations=iters)
        return ReferenceSolution(
            "optimal" if status == cp.OPTIMAL else "inaccurate",
            u,
            self._multipliers(u),
            solver_status=status,
            iterations=iters,
        )

    def _multipliers(self, u: np.ndarray) -> dict:
        md, T, sysm = self._md, self.T, self.system
        n, m = sysm.n, sysm.m
        # J / sx^2 with constraints scaled by sx (states, dynamics) or su (inputs, budget):
        # a multiplier of the scaled problem is z * s_constraint / sx^2
        sx, su = md.sx, md.su
        x_mult, u_mult = sx, sx * sx / su

        def scatter(con, idx, size, factor):
            out = np.zeros(size)
            if con is not None and con.dual_value is not None:
                out[idx] = factor * np.asarray(con.dual_value, dtype=float).reshape(-1)
            return out

        z_ul = scatter(md.c_ul, md.idx_ul, T * m, u_mult).reshape(T, m)
        z_uu = scatter(md.c_uu, md.idx_uu, T * m, u_mult).reshape(T, m)
        z_xl = scatter(md.c_xl, md.idx_xl, T * n, x_mult).reshape(T, n)
        z_xu = scatter(md.c_xu, md.idx_xu, T * n, x_mult).reshape(T, n)
        dyn = md.dyn.dual_value
        lam = (
            -x_mult * np.asarray(dyn, dtype=float).reshape(T, n)
            if dyn is not None
            else np.zeros((T, n))
        )
        nu_E = 0.0
        if md.c_E is not None and md.c_E.dual_value is not None:
            nu_E = max(0.0, u_mult * float(np.asarray(md.c_E.dual_value).reshape(-1)[0]))
        # subgradient from stationarity: nu_E g = -(2 R u + B' lam_{t+1}) + z_ul - z_uu
        grad = 2.0 * u @ sysm.R.T + lam @ sysm.B
        g = np.clip((-grad + z_ul - z_uu) / nu_E, -1.0, 1.0) if nu_E > 0.0 else np.sign(u)
        return {
            "u_lower": z_ul,
            "u_upper": z_uu,
            "x_lower": z_xl,
            "x_upper": z_xu,
            "costate": lam,
            "energy": nu_E,
            "energy_subgradient": g,
        }

    # -- least-violation fallback ---------------------------------------------------
    def _build_phases(self) -> tuple:
        b, T = self.bounds, self.T
        md = _Model(self.system, T, b)
        cons = md.dynamics(md.x0, md.S) + md.input_box()
        state_cons, viol = md.state_bounds(slack=True)
        cons += state_cons
        if b.energy is not None:
            vE = cp.Variable(nonneg=True)  # in input units: r vE in state units
            cons.append(cp.sum(cp.abs(md.U)) <= md.par["E"] + vE)
            viol.append(md.ratio * vE)
        total = cp.sum(cp.hstack(viol)) if viol else cp.Constant(0.0)
        phase1 = cp.Problem(cp.Minimize(total), cons)
        level = cp.Parameter(nonneg=True)
        phase2 = cp.Problem(cp.Minimize(md.objective()), [*cons, total <= level])
        return md, phase1, phase2, level

    def least_violation(self, x0: np.ndarray, S: np.ndarray) -> tuple[np.ndarray | None, str]:
        """Return the least-violation plan ``u`` (shape ``(T, m)``) and a status note.

        Phase 1 minimises the total violation of the state bounds and the energy
        budget subject to the input box; phase 2 returns the cheapest plan whose
        violation is at most the phase-1 minimum plus a relative slack for the
        solver (the first of `LEVEL_RTOLS` for which phase 2 succeeds; both in
        scaled units, see `_Model`). When phase 2 fails for every slack, phase
        1's own minimiser (a least-violation plan too) is returned with the note
        "phase 1 only". ``u`` is ``None`` if phase 1 failed.
        """
        if self._phase is None:
            self._phase = self._build_phases()
        md, phase1, phase2, level = self._phase
        md.set_data(x0, S)
        try:
            _quiet_solve(phase1)
        except (cp.error.SolverError, ValueError, ArithmeticError) as exc:
            return None, f"phase 1: {exc}"
        u1 = md.plan_value()
        if phase1.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or u1 is None:
            return None, f"phase 1: {phase1.status}"
        vmin = max(0.0, float(phase1.value))
        for rtol in LEVEL_RTOLS:
            level.value = vmin + rtol * max(1.0, vmin)
            try:
                _quiet_solve(phase2)
            except (cp.error.SolverError, ValueError, ArithmeticError):
                continue
            u2 = md.plan_value()
            if phase2.status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) and u2 is not None:
                return u2, f"phase 2 {phase2.status} (level slack {rtol:g})"
        return u1, "phase 1 only"


def solve_naive(
    system: InputDrivenSystem, bounds: Bounds, x0: np.ndarray, S: np.ndarray
) -> np.ndarray | None:
    """Build the MPC problem from scratch with constants and solve it with Clarabel.

    This is the benchmark's naive reference (no DPP caching).

    Returns:
        The plan, shape ``(T, m)``, or ``None`` if no solution was found.
    """
    T = bounds.u_lo.shape[0]
    md = _Model(system, T, bounds, parametric=False)
    cons = md.dynamics(x0, S) + md.input_box()
    xs = _flat(md.X[1:])
    for lo_hi, sign in ((bounds.x_lo, -1.0), (bounds.x_hi, 1.0)):
        idx = _finite_index(lo_hi)
        if idx.size:
            cons.append(sign * xs[idx] <= sign * lo_hi.reshape(-1)[idx])
    if bounds.energy is not None:
        cons.append(cp.sum(cp.abs(md.U)) <= bounds.energy)
    prob = cp.Problem(cp.Minimize(md.objective()), cons)
    _quiet_solve(prob)
    return None if md.U.value is None else np.asarray(md.U.value).reshape(T, -1)

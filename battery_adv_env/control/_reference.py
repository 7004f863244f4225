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

import cvxpy as cp
import numpy as np

from battery_adv_env.system import InputDrivenSystem

__all__ = ["Bounds", "ReferenceProblem", "ReferenceSolution", "solve_naive"]

#: Clarabel settings used by the reference (tighter than its defaults).
CLARABEL_OPTIONS = {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10}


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
    """Variables, parameters and constraints shared by the three problems."""

    def __init__(
        self, system: InputDrivenSystem, T: int, bounds: Bounds, *, parametric: bool = True
    ) -> None:
        n, m, p = system.n, system.m, system.p
        self.x0 = cp.Parameter(n) if parametric else None
        self.S = cp.Parameter((T, p)) if parametric else None
        self.X = cp.Variable((T + 1, n))
        self.U = cp.Variable((T, m))
        self.system, self.T, self.bounds = system, T, bounds

    def dynamics(self, x0, S) -> list:
        A, B, C = self.system.A, self.system.B, self.system.C
        X, U = self.X, self.U
        self.init = X[0] == x0
        self.dyn = X[1:] == X[:-1] @ A.T + U @ B.T + S @ C.T
        return [self.init, self.dyn]

    def input_box(self) -> list:
        b = self.bounds
        u = _flat(self.U)
        self.idx_ul, self.idx_uu = _finite_index(b.u_lo), _finite_index(b.u_hi)
        self.c_ul = u[self.idx_ul] >= b.u_lo.reshape(-1)[self.idx_ul] if self.idx_ul.size else None
        self.c_uu = u[self.idx_uu] <= b.u_hi.reshape(-1)[self.idx_uu] if self.idx_uu.size else None
        return [c for c in (self.c_ul, self.c_uu) if c is not None]

    def objective(self) -> cp.Expression:
        FQ, FR = _factor(self.system.Q), _factor(self.system.R)
        return cp.sum_squares(self.X @ FQ) + cp.sum_squares(self.U @ FR)


class ReferenceProblem:
    """The MPC problem in cvxpy, compiled once (DPP), solved with Clarabel.

    Args:
        system: the plant model.
        horizon: the horizon ``T``.
        bounds: validated constraint data.
    """

    def __init__(self, system: InputDrivenSystem, horizon: int, bounds: Bounds) -> None:
        self.system, self.T, self.bounds = system, horizon, bounds
        md = _Model(system, horizon, bounds)
        cons = md.dynamics(md.x0, md.S) + md.input_box()
        b = bounds
        xs = _flat(md.X[1:])
        md.idx_xl, md.idx_xu = _finite_index(b.x_lo), _finite_index(b.x_hi)
        md.c_xl = xs[md.idx_xl] >= b.x_lo.reshape(-1)[md.idx_xl] if md.idx_xl.size else None
        md.c_xu = xs[md.idx_xu] <= b.x_hi.reshape(-1)[md.idx_xu] if md.idx_xu.size else None
        cons += [c for c in (md.c_xl, md.c_xu) if c is not None]
        md.c_E = cp.sum(cp.abs(md.U)) <= b.energy if b.energy is not None else None
        if md.c_E is not None:
            cons.append(md.c_E)
        self.problem = cp.Problem(cp.Minimize(md.objective()), cons)
        self._md = md
        self._phase: tuple | None = None

    # -- the MPC itself -----------------------------------------------------------
    def solve(self, x0: np.ndarray, S: np.ndarray) -> ReferenceSolution:
        """Solve for ``x0`` (shape ``(n,)``) and forecast ``S`` (shape ``(T, p)``); never raises."""
        md = self._md
        md.x0.value, md.S.value = x0, S
        try:
            _quiet_solve(self.problem)
        except (cp.error.SolverError, ValueError, ArithmeticError) as exc:
            return ReferenceSolution("error", None, solver_status=str(exc))
        status = self.problem.status
        iters = int(getattr(self.problem.solver_stats, "num_iters", 0) or 0)
        if status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
            return ReferenceSolution("infeasible", None, solver_status=status, iterations=iters)
        if status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or md.U.value is None:
            return ReferenceSolution("error", None, solver_status=str(status), iterations=iters)
        u = np.asarray(md.U.value, dtype=float).reshape(self.T, self.system.m).copy()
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

        def scatter(con, idx, size, sign=1.0):
            out = np.zeros(size)
            if con is not None and con.dual_value is not None:
                out[idx] = sign * np.asarray(con.dual_value, dtype=float).reshape(-1)
            return out

        z_ul = scatter(md.c_ul, md.idx_ul, T * m).reshape(T, m)
        z_uu = scatter(md.c_uu, md.idx_uu, T * m).reshape(T, m)
        z_xl = scatter(md.c_xl, md.idx_xl, T * n).reshape(T, n)
        z_xu = scatter(md.c_xu, md.idx_xu, T * n).reshape(T, n)
        dyn = md.dyn.dual_value
        lam = -np.asarray(dyn, dtype=float).reshape(T, n) if dyn is not None else np.zeros((T, n))
        nu_E = 0.0
        if md.c_E is not None and md.c_E.dual_value is not None:
            nu_E = max(0.0, float(np.asarray(md.c_E.dual_value).reshape(-1)[0]))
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
        viol = []
        xs = _flat(md.X[1:])
        for lo_hi, sign in ((b.x_lo, -1.0), (b.x_hi, 1.0)):
            idx = _finite_index(lo_hi)
            if idx.size:
                v = cp.Variable(idx.size, nonneg=True)
                cons.append(sign * xs[idx] <= sign * lo_hi.reshape(-1)[idx] + v)
                viol.append(cp.sum(v))
        if b.energy is not None:
            vE = cp.Variable(nonneg=True)
            cons.append(cp.sum(cp.abs(md.U)) <= b.energy + vE)
            viol.append(vE)
        total = cp.sum(cp.hstack(viol)) if viol else cp.Constant(0.0)
        phase1 = cp.Problem(cp.Minimize(total), cons)
        level = cp.Parameter(nonneg=True)
        phase2 = cp.Problem(cp.Minimize(md.objective()), [*cons, total <= level])
        return md, phase1, phase2, level

    def least_violation(self, x0: np.ndarray, S: np.ndarray) -> tuple[np.ndarray | None, str]:
        """Return the least-violation plan ``u`` (shape ``(T, m)``) and a status note.

        Phase 1 minimises the total violation of the state bounds and the energy
        budget subject to the input box; phase 2 returns the cheapest plan whose
        violation is at most the phase-1 minimum (plus ``1e-9`` relative slack
        for the solver). ``u`` is ``None`` if a solver failed.
        """
        if self._phase is None:
            self._phase = self._build_phases()
        md, phase1, phase2, level = self._phase
        md.x0.value, md.S.value = x0, S
        try:
            _quiet_solve(phase1)
            if phase1.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
                return None, f"phase 1: {phase1.status}"
            vmin = max(0.0, float(phase1.value))
            level.value = vmin + 1e-9 * max(1.0, vmin)
            _quiet_solve(phase2)
        except (cp.error.SolverError, ValueError, ArithmeticError) as exc:
            return None, str(exc)
        if phase2.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or md.U.value is None:
            # phase 1's own minimiser is a least-violation plan too
            if md.U.value is None:
                return None, f"phase 2: {phase2.status}"
            return np.asarray(md.U.value, dtype=float).reshape(self.T, -1).copy(), "phase 1 only"
        return np.asarray(md.U.value, dtype=float).reshape(self.T, -1).copy(), str(phase2.status)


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

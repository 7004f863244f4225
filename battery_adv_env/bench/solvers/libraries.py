"""How ``battery-adv bench --solvers`` gives each QP library the instances of `solver_problems`.

Per library, a factory ``make(instance) -> solve(forecast) -> u`` (`daqp_solver`,
`piqp_solver`, ...) sets the library up once on the condensed or sparse QP of
`battery_adv_env.bench.solvers.problems` and then only updates the forecast's
data. `LIBRARIES` lists them, each a `Library` (one column of the table of
`battery_adv_env.bench.solvers.table`: the module, its factory and how it is
used). The libraries are the optional extra ``bench`` and are imported when a
factory runs (`Library.installed` tries the import).
"""

from __future__ import annotations

import importlib
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp

from battery_adv_env.bench.solvers.problems import (
    CondensedQP,
    SolverInstance,
    SparseQP,
    condensed_qp,
    energy_signs,
    sparse_qp,
)

__all__ = [
    "CLARABEL_OPTIONS",
    "LIBRARIES",
    "Library",
    "Solve",
    "clarabel_solver",
    "cvxpy_solver",
    "daqp_model",
    "daqp_solver",
    "osqp_solver",
    "piqp_solver",
    "proxsuite_solver",
]


#: Clarabel's settings, also through cvxpy: at 1e-14 it misses 1e-6 in u for T >= 480; past
#: 50 iterations it only stalls at these tolerances.
CLARABEL_OPTIONS = {"tol_gap_abs": 1e-15, "tol_gap_rel": 1e-15, "tol_feas": 1e-15, "max_iter": 50}

#: ``solve(forecast) -> u``, shape ``(T m,)``, for one library set up for one instance.
Solve = Callable[[np.ndarray], np.ndarray]


def _rows(q: SparseQP) -> tuple[sp.csc_matrix, sp.csc_matrix | None]:
    """The selector ``z -> u`` (``(T m, nz)``) and the budget row ``g' u`` (None without one)."""
    nz, nu = q.P.shape[0], q.iu.size
    select = sp.csc_matrix((np.ones(nu), (np.arange(nu), q.iu)), shape=(nu, nz))
    return select, None if q.g is None else sp.csc_matrix(q.g[None, :] @ select)


def daqp_model(inst: SolverInstance) -> tuple[Any, CondensedQP]:
    """A `daqp.Model` set up on the condensed QP (box as simple bounds), and that QP."""
    import daqp

    qp = condensed_qp(inst)
    energy = qp.g is not None
    A = qp.g[None, :] if energy else np.zeros((0, qp.lo.size))
    model = daqp.Model()
    upper, lower = np.r_[qp.hi, [qp.E] if energy else []], np.r_[qp.lo, [-1e30] if energy else []]
    model.setup(qp.H, qp.f(inst.base), A, upper, lower)
    return model, qp


def daqp_solver(inst: SolverInstance) -> Solve:
    """DAQP on the condensed QP, warm-started from the previous call's working set."""
    model, qp = daqp_model(inst)

    def solve(S: np.ndarray) -> np.ndarray:
        model.update(f=qp.f(S))  # the working set of the previous solve is kept: warm start
        return model.solve()[0]

    return solve


def piqp_solver(inst: SolverInstance) -> Solve:
    """PIQP's sparse solver on the stage-wise QP (set up once, the dynamics' rhs updated)."""
    import piqp

    q = sparse_qp(inst)
    nz = q.P.shape[0]
    lo, hi = np.full(nz, -np.inf), np.full(nz, np.inf)
    lo[q.iu], hi[q.iu] = q.lo, q.hi
    G, hu = _rows(q)[1], None if q.E is None else np.array([q.E])
    solver = piqp.SparseSolver()
    s = solver.settings
    s.eps_abs, s.eps_rel, s.eps_duality_gap_abs, s.eps_duality_gap_rel = 1e-10, 1e-14, 1e-10, 1e-15
    solver.setup(q.P, np.zeros(nz), q.A_eq, q.b(inst.base), G, None, hu, lo, hi)

    def solve(S: np.ndarray) -> np.ndarray:
        solver.update(b=q.b(S))
        solver.solve()
        return solver.result.x[q.iu]

    return solve


def proxsuite_solver(inst: SolverInstance) -> Solve:
    """ProxQP (dense) on the condensed QP, warm-started from the previous result."""
    from proxsuite import proxqp

    qp = condensed_qp(inst)
    model = proxqp.dense.QP(qp.lo.size, 0, 0 if qp.g is None else 1, True)
    s = model.settings
    s.eps_abs, s.eps_rel, s.verbose = 1e-8, 1e-14, False
    # without the gap test a warm start can stop at a non-complementary point 1e-4 away
    s.check_duality_gap, s.eps_duality_gap_abs, s.eps_duality_gap_rel = True, 1e-8, 1e-14
    s.initial_guess = proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
    rows = (None,) * 3 if qp.g is None else (qp.g[None, :], np.array([-1e20]), np.array([qp.E]))
    model.init(qp.H, qp.f(inst.base), None, None, *rows, qp.lo, qp.hi)
    model.solve()  # a first result to warm-start from (without one, proxsuite 0.8 segfaults)

    def solve(S: np.ndarray) -> np.ndarray:
        model.update(g=qp.f(S))
        model.solve()
        return model.results.x.copy()

    return solve


def osqp_solver(inst: SolverInstance) -> Solve:
    """OSQP on the stage-wise QP (KKT factored once), warm-started, polished."""
    import osqp

    q = sparse_qp(inst)
    ne, (select, budget) = q.A_eq.shape[0], _rows(q)
    A = sp.vstack([q.A_eq, select] + ([budget] if budget is not None else []), format="csc")
    lo_e, hi_e = ([], []) if budget is None else ([-np.inf], [q.E])
    lo, hi = np.r_[q.b(inst.base), q.lo, lo_e], np.r_[q.b(inst.base), q.hi, hi_e]
    solver = osqp.OSQP()
    solver.setup(
        sp.triu(q.P, format="csc"), np.zeros(q.P.shape[0]), A, lo, hi, verbose=False,
        eps_abs=1e-6, eps_rel=1e-6, polishing=True, polish_refine_iter=10, max_iter=20_000,
    )  # fmt: skip

    def solve(S: np.ndarray) -> np.ndarray:
        lo[:ne] = hi[:ne] = q.b(S)
        solver.update(l=lo, u=hi)  # the previous primal-dual point stays: warm start
        return solver.solve(raise_error=False).x[q.iu]

    return solve


def clarabel_solver(inst: SolverInstance) -> Solve:
    """Clarabel on the stage-wise QP (set up once, the dynamics' rhs updated)."""
    import clarabel

    q = sparse_qp(inst)
    ne, (select, budget) = q.A_eq.shape[0], _rows(q)
    A = sp.vstack([q.A_eq, -select, select] + ([budget] if budget is not None else []), "csc")
    b = np.r_[q.b(inst.base), -q.lo, q.hi, [] if budget is None else [q.E]]
    cones = [clarabel.ZeroConeT(ne), clarabel.NonnegativeConeT(A.shape[0] - ne)]
    settings = clarabel.DefaultSettings()
    settings.verbose, settings.presolve_enable = False, False  # keeps data updates allowed
    for key, val in CLARABEL_OPTIONS.items():
        setattr(settings, key, val)
    P = sp.triu(q.P, format="csc")
    solver = clarabel.DefaultSolver(P, np.zeros(P.shape[0]), A, b, cones, settings)

    def solve(S: np.ndarray) -> np.ndarray:
        b[:ne] = q.b(S)
        solver.update(b=b)  # same KKT pattern: the symbolic factorisation is reused
        return np.asarray(solver.solve().x)[q.iu]

    return solve


def cvxpy_solver(inst: SolverInstance) -> Solve:
    """The stage-wise problem in cvxpy, compiled once (DPP), solved by Clarabel."""
    import cvxpy as cp

    s, T = inst.system, inst.horizon
    X, U, S_par = cp.Variable((T + 1, s.n)), cp.Variable((T, s.m)), cp.Parameter((T, s.p))
    cons = [X[0] == inst.x0, X[1:] == X[:-1] @ s.A.T + U @ s.B.T + S_par @ s.C.T]
    cons += [inst.u_min <= U, inst.u_max >= U]
    signs = energy_signs(inst, T * s.m)
    if signs is not None:  # the box fixes the signs: ||u||_1 = sign' u
        cons.append(cp.sum(cp.multiply(signs.reshape(T, s.m), U)) <= inst.energy_budget)
    qf, rf = np.linalg.cholesky(s.Q), np.linalg.cholesky(s.R)
    problem = cp.Problem(cp.Minimize(cp.sum_squares(X[1:] @ qf) + cp.sum_squares(U @ rf)), cons)

    def solve(S: np.ndarray) -> np.ndarray:
        S_par.value = S.reshape(T, s.p)
        with warnings.catch_warnings():  # "may be inaccurate": the check against ours decides
            warnings.simplefilter("ignore")
            problem.solve(solver=cp.CLARABEL, **CLARABEL_OPTIONS)  # compiled once (DPP)
        return np.asarray(U.value).reshape(-1)

    return solve


@dataclass(frozen=True)
class Library:
    """One column of the table: the module (and distribution) name, the factory, how it is used."""

    key: str
    module: str
    make: Callable[[SolverInstance], Solve]
    how: str

    def installed(self) -> bool:
        """Whether the library imports (a missing one is reported as "not installed")."""
        try:
            importlib.import_module(self.module)
        except ImportError:
            return False
        return True


LIBRARIES: tuple[Library, ...] = (
    Library("DAQP", "daqp", daqp_solver,
            "condensed dense QP, box as simple bounds, `daqp.Model` set up once (H factored "
            "once); warm: the previous working set is kept"),
    Library("PIQP", "piqp", piqp_solver,
            "sparse stage-wise QP, `SparseSolver` set up once, `update(b=)` per call; eps_abs "
            "1e-10, eps_rel 1e-14 (interior point, no warm start)"),
    Library("ProxQP", "proxsuite", proxsuite_solver,
            "condensed dense QP with box constraints, set up once; warm start from the previous "
            "result; eps_abs 1e-8, eps_rel 1e-14, duality-gap check on (1e-8 / 1e-14)"),
    Library("OSQP", "osqp", osqp_solver,
            "sparse stage-wise QP, set up once (KKT factored once), `update(l=, u=)` per call; "
            "warm start; eps 1e-6, polishing, max_iter 20000"),
    Library("Clarabel", "clarabel", clarabel_solver,
            "sparse stage-wise QP, set up once, `update(b=)` per call; tolerances 1e-15, "
            "max_iter 50 (interior point, no warm start)"),
    Library("cvxpy+Clarabel", "cvxpy", cvxpy_solver,
            "cvxpy DPP problem compiled once (the forecast a parameter), Clarabel with the same "
            "settings"),
)  # fmt: skip

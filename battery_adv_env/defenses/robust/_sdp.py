"""The robust MPC as a semidefinite program (cvxpy + Clarabel): the reference solver.

S-lemma: for ``delta > 0``, ``max_{||d||_2 <= delta} d' H d + 2 g' d <= s`` holds iff
some ``lam >= 0`` makes ``[[lam I - H, -g], [-g', s - lam delta^2]]`` positive
semidefinite. With ``g = N' Qbar x_{1..T}`` affine in ``u`` the robust MPC is
``min J(u, S_hat) + s`` over ``(u, s, lam)`` under that LMI, the input box, the
tightened state bounds and the energy budget. The problem is DPP in
``(x0, S_hat)``, compiled once.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import cvxpy as cp
import numpy as np

__all__ = ["RobustSDP", "SDPSolution", "sdp_multipliers"]

#: Clarabel settings of the reference (tighter than its defaults).
CLARABEL_OPTIONS = {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10}


def _sqrt_psd(mat: np.ndarray) -> np.ndarray:
    vals, vecs = np.linalg.eigh(0.5 * (mat + mat.T))
    keep = vals > 1e-14 * max(1.0, float(np.max(np.abs(vals))))
    return (vecs[:, keep] * np.sqrt(vals[keep])).T


@dataclass
class SDPSolution:
    """Status ("optimal", "inaccurate", "infeasible", "error"), ``u`` (flat), ``lam``, duals."""

    status: str
    u: np.ndarray | None
    lam: float
    duals: dict
    solver_status: str
    iterations: int


class RobustSDP:
    """The SDP of the module docstring for one controller's data.

    Args:
        lifted: the `LiftedSystem` of the horizon.
        Q: shape ``(n, n)``; R: shape ``(m, m)``.
        lo, hi: input bounds, shape ``(T m,)`` (may be infinite).
        x_lo, x_hi: tightened state bounds on ``x_{1..T}``, shape ``(T n,)``.
        energy: the budget or ``None``.
        delta: the radius (> 0).
    """

    def __init__(self, lifted, Q, R, lo, hi, x_lo, x_hi, energy, delta) -> None:
        T = lifted.horizon
        n, m = Q.shape[0], R.shape[0]
        P = lifted.N.shape[1]
        self.x0 = cp.Parameter(n)
        self.S = cp.Parameter(P)
        self.u = cp.Variable(T * m)
        self.lam = cp.Variable(nonneg=True)
        s = cp.Variable()
        Qbar = np.asarray(lifted.Qbar)
        H = lifted.N.T @ Qbar @ lifted.N
        H = 0.5 * (H + H.T)
        xs = lifted.Phi @ self.x0 + lifted.M @ self.u + lifted.N @ self.S
        g = (lifted.N.T @ Qbar) @ xs
        Qh = _sqrt_psd(np.kron(np.eye(T), Q))
        Rh = _sqrt_psd(np.kron(np.eye(T), R))
        self.Q = Q
        objective = cp.sum_squares(Qh @ xs) + cp.sum_squares(Rh @ self.u) + s
        g_col = cp.reshape(g, (P, 1), order="C")
        corner = cp.reshape(s - delta**2 * self.lam, (1, 1), order="C")
        lmi = cp.bmat([[self.lam * np.eye(P) - H, -g_col], [-g_col.T, corner]])
        Z = cp.Variable((P + 1, P + 1), symmetric=True)
        cons = [lmi == Z, Z >> 0]
        self.named: dict[str, tuple[cp.Constraint, np.ndarray]] = {}
        for name, idx, con in (
            ("u_lower", np.flatnonzero(np.isfinite(lo)), lambda i: self.u[i] >= lo[i]),
            ("u_upper", np.flatnonzero(np.isfinite(hi)), lambda i: self.u[i] <= hi[i]),
            ("x_lower", np.flatnonzero(np.isfinite(x_lo)), lambda i: xs[i] >= x_lo[i]),
            ("x_upper", np.flatnonzero(np.isfinite(x_hi)), lambda i: xs[i] <= x_hi[i]),
        ):
            if idx.size:
                c = con(idx)
                cons.append(c)
                self.named[name] = (c, idx)
        if energy is not None:
            c = cp.norm1(self.u) <= energy
            cons.append(c)
            self.named["energy"] = (c, np.zeros(0, dtype=int))
        self.problem = cp.Problem(cp.Minimize(objective), cons)
        self.sizes = {"u": T * m, "x": T * n}

    def solve(self, x0: np.ndarray, S_flat: np.ndarray) -> SDPSolution:
        """Solve for ``x0`` (shape ``(n,)``) and the stacked forecast; never raises."""
        self.x0.value = x0
        self.S.value = S_flat
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                self.problem.solve(solver=cp.CLARABEL, **CLARABEL_OPTIONS)
        except cp.error.SolverError as exc:
            return SDPSolution("error", None, float("nan"), {}, str(exc), 0)
        status = self.problem.status
        stats = self.problem.solver_stats
        iters = int(getattr(stats, "num_iters", 0) or 0)
        if status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
            return SDPSolution("infeasible", None, float("nan"), {}, status, iters)
        if self.u.value is None:
            return SDPSolution("error", None, float("nan"), {}, str(status), iters)
        duals = {}
        for name, (con, idx) in self.named.items():
            if name == "energy":
                duals[name] = float(np.asarray(con.dual_value).reshape(-1)[0])
                continue
            full = np.zeros(self.sizes[name[0]])
            full[idx] = np.asarray(con.dual_value, dtype=float).reshape(-1)
            duals[name] = full
        out = "optimal" if status == cp.OPTIMAL else "inaccurate"
        return SDPSolution(
            out, np.array(self.u.value, dtype=float), float(self.lam.value), duals, status, iters
        )


def sdp_multipliers(duals: dict, T: int, n: int, m: int) -> dict:
    """Return `SDPSolution.duals` in the plan's ``info["multipliers"]`` format (zeros: no row)."""
    mult = {key: (val.reshape(T, -1) if isinstance(val, np.ndarray) else val)
            for key, val in duals.items()}  # fmt: skip
    for key, dim in (("u_lower", 0), ("u_upper", 0), ("x_lower", 1), ("x_upper", 1)):
        mult.setdefault(key, np.zeros((T, m if dim == 0 else n)))
    mult.setdefault("energy", 0.0)
    return mult

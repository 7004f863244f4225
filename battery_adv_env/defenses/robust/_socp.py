"""The robust MPC as a second-order cone program, solved by Clarabel's direct API.

With ``H = N' Qbar N = V diag(h) V'`` the LMI of the S-lemma,
``[[lam I - H, -g], [-g', s - lam delta^2]] >= 0``, is congruent (by
``diag(V, 1)``) to an arrow matrix with diagonal ``lam - h_j`` and border
``ghat = V' g``; by the Schur complement it holds iff ``lam >= h_j`` for all
``j`` and ``s - lam delta^2 >= sum_j ghat_j^2 / (lam - h_j)`` (``0/0 = 0``),
i.e. iff some ``t >= 0`` satisfies ``sum_j t_j <= s - lam delta^2`` and the
rotated cones ``(lam - h_j) t_j >= ghat_j^2``. The SDP is therefore EXACTLY the SOCP::

    min  u' K u + 2 k' u + lam delta^2 + sum_j t_j
    s.t. ||(lam - h_j - t_j, 2 ghat_j(u))||_2 <= lam - h_j + t_j,   j = 1..T p
         the input box, the tightened state bounds, sum |u| <= E

with ``T p`` three-dimensional cones; ``ghat(u) = V' g(0) + (L V)' u`` enters as
variables ``w`` with ``T p`` equality rows, so the cone rows stay sparse.
The matrices are assembled once per controller; a solve sets ``q`` and ``b``.
"""

from __future__ import annotations

from dataclasses import dataclass

import clarabel
import numpy as np
import scipy.sparse as sp

__all__ = ["RobustSOCP", "SOCPSolution", "socp_multipliers"]

SETTINGS = {
    "verbose": False,
    "tol_gap_abs": 1e-9,
    "tol_gap_rel": 1e-9,
    "tol_feas": 1e-9,
    "tol_ktratio": 1e-7,
    "max_iter": 200,
}


@dataclass
class SOCPSolution:
    """Status ("optimal", "inaccurate", "infeasible", "error"), ``u`` (flat), ``lam``, duals."""

    status: str
    u: np.ndarray | None
    lam: float
    duals: dict
    iterations: int
    solver_status: str


class RobustSOCP:
    """The SOCP of the module docstring.

    Args:
        K: shape ``(N, N)``; LV: ``L V`` shape ``(N, P)``; h: eigenvalues of ``H`` ``(P,)``.
        M: the lifted input-to-state map ``(T n, N)``.
        lo, hi: input bounds ``(N,)``; x_lo, x_hi: tightened state bounds ``(T n,)``.
        energy: the budget or ``None``; delta: the radius (> 0).
    """

    def __init__(self, K, LV, h, M, lo, hi, x_lo, x_hi, energy, delta) -> None:
        N, P = LV.shape
        self.N, self.P = N, P
        sigma = np.where(lo >= 0.0, 1.0, np.where(hi <= 0.0, -1.0, 0.0))
        has_E = energy is not None
        free = np.flatnonzero(sigma == 0.0) if has_E else np.zeros(0, dtype=int)
        F = free.size
        self.nvar = nvar = N + 1 + P + F + P  # u, lam, t, v, w = ghat
        iu, il, it, iw = 0, N, N + 1, N + 1 + P + F
        self.has_E = has_E
        blocks, rhs = self._linear_rows(M, lo, hi, x_lo, x_hi, sigma, free)
        cone, self.cone_b_const = _cone_rows(P, nvar, il, it, iw, h)
        # equality rows: w - LV' u = ghat(0)
        j = np.arange(P)
        eq = np.zeros((P, nvar))
        eq[:, iu : iu + N] = -LV.T
        eq[j, iw + j] = 1.0
        self.A = sp.vstack([sp.csr_matrix(eq), *blocks, sp.csr_matrix(cone)], format="csc")
        self.rhs_fixed = rhs
        self.energy = energy
        Pm = sp.lil_matrix((nvar, nvar))
        Pm[:N, :N] = 2.0 * np.triu(K)
        self.Pmat = sp.csc_matrix(Pm)
        self.q_const = np.zeros(nvar)
        self.q_const[il] = delta**2
        self.q_const[it : it + P] = 1.0
        self.cones = [clarabel.ZeroConeT(P), clarabel.NonnegativeConeT(self.n_lin)] + [
            clarabel.SecondOrderConeT(3)
        ] * P
        self.settings = clarabel.DefaultSettings()
        for key, val in SETTINGS.items():
            setattr(self.settings, key, val)
        self.il = il
        self.sigma = sigma

    def _linear_rows(self, M, lo, hi, x_lo, x_hi, sigma, free) -> tuple[list, list]:
        """Return the inequality rows and their fixed right-hand sides; keep their indices.

        The rows: the input box, the tightened state bounds (right-hand sides set
        per solve), ``|u_i| <= v_i`` for the inputs of free sign and the energy budget.
        """
        N, P, F = self.N, self.P, free.size
        blocks, rhs = [], []
        self.hi_idx = np.flatnonzero(np.isfinite(hi))
        self.lo_idx = np.flatnonzero(np.isfinite(lo))
        eye_u = sp.identity(N, format="csr")

        def pad(mat_u, mat_v=None):
            out = sp.hstack(
                [mat_u, sp.csr_matrix((mat_u.shape[0], 1 + P))]
                + ([mat_v] if F else [])
                + [sp.csr_matrix((mat_u.shape[0], P))],
                format="csr",
            )
            return out

        blocks.append(pad(eye_u[self.hi_idx], sp.csr_matrix((self.hi_idx.size, F))))
        rhs.append(hi[self.hi_idx])
        blocks.append(pad(-eye_u[self.lo_idx], sp.csr_matrix((self.lo_idx.size, F))))
        rhs.append(-lo[self.lo_idx])
        self.rh = np.flatnonzero(np.isfinite(x_hi))
        self.rl = np.flatnonzero(np.isfinite(x_lo))
        self.bh, self.bl = x_hi[self.rh], x_lo[self.rl]
        blocks.append(pad(sp.csr_matrix(M[self.rh]), sp.csr_matrix((self.rh.size, F))))
        blocks.append(pad(sp.csr_matrix(-M[self.rl]), sp.csr_matrix((self.rl.size, F))))
        self.state_rows = slice(self.hi_idx.size + self.lo_idx.size, None)
        n_lin = self.hi_idx.size + self.lo_idx.size + self.rh.size + self.rl.size
        if F:
            sel = eye_u[free]
            ev = sp.identity(F, format="csr")
            blocks.append(pad(sel, -ev))
            blocks.append(pad(-sel, -ev))
            rhs += [np.zeros(F), np.zeros(F)]
            n_lin += 2 * F
        if self.has_E:
            row = np.concatenate([sigma, np.zeros(1 + P), np.ones(F), np.zeros(P)])
            row = sp.csr_matrix(row[None, :])
            blocks.append(row)
            n_lin += 1
        self.n_lin = n_lin
        return blocks, rhs

    def _b(self, free_state: np.ndarray, gh0: np.ndarray) -> np.ndarray:
        parts = [*self.rhs_fixed[:2], self.bh - free_state[self.rh], free_state[self.rl] - self.bl]
        parts += self.rhs_fixed[2:]
        if self.has_E:
            parts.append([self.energy])
        return np.concatenate([gh0, *parts, self.cone_b_const])

    def solve(self, k: np.ndarray, gh0: np.ndarray, free_state: np.ndarray) -> SOCPSolution:
        """Solve for ``k = k(x0, S_hat)``, ``gh0 = V' g(0)``, ``free_state = Phi x0 + N S_hat``."""
        q = self.q_const.copy()
        q[: self.N] = 2.0 * k
        b = self._b(free_state, gh0)
        try:
            # a fresh solver per call: an updated one is not bit-for-bit reproducible
            solver = clarabel.DefaultSolver(self.Pmat, q, self.A, b, self.cones, self.settings)
            sol = solver.solve()
        except Exception as exc:
            return SOCPSolution("error", None, float("nan"), {}, 0, str(exc))
        status = str(sol.status)
        iters = int(sol.iterations)
        x = np.asarray(sol.x)
        z = np.asarray(sol.z)
        if "Infeasible" in status and "Almost" not in status:
            return SOCPSolution("infeasible", None, float("nan"), {}, iters, status)
        if "Solved" not in status or not np.all(np.isfinite(x)):
            return SOCPSolution("error", None, float("nan"), {}, iters, status)
        out = "optimal" if status == "Solved" else "inaccurate"
        return SOCPSolution(
            out, x[: self.N].copy(), float(x[self.il]), self._duals(z), iters, status
        )

    def _duals(self, z: np.ndarray) -> dict:
        n_hi, n_lo = self.hi_idx.size, self.lo_idx.size
        n_rh, n_rl = self.rh.size, self.rl.size
        cuts = self.P + np.cumsum([0, n_hi, n_lo, n_rh, n_rl])
        out = {}
        for name, idx, _size, c in (
            ("u_upper", self.hi_idx, self.N, 0),
            ("u_lower", self.lo_idx, self.N, 1),
            ("x_upper", self.rh, None, 2),
            ("x_lower", self.rl, None, 3),
        ):
            out[name] = (idx, z[cuts[c] : cuts[c + 1]].copy())
        out["energy"] = float(z[self.P + self.n_lin - 1]) if self.has_E else 0.0
        return out


def _cone_rows(P: int, nvar: int, il: int, it: int, iw: int, h: np.ndarray):
    """Return the cones' rows ``(lam + t_j - h_j, lam - t_j - h_j, 2 ghat_j)`` (``s = b - A y``).

    Returns:
        ``A``'s cone rows, shape ``(3 P, nvar)``, and their constant ``b``, shape ``(3 P,)``.
    """
    cone = np.zeros((3 * P, nvar))
    j = np.arange(P)
    cone[3 * j, il] = -1.0
    cone[3 * j, it + j] = -1.0
    cone[3 * j + 1, il] = -1.0
    cone[3 * j + 1, it + j] = 1.0
    cone[3 * j + 2, iw + j] = -2.0
    b_const = np.zeros(3 * P)
    b_const[3 * j] = -h
    b_const[3 * j + 1] = -h
    return cone, b_const


def socp_multipliers(duals: dict, T: int, n: int, m: int) -> dict:
    """Return `SOCPSolution.duals` in the plan's ``info["multipliers"]`` format."""
    out = {}
    for name, size in (
        ("u_upper", T * m),
        ("u_lower", T * m),
        ("x_upper", T * n),
        ("x_lower", T * n),
    ):
        idx, val = duals[name]
        full = np.zeros(size)
        full[idx] = val
        out[name] = full.reshape(T, -1)
    out["energy"] = float(duals["energy"])
    return out

"""The dense QP of the robust MPC at a fixed S-lemma multiplier, solved by DAQP.

For ``lam = h_max + t`` fixed (``t > 0``) the robust MPC is the convex QP::

    min_u  u' (K + (L V) W (L V)') u + 2 (k + (L V) W ghat(0))' u,   W = diag(1 / (t + h_max - h))

over the input box, the tightened state bounds (two-sided rows of ``M``) and the energy
budget (one row for inputs of known sign; free-sign inputs get ``v >= |u|`` with the
rows ``u - v <= 0 <= u + v`` and a 1e-10 relative proximal weight on ``v``, harmless
since only the active set is used). At ``t = 0`` (the hard case) the top terms drop
and the equalities ``ghat_top(u) = 0`` join. DAQP (a dual active-set method) is exact
on its active set; its multipliers follow ``grad + A' lam = 0`` in the scale of ``F``.
"""

from __future__ import annotations

import daqp
import numpy as np
from scipy.linalg import lapack

from battery_adv_env.defenses.robust._data import RobustData

__all__ = ["RobustQP"]

_INF = 1e30  #: DAQP's infinity
_potrf, _trtri = lapack.dpotrf, lapack.dtrtri


class RobustQP:
    """The QP of the module docstring for one controller.

    Args:
        data: the controller's `RobustData`.
        M: the lifted input-to-state map, shape ``(T n, T m)``.
        x_lo, x_hi: the tightened state bounds on ``x_{1..T}`` stacked, shape ``(T n,)``.
    """

    def __init__(self, data: RobustData, M: np.ndarray, x_lo: np.ndarray, x_hi: np.ndarray) -> None:
        self.data = data
        h = data.h
        self.hmax = float(h[-1])
        self.gap = np.maximum(self.hmax - h, 0.0)
        self.top = h >= self.hmax - 1e-9 * max(1.0, self.hmax)
        N = data.K.shape[0]
        self.N = N
        has_E = np.isfinite(data.E)
        free = data.free if has_E else np.zeros(0, dtype=int)
        F = free.size
        self.F = F
        rows = np.flatnonzero(np.isfinite(x_lo) | np.isfinite(x_hi))
        self.state_rows = rows
        M = np.asarray(M)
        blocks = [np.hstack([M[rows], np.zeros((rows.size, F))])]
        up = [np.minimum(x_hi[rows], _INF)]
        lo = [np.maximum(x_lo[rows], -_INF)]
        if has_E:
            blocks.append(np.concatenate([data.sigma, np.ones(F)])[None, :])
            up.append([data.E])
            lo.append([-_INF])
            sel = np.zeros((F, N))
            sel[np.arange(F), free] = 1.0
            eye = np.eye(F)
            blocks += [np.hstack([sel, -eye]), np.hstack([sel, eye])]  # u - v <= 0 <= u + v
            up += [np.zeros(F), np.full(F, _INF)]
            lo += [np.full(F, -_INF), np.zeros(F)]
        self.A = np.ascontiguousarray(np.vstack(blocks))
        self.b_up_rest = np.concatenate(up[1:]) if len(up) > 1 else np.zeros(0)
        self.b_lo_rest = np.concatenate(lo[1:]) if len(lo) > 1 else np.zeros(0)
        self.x_hi_rows, self.x_lo_rows = up[0], lo[0]
        self.simple_up = np.concatenate([np.minimum(data.hi, _INF), np.full(F, _INF)])
        self.simple_lo = np.concatenate([np.maximum(data.lo, -_INF), np.zeros(F)])
        self.has_E = has_E
        # the hard-case QP: the equality rows ghat_top(u) = 0
        self.A_hard = np.ascontiguousarray(
            np.vstack([self.A, np.hstack([data.LV[:, self.top].T, np.zeros((self.top.sum(), F))])])
        )
        # per-controller constants of the QP data (2 K: doubling is exact, so
        # 2 K + (L V) (2 W) (L V)' equals 2 (K + (L V) W (L V)') bit for bit)
        self._K2 = 2.0 * np.asarray(data.K, dtype=float)
        self._LV = np.ascontiguousarray(data.LV)
        self._n_top = int(self.top.sum())
        self._hard_sense = np.zeros(N + F + self.A_hard.shape[0], dtype=np.int32)
        if self._n_top:
            self._hard_sense[-self._n_top :] = 5
        self._bu_head = np.concatenate([self.simple_up, np.zeros(rows.size), self.b_up_rest])
        self._bl_head = np.concatenate([self.simple_lo, np.zeros(rows.size), self.b_lo_rest])
        self._rows_slice = slice(N + F, N + F + rows.size)
        self._eye = np.eye(N)  # the Hessian of the factored QP (DAQP leaves it unchanged)

    def weights(self, t: float) -> np.ndarray:
        """Return ``1 / (t + h_max - h)`` (``t = 0``: 0 on the top eigenspace)."""
        if t > 0.0:
            return 1.0 / (t + self.gap)
        w = np.zeros_like(self.gap)
        w[~self.top] = 1.0 / self.gap[~self.top]
        return w

    def solve(
        self, t: float, k, gh0, free_state, warm: dict | None = None
    ) -> tuple[np.ndarray, dict, float] | None:
        """Solve the QP at ``t``; return ``(u, multipliers, psi)``, or None on trouble.

        ``psi = delta^2 - phi'(t)``: ``||d||^2`` (``t > 0``), ``||d_rest||^2 + ||mu_top||^2 / 4``
        (``t = 0``). ``warm``: multipliers (the flat form of `_multipliers`) of a nearby
        problem whose active set DAQP starts from (``t > 0`` only; fewer active-set
        iterations, the same optimum; a failed warm solve is repeated cold).
        """
        N, F = self.N, self.F
        LV = self._LV
        w = self.weights(t)
        G = (LV * (2.0 * w)) @ LV.T
        G += self._K2
        fq = 2.0 * (k + LV @ (w * gh0))
        if F:
            Hq = np.zeros((N + F, N + F))
            Hq[:N, :N] = G
            Hq[N:, N:] = np.eye(F) * (1e-10 * float(np.max(np.diag(G))))
            fq = np.concatenate([fq, np.zeros(F)])
        else:
            Hq = G
        fs = free_state[self.state_rows]
        bu, bl = self._bu_head.copy(), self._bl_head.copy()
        bu[self._rows_slice] = self.x_hi_rows - fs
        bl[self._rows_slice] = self.x_lo_rows - fs
        A = self.A
        sense = None
        if t == 0.0:
            A = self.A_hard
            rhs = -gh0[self.top]
            bu = np.concatenate([bu, rhs])
            bl = np.concatenate([bl, rhs])
            sense = self._hard_sense.copy()
        np.clip(bu, -_INF, _INF, out=bu)
        np.clip(bl, -_INF, _INF, out=bl)
        ds = self._dual_start(warm) if warm is not None and t > 0.0 else None
        out = None
        if t > 0.0 and not F:
            out = self._daqp_factored(Hq, fq, bu, bl, ds)
        if out is None and ds is not None:
            out = self._daqp(Hq, fq, A, bu, bl, sense, ds)
        if out is None:
            out = self._daqp(Hq, fq, A, bu, bl, sense, None)
        if out is None:
            return None
        x, info = out
        lam = np.asarray(info["lam"])
        u = x[:N]
        dv = w * (gh0 + LV.T @ u)
        psi = float(dv @ dv)
        if t == 0.0:
            mu_top = lam[-self._n_top :]
            psi += 0.25 * float(mu_top @ mu_top)
        return u, self._multipliers(lam, free_state.size), psi

    @staticmethod
    def _daqp(Hq, fq, A, bu, bl, sense, dual_start) -> tuple[np.ndarray, dict] | None:
        try:
            if dual_start is None:
                x, _, flag, info = daqp.solve(Hq, fq, A, bu, bl, sense)
            else:
                x, _, flag, info = daqp.solve(Hq, fq, A, bu, bl, sense, dual_start=dual_start)
        except Exception:
            return None
        if flag != 1 or not np.all(np.isfinite(x)):
            return None
        return x, info

    def _daqp_factored(self, Hq, fq, bu, bl, dual_start) -> tuple[np.ndarray, dict] | None:
        """The same QP in ``z = L' u`` (``Hq = L L'`` by LAPACK): Hessian ``I`` for DAQP.

        DAQP's own dense setup factorises ``Hq`` and forms ``L^-T`` with its own loops;
        here LAPACK does it and DAQP gets the rows ``[L^-T; A L^-T]`` (the input
        bounds become general rows, in the same order, so the multipliers keep their
        meaning and scale). ``t > 0`` without free-sign inputs only; None on trouble.
        """
        chol, info = _potrf(Hq, lower=1, clean=1)
        if info != 0:
            return None
        inv, info = _trtri(chol, lower=1, overwrite_c=1)
        if info != 0:
            return None
        rinv = inv.T  # u = L^-T z
        Az = np.vstack([rinv, self.A @ rinv])
        out = self._daqp(self._eye, inv @ fq, Az, bu, bl, None, dual_start)
        if out is None:
            return None
        u = rinv @ out[0]
        if not np.all(np.isfinite(u)):
            return None
        return u, out[1]

    def _dual_start(self, mult: dict) -> np.ndarray:
        """DAQP's multiplier vector (``t > 0`` rows) of the flat multipliers ``mult``."""
        N, F, rows = self.N, self.F, self.state_rows
        lam = np.zeros(N + F + self.A.shape[0])
        up, low = mult["u_upper"], mult["u_lower"]
        lam[:N] = np.asarray(up, dtype=float) - np.asarray(low, dtype=float)
        xu = np.asarray(mult["x_upper"], dtype=float).reshape(-1)
        xl = np.asarray(mult["x_lower"], dtype=float).reshape(-1)
        lam[self._rows_slice] = xu[rows] - xl[rows]
        if self.has_E:
            lam[N + F + rows.size] = float(mult["energy"])
        lam[~np.isfinite(lam)] = 0.0
        return lam

    def _multipliers(self, lam: np.ndarray, n_states: int) -> dict:
        N, F = self.N, self.F
        box = lam[:N]
        rows = lam[N + F : N + F + self.state_rows.size]
        xu, xl = np.zeros(n_states), np.zeros(n_states)
        xu[self.state_rows] = np.maximum(rows, 0.0)
        xl[self.state_rows] = np.maximum(-rows, 0.0)
        energy = float(lam[N + F + self.state_rows.size]) if self.has_E else 0.0
        return {
            "u_upper": np.maximum(box, 0.0),
            "u_lower": np.maximum(-box, 0.0),
            "x_upper": xu,
            "x_lower": xl,
            "energy": max(energy, 0.0),
        }

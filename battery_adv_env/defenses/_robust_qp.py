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

from battery_adv_env.defenses._robust_jacobian import RobustData

__all__ = ["RobustQP"]

_INF = 1e30  #: DAQP's infinity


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

    def weights(self, t: float) -> np.ndarray:
        """Return ``1 / (t + h_max - h)`` (``t = 0``: 0 on the top eigenspace)."""
        if t > 0.0:
            return 1.0 / (t + self.gap)
        w = np.zeros_like(self.gap)
        w[~self.top] = 1.0 / self.gap[~self.top]
        return w

    def solve(self, t: float, k, gh0, free_state) -> tuple[np.ndarray, dict, float] | None:
        """Solve the QP at ``t``; return ``(u, multipliers, psi)``, or None on trouble.

        ``psi = delta^2 - phi'(t)``: ``||d||^2`` (``t > 0``), ``||d_rest||^2 + ||mu_top||^2 / 4``
        (``t = 0``).
        """
        d, N, F = self.data, self.N, self.F
        w = self.weights(t)
        Hq = np.zeros((N + F, N + F))
        Hq[:N, :N] = 2.0 * (d.K + (d.LV * w) @ d.LV.T)
        fq = np.zeros(N + F)
        fq[:N] = 2.0 * (k + d.LV @ (w * gh0))
        if F:
            Hq[N:, N:] = np.eye(F) * (1e-10 * float(np.max(np.diag(Hq)[:N])))
        fs = free_state[self.state_rows]
        b_up = [self.simple_up, self.x_hi_rows - fs, self.b_up_rest]
        b_lo = [self.simple_lo, self.x_lo_rows - fs, self.b_lo_rest]
        A = self.A
        sense = None
        if t == 0.0:
            A = self.A_hard
            rhs = -gh0[self.top]
            b_up.append(rhs)
            b_lo.append(rhs)
            sense = np.zeros(N + F + A.shape[0], dtype=np.int32)
            sense[-rhs.size :] = 5
        bu = np.clip(np.concatenate(b_up), -_INF, _INF)
        bl = np.clip(np.concatenate(b_lo), -_INF, _INF)
        try:
            x, _, flag, info = daqp.solve(Hq, fq, A, bu, bl, sense)
        except Exception:
            return None
        if flag != 1 or not np.all(np.isfinite(x)):
            return None
        lam = np.asarray(info["lam"])
        u = x[:N]
        dv = w * (gh0 + d.LV.T @ u)
        psi = float(dv @ dv)
        if t == 0.0:
            mu_top = lam[-int(self.top.sum()) :]
            psi += 0.25 * float(mu_top @ mu_top)
        return u, self._multipliers(lam, free_state.size), psi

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

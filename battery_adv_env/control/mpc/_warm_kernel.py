"""Warm-started batch solves for box-constrained MPC: guess the active set, solve, certify.

`warm_solve_batch` takes, for each of N problems, a guess of which inputs sit at a
bound (``ucodes``: the previous step's solution shifted by one step, say),
solves the equality-constrained QP on that guess exactly
(`battery_adv_env.control.qp.active_set.active_set_rounds`, the MPC
kernel's own polish rounds) and accepts the result only when its scale-aware KKT residual
(`battery_adv_env.control.qp.kkt_measure`) is at most ``tol``, the
kernel's optimality test: an accepted plan is then the (unique) optimum. For
problems with input bounds only (no state bounds, no energy budget).

Kept in its own module for numba's on-disk cache (see
`battery_adv_env.control.mpc._batch_kernel`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from battery_adv_env.control.qp import kkt_measure
from battery_adv_env.control.qp.active_set import active_set_rounds

__all__ = ["warm_solve_batch"]


@njit(cache=True, error_model="numpy", nogil=True)
def warm_solve_batch(A, B, C, Q2, R2, ulo, uhi, xlo, xhi, X0, S, ucodes, tol, rounds, U, ok, n, m):
    """Solve problem ``k`` from the active set ``ucodes[k]``; set ``ok[k]`` and ``U[k]``.

    Each round solves on the current active set; a free input outside the box
    or a bound multiplier of the wrong sign corrects it (primal-dual active-set
    step, at most ``rounds`` times), else the KKT residual decides. ``ucodes``
    is updated in place to the last active set tried.

    Args (shapes): ``ulo``/``uhi`` ``(T, m)``; ``xlo``/``xhi`` ``(T+1, n)`` (all
    infinite: no state bounds); ``X0`` ``(N, n)``; ``S`` ``(N, T, p)``; ``ucodes``
    ``(N, T, m)`` int64 with the codes of ``polish_solve`` (0 free, 1 at ``ulo``,
    2 at ``uhi``, 4 fixed); ``U`` ``(N, T, m)`` and ``ok`` ``(N,)`` bool are filled.
    """
    N = X0.shape[0]
    T = ulo.shape[0]
    p = C.shape[1]
    gsign = np.zeros((T, m))
    no_rows = np.zeros(0, dtype=np.int64)
    no_vals = np.zeros(0)
    no_act = np.zeros(0, dtype=np.bool_)
    epi = np.zeros((T, m), dtype=np.bool_)
    c = np.empty((T, n))
    x = np.empty((T + 1, n))
    for k in range(N):
        for t in range(T):
            for i in range(n):
                acc = 0.0
                for j in range(p):
                    acc += C[i, j] * S[k, t, j]
                c[t, i] = acc
        # exact sign tests (tolerances 0), and the KKT residual decides (not stationarity)
        res = active_set_rounds(A, B, Q2, R2, c, X0[k], ulo, uhi, np.inf, False, no_rows, no_rows,
                                no_vals, no_vals, epi, ucodes[k], gsign, no_act, False, 0.0, 0.0,
                                rounds + 1, np.inf, n, m)  # fmt: skip
        ok[k] = False
        if res[0]:
            kkt = kkt_measure(
                A, B, Q2, R2, c, X0[k], ulo, uhi, xlo, xhi, np.inf, res[1], res[3], res[4],
                res[5], res[6], res[7], 0.0, res[9], x, n, m,
            )  # fmt: skip
            if kkt <= tol:
                ok[k] = True
                U[k] = res[1]

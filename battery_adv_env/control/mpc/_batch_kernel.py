"""The numba loop running the MPC kernel over a batch of problems (releases the GIL).

Kept apart from `battery_adv_env.control.mpc.batch` because numba caches compiled
functions keyed by their source file: editing the Python logic there must not
force the (minutes-long) recompile of these loops, which have the MPC kernel
compiled in. After an edit of `battery_adv_env.control.qp`, delete this
module's numba cache (``__pycache__/_batch_kernel.*.nbi|nbc``): numba does not
track the callee, and the tests (batch against single plans) catch a stale one.

`solve_serial` takes ``prob``, the controller's constant data (the arguments of
``solve_mpc`` but ``x0`` and ``S``), the batch ``X0`` ``(N, n)`` and ``S``
``(N, T, p)``, and fills, for problem ``i``: ``out_i[i] = (code, iterations,
polished)``, ``out_f[i] = (nuE, kkt, objective, violation)`` and the rows ``i`` of
``U, X, LAM, ZUL, ZUU, ZXL, ZXU, G`` (the kernel's ``u, x, lam, zul, zuu, zxl, zxu,
g``), with the options of `MPCController.plan` (tol 1e-10, 60 iterations, polish).
"""

from __future__ import annotations

from numba import njit

from battery_adv_env.control.qp import solve_mpc

__all__ = ["solve_serial"]


@njit(cache=True, error_model="numpy")
def _solve_one(i, prob, X0, S, out_i, out_f, U, X, LAM, ZUL, ZUU, ZXL, ZXU, G, n, m):
    (A, B, C, Q2, R2, ulo, uhi, xlo, xhi, E, kind, idx, sgn, h, esg, fixed, ufixv, trace,
     opts) = prob  # fmt: skip
    res = solve_mpc(
        A, B, C, Q2, R2, ulo, uhi, xlo, xhi, E, X0[i], S[i], kind, idx, sgn, h, esg, fixed,
        ufixv, 1e-10, 60, True, trace, opts, n, m,
    )  # fmt: skip
    out_i[i, 0] = res[0]
    out_i[i, 1] = res[1]
    out_i[i, 2] = 1 if res[12] else 0
    U[i] = res[2]
    X[i] = res[3]
    LAM[i] = res[4]
    ZUL[i] = res[5]
    ZUU[i] = res[6]
    ZXL[i] = res[7]
    ZXU[i] = res[8]
    G[i] = res[10]
    out_f[i, 0] = res[9]
    out_f[i, 1] = res[11]
    out_f[i, 2] = res[14]
    out_f[i, 3] = res[15]


@njit(cache=True, error_model="numpy", nogil=True)
def solve_serial(prob, X0, S, out_i, out_f, U, X, LAM, ZUL, ZUU, ZXL, ZXU, G, n, m):
    """Solve the N problems one after the other, without the GIL (see the module docstring).

    Threads may run it on disjoint slices of one batch: the kernel allocates its
    own workspaces and only reads the shared ``prob``.
    """
    for i in range(X0.shape[0]):
        _solve_one(i, prob, X0, S, out_i, out_f, U, X, LAM, ZUL, ZUU, ZXL, ZXU, G, n, m)

"""The cold solve, the KKT certificate and the objective, on a packed problem.

Thin callers of the compiled kernels (`battery_adv_env.control.kernels`): they
allocate the outputs, call, and hand back numpy views. The warm start and the
batch loops call the kernels directly (`battery_adv_env.control.mpc`), because
at a few microseconds a plan every allocation they skip shows.
"""

from __future__ import annotations

import numpy as np

from battery_adv_env.control import kernels
from battery_adv_env.control.qp.packed import result_size, result_views
from battery_adv_env.control.qp.status import default_options

__all__ = ["certificate", "objective_violation", "solve_mpc"]

_NO_TRACE = np.zeros((0, 6))


def solve_mpc(
    fdata: np.ndarray,
    idata: np.ndarray,
    x0: np.ndarray,
    S: np.ndarray,
    *,
    tol: float = 1e-10,
    max_iter: int = 60,
    polish: bool = True,
    trace: np.ndarray | None = None,
    opts: np.ndarray | None = None,
    general: bool = False,
) -> tuple:
    """Solve the packed MPC QP (`pack_problem`) from ``x0`` on forecast ``S`` (shape ``(T, p)``).

    The interior point method of `battery_adv_env.control.qp` runs until its
    relative residuals and gap are below ``tol`` or ``max_iter`` iterations;
    ``polish`` enables the exact active-set polish; ``trace`` (shape ``(k, 6)``)
    records per iteration ``gap, pres, dres, step, centring, polish rounds`` (a
    negative round count is a failed polish); ``opts`` is `default_options`.
    ``general`` runs the code compiled for any dimension even when ``n = m = 1``
    (the two agree; the scalar one is faster).

    Returns:
        ``(code, iterations, u, x, lam, zul, zuu, zxl, zxu, nuE, g, kkt, polished,
        mu, J, violation)``: ``u``, ``zul``, ``zuu``, ``g`` of shape ``(T, m)``;
        ``x``, ``lam``, ``zxl``, ``zxu`` of shape ``(T+1, n)`` (row 0: ``x0`` /
        unused). ``code`` is `CODE_OPTIMAL`, `CODE_INACCURATE`, `CODE_FAILED` or
        `CODE_BAD_INPUT` (a NaN or inf in ``x0`` or ``S``).

    Example:
        >>> import numpy as np
        >>> from battery_adv_env.control.qp import CODE_OPTIMAL, pack_problem
        >>> one, T = np.ones((1, 1)), 3
        >>> lo, hi = np.full((T, 1), -1.0), np.ones((T, 1))
        >>> xb = np.full((T + 1, 1), np.inf)
        >>> fd, idata = pack_problem(one, one, one, one, one, lo, hi, -xb, xb, np.inf,
        ...     np.array([0, 0]), np.array([0, 0]), np.array([-1.0, 1.0]), np.array([1.0, 1.0]),
        ...     np.zeros((T, 1)), np.zeros((T, 1), bool), (3.0, 1e300))
        >>> out = solve_mpc(fd[:], idata, np.zeros(1), np.full((T, 1), 5.0))
        >>> out[0] == CODE_OPTIMAL, float(out[2].min())
        (True, -1.0)
    """
    T, n, m = int(idata[0]), int(idata[1]), int(idata[2])
    buf = np.empty(result_size(T, n, m))
    code, iters, polished, nuE, mu, kkt, J, viol = kernels.solve_mpc(
        fdata, idata, x0, S, tol, max_iter, polish,
        _NO_TRACE if trace is None else trace,
        default_options() if opts is None else opts, buf, general,
    )  # fmt: skip
    u, g, zul, zuu, x, lam, zxl, zxu = result_views(buf, T, n, m)
    return (code, iters, u, x, lam, zul, zuu, zxl, zxu, nuE, g, kkt, polished, mu, J, viol)


def certificate(
    fdata: np.ndarray,
    idata: np.ndarray,
    x0: np.ndarray,
    S: np.ndarray,
    u: np.ndarray,
    lam: np.ndarray,
    zul: np.ndarray,
    zuu: np.ndarray,
    zxl: np.ndarray,
    zxu: np.ndarray,
    nuE: float,
    g: np.ndarray,
) -> tuple[float, float, float, np.ndarray]:
    """``(kkt, J, violation, x)`` of a plan and its multipliers on the packed problem.

    ``lam``, ``zxl``, ``zxu`` have shape ``(T+1, n)`` (row 0 unused); ``x`` is
    the roll-out of ``u`` from ``x0`` on ``S``. The residual is the max of:
    stationarity / gs, primal violation / xs, complementarity / (gs xs),
    negative multipliers / gs, where ``gs`` is ``max(1, largest term of the
    stationarity equations)`` and ``xs`` is ``max(1, largest |u|, |x| or finite
    bound)``; `KKT_OPTIMAL` bounds an optimal plan's.
    """
    T, n = int(idata[0]), int(idata[1])
    x = np.empty((T + 1, n))

    def c(a: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(a, dtype=float)

    kkt, J, viol = kernels.certificate(
        fdata, idata, x0, S, c(u), x, c(lam), c(zul), c(zuu), c(zxl), c(zxu), c(g), float(nuE)
    )
    return kkt, J, viol, x


def objective_violation(
    fdata: np.ndarray, idata: np.ndarray, u: np.ndarray, x: np.ndarray
) -> tuple[float, float]:
    """``(J, violation)``: the cost of Eq. (2) and the excess over the state bounds and budget."""
    return kernels.objective_violation(
        fdata, idata, np.ascontiguousarray(u, dtype=float), np.ascontiguousarray(x, dtype=float)
    )

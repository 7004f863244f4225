"""Building blocks of `battery_adv_env.attacks._qcqp`: the trust-region subproblem and feasibility.

- `trs_max`: ``argmax d' A d + 2 g' d`` over ``||d|| <= delta`` for any symmetric
  ``A`` (the trust-region subproblem, solved exactly: eigendecomposition of
  ``A`` and the secular equation ``||(nu I - A)^-1 g|| = delta``, with the hard case);
- `most_stealthy`: the point of the ball with the least detector statistic;
- `repair` and `local_ascent`: keep a candidate feasible, and improve it.
"""

from __future__ import annotations

import numpy as np
import scipy.optimize

__all__ = ["SAFE", "local_ascent", "most_stealthy", "repair", "stat", "top_space", "trs_max"]

#: Shrink factor that keeps a returned ``d`` strictly inside both constraints despite rounding.
SAFE = 1.0 - 1e-12


def stat(d: np.ndarray, W: np.ndarray, c: np.ndarray) -> float:
    """Return ``(d - c)' W (d - c)``."""
    e = d - c
    return float(e @ W @ e)


def top_space(mat: np.ndarray, rtol: float = 1e-10) -> tuple[np.ndarray, np.ndarray]:
    """Return the eigenvalues and eigenvectors of ``mat`` in its top eigenvalue cluster."""
    vals, vecs = np.linalg.eigh(mat)
    scale = max(float(np.abs(vals).max()), 1e-300)
    keep = vals >= vals[-1] - rtol * scale
    return vals[keep], vecs[:, keep]


def trs_max(A: np.ndarray, g: np.ndarray, delta: float) -> np.ndarray:
    """Return a global maximiser of ``d' A d + 2 g' d`` over ``||d|| <= delta``.

    In the eigenbasis of ``A`` the maximiser is ``y_i = g_i / (nu - lam_i)`` with
    ``nu >= max(lam_max, 0)`` and ``||y|| = delta`` unless ``A`` is negative
    definite with its free maximiser inside the ball. The root is found in
    ``s = nu - nu_min > 0`` on a log scale with the denominators formed as
    ``s + (nu_min - lam_i)``, which keeps the near-hard case (``g`` almost
    orthogonal to the top eigenvector, ``s`` tiny) accurate.

    Example:
        >>> d = trs_max(np.diag([1.0, -1.0]), np.array([0.0, 1.0]), 2.0)
        >>> np.round(d, 6).tolist()
        [1.936492, 0.5]
    """
    if delta == 0.0:
        return np.zeros_like(g)
    lam, Q = np.linalg.eigh(A)
    gt = Q.T @ g
    top = float(lam[-1])
    if top < 0.0 and float(np.linalg.norm(gt / lam)) <= delta:
        return Q @ (gt / -lam)  # concave: the free maximiser lies in the ball
    base = max(top, 0.0)
    gaps = base - lam  # >= 0, exactly 0 on the top eigenvalue when base == top
    zero = gaps <= 0.0
    if np.all(np.abs(gt[zero]) <= 1e-14 * max(float(np.linalg.norm(gt)), 1e-300)):
        y = np.where(zero, 0.0, gt / np.where(zero, 1.0, gaps))
        rest = float(y @ y)
        if rest <= delta**2:  # the hard case: fill the ball along the top eigenvector
            y[int(np.argmax(zero))] = np.sqrt(delta**2 - rest)
            return Q @ y

    def excess(log_s: float) -> float:
        return float(np.log(np.linalg.norm(gt / (np.exp(log_s) + gaps)))) - np.log(delta)

    hi = np.log(float(np.linalg.norm(gt)) / delta + 1e-300)
    lo = hi - 1.0
    while excess(lo) < 0.0 and lo > -750.0:
        lo -= 2.0 * (hi - lo)
    if excess(hi) > 0.0 or excess(lo) < 0.0:  # pragma: no cover - the bracket always holds
        raise RuntimeError("the trust-region secular equation lost its bracket")
    log_s = scipy.optimize.brentq(excess, lo, hi, xtol=1e-15, rtol=1e-15, maxiter=500)
    y = gt / (np.exp(log_s) + gaps)
    return Q @ (y * (delta / float(np.linalg.norm(y))))


def most_stealthy(delta: float, W: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Return ``argmin (d - c)' W (d - c)`` over ``||d|| <= delta``, shrunk by `SAFE` (convex)."""
    if float(c @ c) <= (delta * SAFE) ** 2:
        return c.copy()
    return trs_max(-W, W @ c, delta) * SAFE


def repair(d: np.ndarray, anchor: np.ndarray, delta: float, W, tau: float, c) -> np.ndarray:
    """Return the feasible point of the segment ``anchor -> d`` nearest ``d`` (bisection).

    ``anchor`` must be feasible; the constraints are tested with the margin `SAFE`.
    """

    def ok(x: np.ndarray) -> bool:
        return float(x @ x) <= (delta * SAFE) ** 2 and stat(x, W, c) <= tau * SAFE

    if ok(d):
        return d
    lo, hi = 0.0, 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(anchor + mid * (d - anchor)) else (lo, mid)
    return anchor + lo * (d - anchor)


def local_ascent(psi, delta: float, W, tau: float, c, start, anchor) -> np.ndarray:
    """Return a feasible local maximiser of ``d' Psi d`` near ``start`` (SLSQP, then `repair`)."""
    cons = [
        {"type": "ineq", "fun": lambda d: delta**2 - d @ d, "jac": lambda d: -2.0 * d},
        {"type": "ineq", "fun": lambda d: tau - stat(d, W, c), "jac": lambda d: -2.0 * W @ (d - c)},
    ]
    # scipy-stubs' overloads of minimize leave mypy unable to type these lambdas
    res = scipy.optimize.minimize(  # type: ignore[call-overload]
        lambda d: -float(d @ psi @ d),
        start,
        jac=lambda d: -2.0 * psi @ d,
        constraints=cons,
        method="SLSQP",
        options={"maxiter": 200, "ftol": 1e-14},
    )
    out = repair(np.asarray(res.x, dtype=float), anchor, delta, W, tau, c)
    return out if out @ psi @ out >= start @ psi @ start else start

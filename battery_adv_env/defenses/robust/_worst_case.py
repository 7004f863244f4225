"""The worst case of a convex quadratic over a Euclidean ball (trust-region subproblem).

``max_{||d||_2 <= delta} d' H d + 2 g' d`` with ``H = V diag(h) V'`` positive
semidefinite equals ``min_{lam >= h_max} phi(lam)``, ``phi(lam) = lam delta^2 +
sum_j ghat_j^2 / (lam - h_j)`` (``ghat = V' g``): the S-lemma is exact for one
quadratic constraint. ``phi(lam)`` is an upper bound for EVERY ``lam > h_max``
(weak duality) and ``d(lam) = (lam I - H)^-1 g`` attains it when ``||d|| = delta``.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["trust_region"]


def trust_region(
    gh: np.ndarray, h: np.ndarray, V: np.ndarray, delta: float, lam0: float | None = None
) -> tuple[float, float, np.ndarray, float]:
    """Return ``(upper, lower, d, lam)`` for ``max_{||d|| <= delta} d' H d + 2 g' d``.

    ``upper = phi(lam)`` is a guaranteed upper bound (any ``lam > h_max``),
    ``lower`` the value at the returned feasible ``d`` (shape ``(P,)``,
    ``||d|| <= delta``); they agree to rounding, also in the "hard case" (``g``
    orthogonal to the top eigenspace: ``d`` is completed along a top
    eigenvector). The secular equation ``||d(lam)|| = delta`` is solved in
    ``t = lam - h_max`` (so ``lam - h_j = t + (h_max - h_j)`` keeps its digits
    near the pole) by Newton on ``1 / ||d||`` safeguarded by geometric bisection.
    """
    hmax = float(h[-1])
    gaps = np.maximum(hmax - h, 0.0)
    g2 = gh * gh
    gnorm = float(np.sqrt(g2.sum()))
    if gnorm == 0.0 or delta == 0.0:
        top = np.zeros_like(gh)
        top[-1] = delta
        return hmax * delta**2, hmax * delta**2, V @ top, hmax

    lo, hi = 0.0, gnorm / delta  # ||d(hi)|| <= delta; ||d|| decreases in t
    t = hi if lam0 is None or not lam0 > hmax else min(max(lam0 - hmax, 1e-300), hi)
    delta2, inv_delta = delta**2, 1.0 / delta
    for _ in range(200):
        s = t + gaps
        n2 = float(g2 @ (1.0 / s**2))
        if n2 > delta2:
            lo = t
        else:
            hi = t
        w = 1.0 / s
        dn2 = -2.0 * float(g2 @ w**3)
        # math.sqrt and ** on floats: the same IEEE results as numpy's, without its overhead
        step = -(1.0 / math.sqrt(n2) - inv_delta) / (-0.5 * dn2 / n2**1.5)
        new = t + step
        if not lo < new < hi:
            new = math.sqrt(lo * hi) if lo > 0.0 else 0.5 * hi
        if abs(new - t) <= 4e-16 * t or hi - lo <= 4e-16 * hi:
            t = new
            break
        t = new
    w = 1.0 / (t + gaps)
    upper = (hmax + t) * delta**2 + float(g2 @ w)
    dh = w * gh
    norm = float(np.sqrt(dh @ dh))
    if norm < delta * (1.0 - 1e-12):
        # hard case: complete d along the top eigenvector to reach the boundary
        j = int(np.argmax(h))
        dh[j] += np.sqrt(max(delta**2 - norm**2, 0.0)) * (1.0 if gh[j] >= 0 else -1.0)
    elif norm > delta:
        dh *= delta / norm
    lower = float(dh @ (h * dh) + 2.0 * gh @ dh)
    return max(upper, lower), lower, V @ dh, hmax + t

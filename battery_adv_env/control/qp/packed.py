"""The packed arrays the compiled kernels read and write: the problem, the warm state, results.

A controller re-plans on nearby problems at tens of microseconds a solve, so
what a call costs matters: the problem's fixed data travel as two flat arrays
(`pack_problem`), the warm start's active set as two more and its kept
factorisations as one (`new_state`), and a result is written into one flat
buffer that `result_views` reads. The kernels (`battery_adv_env.control.kernels`,
C++) read these arrays in place; nothing is converted per call.

Layouts (row-major, shapes as in `battery_adv_env.control.qp.solve.solve_mpc`):
``idata = [T, n, m, p, nc, kind (nc), idx (nc), fixed (T m)]``, ``fdata = [E,
gain, limit, A, B, C, Q2, R2, ulo, uhi, xlo, xhi, sgn (nc), h (nc), esg]``;
state ``state_i = [ucode (T m), xact (nc)]``, ``state_f = [gsign (T m), energy
row binds, tol_p, tol_d, recorded from a cold solve]`` and the cache ``[K, K keys,
K factor slots, the Schur rounds' base factorisation and responses
(`schur_size`), ufix, zx, zu]``: the
factorisations of the last `slot_count` active sets without active state rows,
each keyed by which inputs are fixed, the energy row's signs and
whether it binds (a controller re-planning on nearby problems moves between a
handful of active sets: on the solver benchmark's hot loop 300 forecasts have 3
distinct ones); the result buffer ``[u, g, zul, zuu (T m each), x, lam, zxl, zxu
((T + 1) n each; row 0 of the last three unused)]``.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "SCHUR_MAX_INPUTS",
    "SLOTS",
    "cache_size",
    "new_state",
    "pack_problem",
    "result_size",
    "result_views",
    "schur_size",
    "slot_count",
]

#: Factorisations kept per controller (fewer when one is large, see `slot_count`).
SLOTS = 4
#: Floats the slots of one controller may take together (2 MiB).
_MAX_FLOATS = 2**18


def _factor_size(T: int, n: int, m: int) -> int:
    """Floats of a Riccati factor ``(P, Huu, Lc, Kg, Acl)`` (``csrc/riccati.hpp``)."""
    return (T + 1) * n * n + 2 * T * m * m + T * m * n + T * n * n


def _slot_size(T: int, n: int, m: int) -> int:
    """Floats of one slot: the factor, then the energy row's responses ``U, X, L``."""
    return _factor_size(T, n, m) + T * m + 2 * (T + 1) * n


def slot_count(T: int, n: int, m: int) -> int:
    """How many factorisations a controller of these sizes keeps (1 to `SLOTS`).

    Example:
        >>> slot_count(120, 1, 1), slot_count(120, 16, 16)
        (4, 1)
    """
    return max(1, min(SLOTS, _MAX_FLOATS // _slot_size(T, n, m)))


def cache_size(T: int, n: int, m: int) -> int:
    """Length of the factor cache's part of the cache array (`slot_count` keys and slots)."""
    K = slot_count(T, n, m)
    return 1 + K * (2 + 2 * T * m) + K * _slot_size(T, n, m)


def pack_problem(
    A, B, C, Q2, R2, ulo, uhi, xlo, xhi, E, kind, idx, sgn, h, esg, fixed, screen
) -> tuple[np.ndarray, np.ndarray]:
    """Pack a controller's fixed kernel data into ``(fdata, idata)`` (see the layouts).

    ``screen`` is ``(gain, limit)`` of
    `battery_adv_env.system.InputDrivenSystem.safe_drive`: inputs with
    ``max|x0| + gain max|S| > limit`` are left to the caller's full checks.

    Example:
        >>> import numpy as np
        >>> one = np.ones((1, 1))
        >>> lo, hi = np.zeros((2, 1)), np.ones((2, 1))
        >>> fd, idata = pack_problem(one, one, one, one, one, lo, hi, np.zeros((3, 1)),
        ...     np.ones((3, 1)), np.inf, np.zeros(0, int), np.zeros(0, int), np.zeros(0),
        ...     np.zeros(0), hi, np.zeros((2, 1), bool), (2.0, 1e300))
        >>> idata[:5].tolist(), fd.size
        ([2, 1, 1, 1, 0], 20)
    """
    T, m = ulo.shape
    n, p = C.shape
    floats = [np.array([E, screen[0], screen[1]], dtype=float)]
    floats += [np.asarray(a, dtype=float).ravel() for a in (A, B, C, Q2, R2, ulo, uhi, xlo, xhi)]
    floats += [np.asarray(a, dtype=float).ravel() for a in (sgn, h, esg)]
    ints = [np.array([T, n, m, p, kind.size], dtype=np.int64), kind, idx, fixed.ravel()]
    return np.concatenate(floats), np.concatenate([np.asarray(a, np.int64).ravel() for a in ints])


def result_size(T: int, n: int, m: int) -> int:
    """Length of a result buffer (`result_views`)."""
    return 4 * T * m + 4 * (T + 1) * n


#: Problems with at most this many input entries ``T m`` keep the Schur rounds' responses.
SCHUR_MAX_INPUTS = 512


def schur_size(T: int, n: int, m: int) -> int:
    """Length of the Schur rounds' part of the cache array (0 above `SCHUR_MAX_INPUTS`).

    The base factorisation (only the inputs with ``u_lo == u_hi`` fixed), the
    responses to a unit cost on each input (u and costate parts) as they are
    met, and the energy row's response (``csrc/schur.hpp``).

    Example:
        >>> schur_size(24, 1, 1) > 0, schur_size(1000, 1, 1)
        (True, 0)
    """
    k, s = T * m, (T + 1) * n
    if k > SCHUR_MAX_INPUTS:
        return 0
    return 2 + _factor_size(T, n, m) + k + k * k + k * s + 2 * k + s


def new_state(T: int, n: int, m: int, nc: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Empty warm-start state arrays ``(state_i, state_f, cache)`` (see the layouts)."""
    slots = cache_size(T, n, m)
    cache = np.zeros(slots + schur_size(T, n, m) + 2 * T * m + (T + 1) * n)
    cache[0] = slot_count(T, n, m)
    return np.zeros(T * m + nc, dtype=np.int64), np.zeros(T * m + 4), cache


def result_views(buf: np.ndarray, T: int, n: int, m: int) -> tuple[np.ndarray, ...]:
    """Views ``(u, g, zul, zuu, x, lam, zxl, zxu)`` of a result buffer (no copies).

    ``buf`` has shape ``(..., result_size(T, n, m))`` (one result, or a batch of
    them); ``u, g, zul, zuu`` get shape ``(..., T, m)`` and ``x, lam, zxl, zxu``
    ``(..., T + 1, n)`` (row 0 of the last three unused).

    Example:
        >>> import numpy as np
        >>> views = result_views(np.zeros((5, result_size(3, 2, 1))), 3, 2, 1)
        >>> views[0].shape, views[5].shape
        ((5, 3, 1), (5, 4, 2))
    """
    lead = buf.shape[:-1]
    k, s = T * m, (T + 1) * n
    stage = [buf[..., j * k : (j + 1) * k].reshape(*lead, T, m) for j in range(4)]
    state = [
        buf[..., 4 * k + j * s : 4 * k + (j + 1) * s].reshape(*lead, T + 1, n) for j in range(4)
    ]
    return (*stage, *state)

"""A few Riccati factorisations kept across solves, each keyed by the active set it belongs to.

A controller re-planning on nearby problems (another forecast of the same
window, a sweep, an attack's iterations) moves between a handful of active sets:
on the solver benchmark's hot loop 300 forecasts have 3 distinct ones, and the
active set of a plan was among the last 4 for 91 % of them. The warm start
(`battery_adv_env.control.qp.warm`) solves on the factorisation of each active
set it meets and keeps the last `SLOTS` of them, so a round on an active set seen
before costs one back-substitution instead of a factorisation.

A factorisation depends on the problem's fixed data and on the active set only
through which inputs are fixed, the energy row's sign pattern on the free ones
and whether that row binds: that is the key (`find_slot`). The factor holds no
forecast or state, so a key never goes stale for its controller.

Layout of a cache array (`cache_size`): ``[K, keys (K rows of 2 + 2 T m), K
slots of `slot_size` floats]``; a key row is ``[stamp (0: empty), energy row
binds, fixed (T m), sign (T m)]``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from battery_adv_env.control.qp.views import c_view

__all__ = [
    "SLOTS",
    "cache_size",
    "cache_slots",
    "claim_slot",
    "empty_slots",
    "find_slot",
    "slot_count",
    "slot_views",
    "store_key",
]

#: Factorisations kept per controller (fewer when one is large, see `slot_count`).
SLOTS = 4
#: Floats the slots of one controller may take together (2 MiB).
_MAX_FLOATS = 2**18


@njit(cache=True, error_model="numpy")
def _slot_parts(T, n, m):
    """Sizes of a slot's arrays: the factor ``(P, Huu, Lc, Kg, Acl, pv, kv)``, then ``U, X, L``."""
    return ((T + 1) * n * n, T * m * m, T * m * m, T * m * n, T * n * n, (T + 1) * n, T * m,
            T * m, (T + 1) * n, (T + 1) * n)  # fmt: skip


def _slot_size(T: int, n: int, m: int) -> int:
    return sum(_slot_parts(T, n, m))


def slot_count(T: int, n: int, m: int) -> int:
    """How many factorisations a controller of these sizes keeps (1 to `SLOTS`).

    Example:
        >>> slot_count(120, 1, 1), slot_count(120, 16, 16)
        (4, 1)
    """
    return max(1, min(SLOTS, _MAX_FLOATS // _slot_size(T, n, m)))


def cache_size(T: int, n: int, m: int) -> int:
    """Length of the cache array for `slot_count` slots."""
    K = slot_count(T, n, m)
    return 1 + K * (2 + 2 * T * m) + K * _slot_size(T, n, m)


@njit(cache=True, error_model="numpy", inline="always")
def cache_slots(cache, T, n, m):
    """Views ``(keys, facK, coupK)`` of a cache array (a leading slot axis on every array)."""
    K = int(cache[0])
    w = 2 + 2 * T * m
    keys = c_view(cache[1 : 1 + K * w], (K, w))
    shapes = _slot_parts(T, n, m)
    o = np.empty(len(shapes) + 1, dtype=np.int64)
    o[0] = 1 + K * w
    for i in range(len(shapes)):
        o[i + 1] = o[i] + K * shapes[i]
    facK = (c_view(cache[o[0] : o[1]], (K, T + 1, n, n)), c_view(cache[o[1] : o[2]], (K, T, m, m)),
            c_view(cache[o[2] : o[3]], (K, T, m, m)), c_view(cache[o[3] : o[4]], (K, T, m, n)),
            c_view(cache[o[4] : o[5]], (K, T, n, n)), c_view(cache[o[5] : o[6]], (K, T + 1, n)),
            c_view(cache[o[6] : o[7]], (K, T, m)))  # fmt: skip
    coupK = (c_view(cache[o[7] : o[8]], (K, 1, T, m)), c_view(cache[o[8] : o[9]], (K, 1, T + 1, n)),
             c_view(cache[o[9] : o[10]], (K, 1, T + 1, n)))  # fmt: skip
    return keys, facK, coupK


@njit(cache=True, error_model="numpy")
def empty_slots(n, m):
    """A cache with no slot (for rounds that do not keep factorisations)."""
    cache = np.zeros(1)
    return cache_slots(cache, 0, n, m)


@njit(cache=True, error_model="numpy", inline="always")
def slot_views(facK, coupK, s):
    """The factor ``(P, Huu, Lc, Kg, Acl, pv, kv)`` and responses ``(U, X, L)`` of slot ``s``."""
    P, Huu, Lc, Kg, Acl, pv, kv = facK
    U, X, L = coupK
    return (P[s], Huu[s], Lc[s], Kg[s], Acl[s], pv[s], kv[s]), (U[s], X[s], L[s])


@njit(cache=True, error_model="numpy", inline="always")
def find_slot(keys, ucode, gsign, e_act):
    """The slot holding the factorisation of this active set, or -1.

    Slots are compared most recently used first: a plan's first round usually
    meets the active set the previous plan ended on.
    """
    last = np.inf
    for _ in range(keys.shape[0]):  # kept slots by decreasing stamp (empty ones have 0)
        s, top = -1, 0.0
        for q in range(keys.shape[0]):
            if top < keys[q, 0] < last:
                s, top = q, keys[q, 0]
        if s < 0:
            break
        if _matches(keys[s], ucode, gsign, e_act):
            keys[s, 0] = _next_stamp(keys)
            return s
        last = top
    return -1


@njit(cache=True, error_model="numpy", inline="always")
def _matches(row, ucode, gsign, e_act):
    """Whether a key row holds this active set."""
    if row[0] == 0.0 or (row[1] != 0.0) != e_act:
        return False
    T, m = ucode.shape
    k = T * m
    for t in range(T):
        for i in range(m):
            j = t * m + i
            free = ucode[t, i] == 0
            if (row[2 + j] == 0.0) != free or (e_act and free and row[2 + k + j] != gsign[t, i]):
                return False
    return True


@njit(cache=True, error_model="numpy", inline="always")
def _next_stamp(keys):
    top = 0.0
    for s in range(keys.shape[0]):
        top = max(top, keys[s, 0])
    return top + 1.0


@njit(cache=True, error_model="numpy")
def claim_slot(keys):
    """An empty slot, else the least recently used one; its key is cleared."""
    best = 0
    for s in range(keys.shape[0]):
        if keys[s, 0] < keys[best, 0]:
            best = s
    keys[best, 0] = 0.0
    return best


@njit(cache=True, error_model="numpy")
def store_key(keys, s, ucode, gsign, e_act):
    """Mark slot ``s`` as holding the factorisation of this active set (most recent)."""
    T, m = ucode.shape
    k = T * m
    row = keys[s]
    row[1] = 1.0 if e_act else 0.0
    for t in range(T):
        for i in range(m):
            j = t * m + i
            free = ucode[t, i] == 0
            row[2 + j] = 0.0 if free else 1.0
            row[2 + k + j] = gsign[t, i] if free else 0.0
    row[0] = _next_stamp(keys)

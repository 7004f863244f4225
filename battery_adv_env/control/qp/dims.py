"""The solver's entry points by dimension: ``n = m = 1`` compiled with constant sizes.

Every kernel of the solver takes the state and input dimensions ``n, m`` as its
last two arguments (one code path for every size). Called with ``n, m`` from
Python they are run-time integers. The ``*_1`` entry points below pass the
literals ``1, 1`` instead, so numba compiles the same code once more with
constant loop bounds: the loops over the entries of a state or an input
vanish. That is what makes the general code as fast as a hand-written scalar
recursion (`battery-adv bench --solvers` times the result); there is no scalar
copy of any kernel. `kernels_for` picks the entry points for a system.

Example:
    >>> kernels_for(1, 1).solve_mpc.__name__, kernels_for(2, 1).solve_mpc.__name__
    ('solve_mpc_1', 'solve_mpc')
"""

from __future__ import annotations

from typing import Any, NamedTuple

from numba import njit

from battery_adv_env.control.qp.ipm import solve_mpc
from battery_adv_env.control.qp.warm import record_active_set, warm_solve

__all__ = ["Kernels", "kernels_for", "record_active_set_1", "solve_mpc_1", "warm_solve_1"]


@njit(cache=True, error_model="numpy")
def solve_mpc_1(
    A, B, C, Q2, R2, ulo, uhi, xlo, xhi, E, x0, S,
    kind, idx, sgn, h, esg, fixed, ufixv, tol, max_iter, polish, trace, opts, n, m,
):  # fmt: skip
    """`solve_mpc` compiled for ``n = m = 1`` (the ``n, m`` passed are not read)."""
    return solve_mpc(A, B, C, Q2, R2, ulo, uhi, xlo, xhi, E, x0, S, kind, idx, sgn, h, esg,
                     fixed, ufixv, tol, max_iter, polish, trace, opts, 1, 1)  # fmt: skip


@njit(cache=True, error_model="numpy")
def warm_solve_1(fdata, idata, x0, S, state_i, state_f, cache, max_rounds, buf, n, m):
    """`warm_solve` compiled for ``n = m = 1`` (the ``n, m`` passed are not read)."""
    return warm_solve(fdata, idata, x0, S, state_i, state_f, cache, max_rounds, buf, 1, 1)


@njit(cache=True, error_model="numpy")
def record_active_set_1(fdata, idata, u, x, lam, zul, zuu, zxl, zxu, nuE, state_i, state_f, n, m):
    """`record_active_set` compiled for ``n = m = 1`` (the ``n, m`` passed are not read)."""
    record_active_set(fdata, idata, u, x, lam, zul, zuu, zxl, zxu, nuE, state_i, state_f, 1, 1)


class Kernels(NamedTuple):
    """The entry points a controller calls (each takes ``n, m`` as its last arguments)."""

    solve_mpc: Any
    warm_solve: Any
    record_active_set: Any


_SCALAR = Kernels(solve_mpc_1, warm_solve_1, record_active_set_1)
_GENERAL = Kernels(solve_mpc, warm_solve, record_active_set)


def kernels_for(n: int, m: int) -> Kernels:
    """The entry points for a system with ``n`` states and ``m`` inputs."""
    return _SCALAR if (n, m) == (1, 1) else _GENERAL

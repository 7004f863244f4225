"""The fixed data the fast MPC kernels read: the model's matrices, the bounds as arrays, the rows.

`MPCController` builds it once (`kernel_data`) and hands it to every kernel
(`battery_adv_env.control.qp.solve_mpc`, the warm start, the batch loops).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from battery_adv_env.control import qp
from battery_adv_env.control.reference import Bounds
from battery_adv_env.system import InputDrivenSystem

__all__ = ["KernelData", "kernel_data"]


class KernelData(NamedTuple):
    """Private copies of the problem data (packed for the kernels by `MPCController`).

    ``Q2 = 2 Q`` and ``R2 = 2 R``; ``ulo``/``uhi``/``fixed``/``esg``
    have shape ``(T, m)`` (``fixed``: ``u_lo == u_hi``,
    ``esg``: the sign an entry has in ``||u||_1`` when the box decides it, else
    0); ``xlo``/``xhi`` have shape ``(T + 1, n)`` (row 0 unbounded); ``E`` is the
    budget (``inf`` without one). The inequality rows ``(kind, idx, sgn, h)``:
    ``sgn * z[idx] <= h`` with ``z`` the flat inputs (`qp.KIND_U`, `qp.KIND_EPI`)
    or states (`qp.KIND_X`).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    Q2: np.ndarray
    R2: np.ndarray
    fixed: np.ndarray
    ulo: np.ndarray
    uhi: np.ndarray
    xlo: np.ndarray
    xhi: np.ndarray
    E: float
    esg: np.ndarray
    kind: np.ndarray
    idx: np.ndarray
    sgn: np.ndarray
    h: np.ndarray


def _rows(b: Bounds, T: int, n: int, m: int, fixed: np.ndarray, esg: np.ndarray) -> tuple:
    """The inequality rows ``(kind, idx, sgn, h)`` as arrays."""
    rows: list[tuple[int, int, float, float]] = []
    for t in range(T):
        for i in range(m):
            j = t * m + i
            if not fixed[t, i]:
                if np.isfinite(b.u_lo[t, i]):
                    rows.append((qp.KIND_U, j, -1.0, -b.u_lo[t, i]))
                if np.isfinite(b.u_hi[t, i]):
                    rows.append((qp.KIND_U, j, 1.0, b.u_hi[t, i]))
                if b.energy is not None and esg[t, i] == 0.0:
                    rows += [(qp.KIND_EPI, j, 1.0, 0.0), (qp.KIND_EPI, j, -1.0, 0.0)]
        for i in range(n):
            j = (t + 1) * n + i
            if np.isfinite(b.x_lo[t, i]):
                rows.append((qp.KIND_X, j, -1.0, -b.x_lo[t, i]))
            if np.isfinite(b.x_hi[t, i]):
                rows.append((qp.KIND_X, j, 1.0, b.x_hi[t, i]))
    kind, idx, sgn, h = zip(*rows, strict=True) if rows else ((), (), (), ())
    return (np.asarray(kind, dtype=np.int64), np.asarray(idx, dtype=np.int64),
            np.asarray(sgn, dtype=float), np.asarray(h, dtype=float))  # fmt: skip


def kernel_data(system: InputDrivenSystem, b: Bounds, T: int) -> KernelData:
    """The `KernelData` of a controller with these bounds (of `make_bounds`) and horizon."""
    n, m = system.n, system.m
    fixed = np.isfinite(b.u_lo) & (b.u_lo == b.u_hi)
    esg = np.where(b.u_lo >= 0.0, 1.0, np.where(b.u_hi <= 0.0, -1.0, 0.0))
    esg[fixed] = np.where(b.u_lo[fixed] >= 0.0, 1.0, -1.0)
    return KernelData(
        np.array(system.A, dtype=float), np.array(system.B, dtype=float),
        np.array(system.C, dtype=float), np.ascontiguousarray(2.0 * system.Q),
        np.ascontiguousarray(2.0 * system.R), fixed, np.array(b.u_lo), np.array(b.u_hi),
        np.vstack([np.full((1, n), -np.inf), b.x_lo]), np.vstack([np.full((1, n), np.inf), b.x_hi]),
        np.inf if b.energy is None else float(b.energy), esg, *_rows(b, T, n, m, fixed, esg),
    )  # fmt: skip

"""The warm start of `battery_adv_env.control.MPCController.plan` across calls.

Sweeps, the env and the attacks call ``plan`` on a sequence of nearby problems
(the next window, the same window with another forecast), whose active sets
differ in a few entries at most. `WarmStart` keeps the active set of the last
plan the fast solver accepted and starts the next solve from it
(the compiled kernels' ``warm.hpp``: exact solves on the active set and
primal-dual corrections of it). The result is kept only if it passes the same
KKT test as a cold solve (residual <= 1e-8), which makes it the same unique
optimum; otherwise the cold interior point method runs as if there had been no
warm start. So a warm plan equals a cold one to rounding (the tests check 1e-9).
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from typing import Any

import numpy as np

from battery_adv_env.control import kernels, qp
from battery_adv_env.control.base import Plan

__all__ = [
    "WARM_LAYOUT",
    "WARM_ROUNDS",
    "KernelMultipliers",
    "WarmStart",
    "kernel_plan",
    "multipliers_of",
]

#: Active-set rounds a warm start may take before the cold solve takes over.
WARM_ROUNDS = 12
_F64 = np.dtype(np.float64)

#: Version of `WarmStart`'s array layout; a controller unpickled with another rebuilds it.
WARM_LAYOUT = 7


def multipliers_of(lam, zul, zuu, zxl, zxu, nuE, g) -> dict[str, Any]:
    """``info["multipliers"]`` from kernel arrays (``lam``, ``zxl``, ``zxu``: ``x_1 .. x_T``)."""
    return {
        "u_lower": zul,
        "u_upper": zuu,
        "x_lower": zxl,
        "x_upper": zxu,
        "costate": lam,
        "energy": float(nuE),
        "energy_subgradient": g,
    }


def kernel_plan(
    u: np.ndarray, x: np.ndarray, multipliers: Mapping, scalars: tuple, status: str,
    solver: str, warm: bool,
) -> Plan:  # fmt: skip
    """Build the `Plan` of a fast solve.

    Args:
        u: the inputs, shape ``(T, m)``.
        x: the states ``x_0 .. x_T``, shape ``(T + 1, n)``.
        multipliers: ``info["multipliers"]`` (`multipliers_of` or `KernelMultipliers`).
        scalars: ``(iterations, kkt, polished, J, violation)``.
        status: the plan's status.
        solver: ``info["solver"]``.
        warm: ``info["warm_start"]``.
    """
    iters, kkt, polished, obj, viol = scalars
    info = {
        "solver": solver,
        "iterations": int(iters),
        "warm_start": warm,
        "kkt_residual": float(kkt),
        "violation": float(viol),
        "polished": bool(polished),
        "multipliers": multipliers,
    }
    return Plan.from_kernel(u, x, status, float(obj), info)


class KernelMultipliers(Mapping):
    """``info["multipliers"]`` of a warm plan: the mapping of `kernel_plan`, built on access.

    A warm plan is returned in tens of microseconds; its seven multiplier arrays
    are views of the kernel's result buffer, made the first time they are read
    (the same array on every read), so a caller that never looks pays nothing.
    Keys and shapes as in `MPCController`'s ``info["multipliers"]``.
    """

    _KEYS = ("u_lower", "u_upper", "x_lower", "x_upper", "costate", "energy", "energy_subgradient")
    __slots__ = ("_buf", "_dims", "_energy", "_made")

    def __init__(self, buf: np.ndarray, dims: tuple[int, int, int], energy: float) -> None:
        self._buf, self._dims, self._energy = buf, dims, energy
        self._made: dict[str, Any] | None = None

    def _arrays(self) -> dict[str, Any]:
        if self._made is None:
            T, n, m = self._dims
            _u, g, zul, zuu, _x, lam, zxl, zxu = qp.result_views(self._buf, T, n, m)
            self._made = multipliers_of(lam[1:], zul, zuu, zxl[1:], zxu[1:], self._energy, g)
        return self._made

    def __getitem__(self, key: str) -> Any:
        return self._arrays()[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._KEYS)

    def __len__(self) -> int:
        return len(self._KEYS)

    def __repr__(self) -> str:
        return repr(self._arrays())


class WarmStart:
    """The active set of the previous accepted plan, and the warm solve from it.

    Args:
        fdata: the controller's packed problem (`battery_adv_env.control.qp.pack_problem`).
        idata: its integer part.
        certificate: the controller's
            `battery_adv_env.control.mpc.certificate.PlanCertificate`; a warm
            plan that fails it is a miss.
    """

    def __init__(self, fdata: np.ndarray, idata: np.ndarray, certificate: Any) -> None:
        self._fdata, self._idata = fdata, idata
        T, n, m, p, nc = (int(v) for v in idata[:5])
        self._dims = (T, n, m)
        self._size = qp.result_size(T, n, m)
        self._shape = (T, p)
        self._flat = (T,) if p == 1 else (T, p)  # a 1-D forecast is accepted when p == 1
        self._state = qp.new_state(T, n, m, nc)
        self._handle = kernels.warm_state(fdata, idata, *self._state)  # checked once, held
        self._valid = False
        self._x0 = np.zeros(n)
        self._scalar_x0 = n == 1
        k = T * m
        self._views = (slice(0, k), (T, m), slice(4 * k, 4 * k + (T + 1) * n), (T + 1, n))
        self._limits = (certificate.violation_tol, certificate.cost_limit)
        self.layout = WARM_LAYOUT

    def __getstate__(self) -> dict[str, Any]:
        """Pickle (and copy) the arrays; the kernels' handle on them is made anew."""
        state = self.__dict__.copy()
        del state["_handle"]
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        """Restore the arrays and make the kernels' handle on them."""
        self.__dict__.update(state)
        self._handle = kernels.warm_state(self._fdata, self._idata, *self._state)

    def try_plan(self, x0: Any, forecast: Any) -> Plan | None:
        """The warm plan for raw ``plan`` arguments, or None (no state, unusual input, a miss).

        Only C-ordered float64 forecasts of shape ``(T, p)`` (or ``(T,)`` when
        ``p == 1``) and a float or float64 ``x0`` take this path; anything else
        gets the controller's full validation. A returned plan is "optimal".
        """
        if not self._valid:
            return None
        x0v = self._x0
        if self._scalar_x0 and isinstance(x0, float):
            x0v[0] = x0
        elif type(x0) is np.ndarray and x0.dtype is _F64 and x0.size == x0v.size:
            x0v[:] = x0.reshape(-1)
        else:
            return None
        if not (
            type(forecast) is np.ndarray
            and forecast.dtype is _F64
            and (forecast.shape == self._shape or forecast.shape == self._flat)
            and forecast.flags.c_contiguous
        ):
            return None
        buf = np.empty(self._size)
        S = forecast if forecast.ndim == 2 else forecast.reshape(self._shape)
        code, rounds, nuE, kkt, obj, viol = kernels.warm_solve(
            self._handle, x0v, S, WARM_ROUNDS, buf, False
        )
        if code == qp.CODE_BAD_INPUT:
            return None  # refused before the rounds: the full checks decide, the state is kept
        vtol, jmax = self._limits
        if code != qp.CODE_OPTIMAL or not math.isfinite(obj) or viol > vtol or obj > jmax:
            self._valid = False
            return None
        su, shu, sx, shx = self._views
        u, x = buf[su], buf[sx]
        u.shape, x.shape = shu, shx
        mult = KernelMultipliers(buf, self._dims, nuE)
        return kernel_plan(
            u, x, mult, (rounds, kkt, True, obj, viol), "optimal", "riccati-ipm", True
        )

    @property
    def handle(self) -> Any:
        """The compiled kernels' handle on this warm start's arrays (`kernels.warm_state`)."""
        return self._handle

    def active_set(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The stored active set ``(state_i, state_f)`` (read only), or None if there is none."""
        return (self._state[0], self._state[1]) if self._valid else None

    def record(self, out: tuple) -> None:
        """Store the active set of a cold solve's optimal result ``out`` (of ``solve_mpc``)."""
        (_, _, u, x, lam, zul, zuu, zxl, zxu, nuE, g, *_rest) = out
        state_i, state_f, _cache = self._state
        kernels.record_active_set(
            self._fdata, self._idata, u, x, lam, zul, zuu, zxl, zxu, g, nuE, state_i, state_f
        )
        self._valid = True

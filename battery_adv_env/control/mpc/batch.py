"""Batched MPC planning: N independent problems of one `MPCController` in one call.

`plan_batch` solves ``N`` problems ``(x0s[i], forecasts[i])`` with the same
compiled kernel as `MPCController.plan` (a C++ loop over the problems that
releases the GIL, in parallel threads for large batches), so every plan is the one ``N`` separate
`MPCController.plan` calls return: problems the fast kernel does not solve to
"optimal" are handed to `MPCController.plan` itself (its reference solver and
fallbacks), as are all problems of a ``method="reference"`` controller.
`battery_adv_env.control.mpc.batch_act` builds the batched `Controller.act` on it.
"""

from __future__ import annotations

import itertools
import math
import os
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np

from battery_adv_env._validation import as_real_array
from battery_adv_env.control import kernels, qp
from battery_adv_env.control.base import Plan
from battery_adv_env.control.mpc.warm_start import WARM_ROUNDS

__all__ = [
    "PARALLEL_MIN_BATCH",
    "THREADS",
    "PlanBatch",
    "check_batch",
    "plan_batch",
    "run_chunks",
    "solve_batch",
]

#: Batches of at least this many problems are split over `THREADS` threads.
PARALLEL_MIN_BATCH = 8
#: Threads of a large batch: the CPUs this process may run on.
THREADS = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
_POOL: list[ThreadPoolExecutor] = []
#: log(1e300): a problem whose uncontrolled cost is surely below this cannot overflow.
_LOG_SAFE_COST = math.log(1e300)


# ----------------------------------------------------------------------------------
# input checks
# ----------------------------------------------------------------------------------
def _as_batch(value: Any, name: str, shape: tuple[int, ...], squeeze_ok: bool) -> np.ndarray:
    """Return ``value`` as a fresh C-ordered float64 array of ``shape`` (typed errors)."""
    if isinstance(value, np.ndarray) and value.dtype == np.float64:
        arr = value
    else:
        arr = as_real_array(value, name)
    if arr.shape != shape and not (squeeze_ok and arr.shape == shape[:-1]):
        want = f"{shape}" + (f" or {shape[:-1]}" if squeeze_ok else "")
        raise ValueError(f"`{name}` must have shape {want}, got shape {arr.shape}")
    arr = np.array(arr.reshape(shape), dtype=np.float64, order="C", copy=True)
    bad = ~np.isfinite(arr.reshape(shape[0], -1)).all(axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(f"`{name}[{i}]` must be finite (no NaN or inf), got {arr[i].tolist()}")
    return arr


def check_batch(ctrl: Any, x0s: Any, forecasts: Any) -> tuple[np.ndarray, np.ndarray]:
    """Return validated copies ``(x0s (N, n), forecasts (N, T, p))`` for `plan_batch`.

    Raises:
        TypeError: if either is not an array of real numbers.
        ValueError: on a shape that disagrees with the controller or with the
            other argument's batch size, a non-finite entry, or data that
            overflow float64 (named as by `MPCController.plan`).
    """
    n, p, T = ctrl.system.n, ctrl.system.p, ctrl.horizon
    x_arr = x0s if isinstance(x0s, np.ndarray) else as_real_array(x0s, "x0s")
    if x_arr.ndim not in (1, 2) or x_arr.shape[0] < 1:
        raise ValueError(f"`x0s` must have shape (N, {n}) with N >= 1, got shape {x_arr.shape}")
    N = x_arr.shape[0]
    X0 = _as_batch(x_arr, "x0s", (N, n), n == 1)
    S = _as_batch(forecasts, "forecasts", (N, T, p), p == 1)
    norms = ctrl.__dict__.get("_batch_norms")
    if norms is None:  # the system is immutable: its norms are computed once
        norms = [float(np.linalg.norm(M, 2)) for M in (ctrl.system.A, ctrl.system.C, ctrl.system.Q)]
        ctrl.__dict__["_batch_norms"] = norms
    _check_scale(ctrl.system, norms, X0, S)
    return X0, S


def _check_scale(system: Any, norms: list[float], X0: np.ndarray, S: np.ndarray) -> None:
    """`InputDrivenSystem.check_scale` for every problem; one norm bound screens ordinary data.

    ``|x_t| <= a^t (|x0| + t c |S|)`` in 2-norms, so ``J(0) <= q (T + 1)
    max(a, 1)^(2T) (|x0| + T c |S|)^2``; when that is below 1e300 for the batch's
    largest data nothing can overflow, else each problem is checked exactly.
    """
    T = S.shape[1]
    size_x = math.sqrt(X0.shape[1]) * float(np.abs(X0).max())
    size_s = math.sqrt(S.shape[2]) * float(np.abs(S).max())
    if max(size_x, size_s) < 1e100 and max(norms) < 1e40:
        drive = size_x + T * norms[1] * size_s
        if drive == 0.0 or norms[2] == 0.0:
            return
        log_bound = (
            math.log(norms[2])
            + math.log(T + 1.0)
            + 2.0 * T * max(math.log(norms[0]) if norms[0] > 0 else 0.0, 0.0)
            + 2.0 * math.log(drive)
        )
        if log_bound <= _LOG_SAFE_COST:
            return
    for i in range(X0.shape[0]):
        try:
            system.check_scale(X0[i], S[i], "forecast")
        except ValueError as exc:
            name = "x0s" if str(exc).startswith("`x0`") else "forecasts"
            raise ValueError(f"`{name}[{i}]`: {exc}") from exc


# ----------------------------------------------------------------------------------
# the batched plans
# ----------------------------------------------------------------------------------
class PlanBatch:
    """The plans of `plan_batch`: arrays over the batch plus each problem's `Plan`.

    Attributes:
        u: planned actions, shape ``(N, T, m)``.
        x: predicted states, shape ``(N, T + 1, n)``.
        objective: planned costs, shape ``(N,)``.
        status: the N statuses (tuple of str).

    ``batch[i]`` (also through iteration) is the `Plan` that
    ``ctrl.plan(x0s[i], forecasts[i])`` returns, with the same ``info``; its
    ``u`` and ``x`` are views of the batch arrays (do not modify them).

    Example:
        >>> import numpy as np
        >>> from battery_adv_env import InputDrivenSystem
        >>> from battery_adv_env.control import MPCConstraints, MPCController
        >>> box = MPCConstraints(u_min=0.0, u_max=2.0)
        >>> ctrl = MPCController(InputDrivenSystem.paper(), 3, constraints=box)
        >>> batch = ctrl.plan_batch(np.ones((2, 1)), np.ones((2, 3, 1)))
        >>> len(batch), batch.u.shape, batch.status
        (2, (2, 3, 1), ('optimal', 'optimal'))
        >>> bool(np.array_equal(batch[1].u, ctrl.plan(np.ones(1), np.ones((3, 1))).u))
        True
    """

    def __init__(self, ctrl: Any, arrays: dict[str, np.ndarray], plans: dict[int, Plan]):
        self._ctrl = ctrl
        self._arrays = arrays
        self._plans = dict(plans)
        self.u = arrays["u"]
        self.x = arrays["x"]
        N = self.u.shape[0]
        self.objective = arrays["f"][:, 2].copy()
        for i, plan in plans.items():
            self.u[i] = plan.u
            self.x[i] = plan.x
            self.objective[i] = plan.objective
        self.status = tuple(plans[i].status if i in plans else "optimal" for i in range(N))

    def __len__(self) -> int:
        return int(self.u.shape[0])

    def __getitem__(self, i: int) -> Plan:
        N = len(self)
        if not isinstance(i, (int, np.integer)) or isinstance(i, bool) or not -N <= i < N:
            raise IndexError(f"`i` must be an integer in [-{N}, {N - 1}], got {i!r}")
        i = int(i) % N
        if i not in self._plans:
            out = _kernel_out(self._arrays, i)
            self._plans[i] = self._ctrl._plan_from_kernel(out, "optimal")
        return self._plans[i]

    def __iter__(self):
        return (self[i] for i in range(len(self)))

    def __repr__(self) -> str:
        return f"PlanBatch(N={len(self)}, T={self.u.shape[1]}, status={self.status!r})"


def run_chunks(N: int, run: Any) -> None:
    """Call ``run(slice)`` on `THREADS` slices of ``range(N)`` in threads (one slice if small).

    ``run`` must release the GIL (as the compiled kernels do) to run in parallel.
    """
    chunks = min(THREADS, N // max(1, PARALLEL_MIN_BATCH // 2)) if N >= PARALLEL_MIN_BATCH else 1
    if chunks <= 1:
        run(slice(0, N))
        return
    if not _POOL:
        _POOL.append(ThreadPoolExecutor(max_workers=THREADS - 1, thread_name_prefix="plan_batch"))
    bounds = np.linspace(0, N, chunks + 1).astype(int)
    parts = [slice(lo, hi) for lo, hi in itertools.pairwise(bounds)]
    futures = [_POOL[0].submit(run, sl) for sl in parts[1:]]
    run(parts[0])
    for future in futures:
        future.result()


def _run_kernel(ctrl: Any, X0: np.ndarray, S: np.ndarray, a: dict[str, np.ndarray]) -> None:
    """Run the compiled batch loop on the problems, split over `THREADS` threads when large.

    Each thread's problems are warm-started in turn, the first from the controller's
    last active set (solving one problem first and keeping its active set when the
    controller has none yet).
    """
    rounds = WARM_ROUNDS if ctrl.warm_start else 0
    warm = ctrl._warm
    start = rounds > 0 and warm.active_set() is not None
    first = 0
    if rounds and not start and X0.shape[0] > 1:
        # no active set yet: solve one problem, keep its active set, start every thread from it
        _solve_rows(warm, X0, S, a, slice(0, 1), ctrl._opts, rounds, False)
        first = 1
        if a["i"][0, 0] == qp.CODE_OPTIMAL:
            warm.record(_kernel_out(a, 0))
            start = True
    if rounds and X0.shape[0] - first >= PARALLEL_MIN_BATCH:
        kernels.warm_prepare(warm.handle)  # the threads then share the Schur rounds' responses

    def run(sl: slice) -> None:
        rows = slice(sl.start + first, sl.stop + first)
        _solve_rows(warm, X0, S, a, rows, ctrl._opts, rounds, start)

    run_chunks(X0.shape[0] - first, run)


def _solve_rows(warm: Any, X0, S, a: dict, sl: slice, opts, rounds: int, start: bool) -> None:
    kernels.solve_batch(warm.handle, X0[sl], S[sl], a["i"][sl], a["f"][sl], a["buf"][sl], opts,
                        rounds, start, False)  # fmt: skip


def _kernel_out(a: dict, i: int) -> tuple:
    """Problem ``i``'s result in the layout of `battery_adv_env.control.qp.solve_mpc`."""
    ints, fl = a["i"][i], a["f"][i]
    return (ints[0], ints[1], a["u"][i], a["x"][i], a["lam"][i], a["zul"][i], a["zuu"][i],
            a["zxl"][i], a["zxu"][i], fl[0], a["g"][i], fl[1], bool(ints[2]), 0.0, fl[2],
            fl[3])  # fmt: skip


def solve_batch(ctrl: Any, X0: np.ndarray, S: np.ndarray) -> tuple[dict[str, np.ndarray], dict]:
    """Run the fast kernel on validated ``X0 (N, n)``, ``S (N, T, p)``; return arrays and fallbacks.

    Returns:
        ``(arrays, plans)``: the kernel's outputs stacked over the batch (keys
        "u", "x", "lam", "zul", "zuu", "zxl", "zxu", "g", "i" (code,
        iterations, polished) and "f" (energy multiplier, KKT residual,
        objective, violation)) and ``{i: Plan}`` for the problems that
        `MPCController.plan` had to solve (not "optimal" in the fast kernel,
        or every problem for ``method="reference"``).
    """
    N, T = S.shape[0], ctrl.horizon
    n, m = ctrl.system.n, ctrl.system.m
    buf = np.zeros((N, qp.result_size(T, n, m)))
    names = ("u", "g", "zul", "zuu", "x", "lam", "zxl", "zxu")
    a = dict(zip(names, qp.result_views(buf, T, n, m), strict=True))
    a |= {
        "buf": buf,
        "i": np.full((N, 3), qp.CODE_FAILED, dtype=np.int64),
        "f": np.zeros((N, 4)),
    }
    if ctrl.method == "fast" and not ctrl._energy_infeasible:
        _run_kernel(ctrl, X0, S, a)
    # "optimal" needs the feasibility certificate too (`MPCController._accept`'s test)
    certified = ctrl._cert.passes(a["f"][:, 3], a["f"][:, 2])
    todo = np.flatnonzero((a["i"][:, 0] != qp.CODE_OPTIMAL) | ~certified)
    plans = {int(i): ctrl.plan(X0[i], S[i]) for i in todo}
    objective = a["f"][:, 2]
    ok = np.isfinite(objective) & np.isfinite(a["u"].reshape(N, -1)).all(axis=1)
    ok[todo] = True  # `plan` already raised on an overflow
    if not ok.all():
        i = int(np.flatnonzero(~ok)[0])
        raise ValueError(
            f"`forecasts[{i}]` overflows float64: the planned cost is not finite "
            f"(largest |x| {float(np.max(np.abs(a['x'][i]))):.3g}); rescale the problem"
        )
    return a, plans


def plan_batch(ctrl: Any, x0s: Any, forecasts: Any) -> PlanBatch:
    """Plan N problems with one controller; see `MPCController.plan_batch`."""
    X0, S = check_batch(ctrl, x0s, forecasts)
    arrays, plans = solve_batch(ctrl, X0, S)
    return PlanBatch(ctrl, arrays, plans)

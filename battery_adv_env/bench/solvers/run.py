"""``battery-adv bench --solvers``: our MPC solver against QP libraries on the same instances.

Every library gets the same problems (`battery_adv_env.bench.solvers.problems`):
the T sweep (paper system, box [10, 30], budget ``1750 T / 120``, binding), the
dimension sweep (random stable ``A``, ``n = m = p``, ``T = 120``, box only), a
hot loop and the jacobian. For each row the solvers are called in turn, call by
call, on ``repeats`` distinct forecasts (fresh noise each); every answer is
checked against ours (largest ``|u - u_ours|``, failures marked, never hidden);
the table gives medians and ratios library / ours (above 1: ours is faster).

Each library is set up once per row (factorisations and workspaces kept) and
warm-started from its previous call where it supports that (see `LIBRARIES`);
ours is `MPCController.plan` exactly as a user calls it, one controller per row
(any warm start across calls that it makes is its own). A library whose calls
on a row exceed `BUDGET_S` seconds in total stops there (the cell says how many
calls its median covers). A library that is not installed is reported as such.
"""

from __future__ import annotations

import os
import sys
import time
from typing import Any, cast

import numpy as np
import scipy.linalg

from battery_adv_env._validation import check_positive_int
from battery_adv_env.bench.solvers.libraries import (
    LIBRARIES,
    Library,
    Solve,
    daqp_model,
)
from battery_adv_env.bench.solvers.problems import (
    MOVING_BASES,
    CondensedQP,
    SolverInstance,
    moving_instance,
    random_instance,
    scalar_instance,
)

__all__ = [
    "HORIZONS",
    "HOT_LOOPS",
    "MOVING_HORIZONS",
    "bench_solvers",
    "reduced_kkt_jacobian",
    "solver_instances",
]

HORIZONS = (24, 50, 120, 240, 480, 1000, 2000)
DIMENSIONS = (1, 4, 16)
#: Interleaved loops of the hot-loop row (their median is reported; more loops, less noise).
HOT_LOOPS = 9
#: Horizons and noise levels of the moving-forecast hot loops against warm DAQP.
MOVING_HORIZONS = (24, 50, 120, 480)
MOVING_SIGMAS = (1.0, 3.0)
#: ``T`` of the dimension sweep, and of the hot-loop and jacobian rows (if in `HORIZONS`).
DIM_HORIZON = HOT_HORIZON = 120
#: Seconds of calls per library and row after which it stops (its median covers fewer calls).
BUDGET_S = 10.0
CHECK_TOL = 1e-6


def solver_instances(
    horizons: tuple[int, ...], dimensions: tuple[int, ...], dim_horizon: int
) -> list[SolverInstance]:
    """Return the T sweep's then the dimension sweep's instances (fixed seeds).

    Example:
        >>> [inst.name for inst in solver_instances((8,), (2,), 10)]
        ['T=8, box+energy', 'n=m=p=2, T=10, box']
    """
    dims = [random_instance(n, dim_horizon) for n in dimensions]
    return [scalar_instance(T) for T in horizons] + dims


def _ours(inst: SolverInstance) -> Solve:
    ctrl, x0 = inst.controller(), inst.x0_arg()
    return lambda S: ctrl.plan(x0, S).u.reshape(-1)


def _interleave(solvers: dict[str, Solve], forecasts: list, budget: float) -> dict[str, dict]:
    """Call every solver on every forecast in turn; return each one's times and answers.

    The first call of each is an untimed warm-up (cvxpy's compilation,
    first factorisations) but counts toward ``budget``: a solver stops once its
    calls exceed it, after at least one timed call. An exception stops it too.
    """
    out: dict[str, dict[str, Any]] = {
        k: {"ms": [], "u": [], "spent": 0.0, "error": None} for k in solvers
    }
    for i, S in enumerate(forecasts):
        for key, fn in solvers.items():
            rec = out[key]
            if rec["error"] or (rec["ms"] and rec["spent"] > budget):
                continue
            start = time.perf_counter()
            try:
                u = np.asarray(fn(S), dtype=float).reshape(-1)
            except Exception as exc:  # a library's failure is reported in its cell
                rec["error"] = type(exc).__name__
                continue
            elapsed = time.perf_counter() - start
            rec["spent"] += elapsed
            if i > 0:
                rec["ms"].append(elapsed * 1e3)
                rec["u"].append(u)
    return out


def _row(name: str, ours_ms: float, lib: Library, status: str, **kw: Any) -> dict:
    """One row of `run_benchmarks`' format: ours against one library on one problem."""
    ms, dev = kw.get("reference_ms"), kw.get("max_abs_diff")
    check = f"; max abs diff {dev:.1e}" if dev is not None else ""
    row = {"name": name, "ours_ms": ours_ms, "library": lib.key, "status": status}
    row |= {"reference": f"{lib.key} ({status}{check})", "reference_ms": ms}
    return row | {"ratio": ms / ours_ms if ms is not None else None} | kw


def _compare(name: str, ours: Solve, libs: dict[Library, Solve | str], forecasts: list,
             budget: float, **extra: Any) -> list[dict]:  # fmt: skip
    """Warm up, interleave, check against ours; one row per library (its status if not run)."""
    runnable = {lib.key: fn for lib, fn in libs.items() if not isinstance(fn, str)}
    rec = _interleave({"ours": ours, **runnable}, forecasts, budget)
    ours_ms, ref = float(np.median(rec["ours"]["ms"])), rec["ours"]["u"]
    rows = []
    for lib, fn in libs.items():
        r = rec.get(lib.key)
        if r is None or r["error"]:
            # ``r`` is None only for a library that did not run (``fn`` is its status)
            status = fn if isinstance(fn, str) else f"error: {cast(dict, r)['error']}"
            rows.append(_row(name, ours_ms, lib, status, **extra))
            continue
        dev = max(float(np.max(np.abs(u - v))) for u, v in zip(r["u"], ref, strict=False))
        ms = float(np.median(r["ms"]))
        status = "ok" if dev <= CHECK_TOL else "FAIL"
        rows.append(_row(name, ours_ms, lib, status, reference_ms=ms, max_abs_diff=dev,
                         calls=len(r["ms"]), planned=len(forecasts) - 1, **extra))  # fmt: skip
    return rows


def _make_all(inst: SolverInstance, libraries: tuple[Library, ...]) -> dict[Library, Solve | str]:
    """Each library's solver for ``inst``, or why there is none ("not installed", ...)."""
    out: dict[Library, Solve | str] = {}
    for lib in libraries:
        if not lib.installed():
            out[lib] = "not installed"
            continue
        try:
            out[lib] = lib.make(inst)
        except Exception as exc:  # reported in the library's cell
            out[lib] = f"setup failed: {type(exc).__name__}"
    return out


def _hot_loop(
    inst: SolverInstance, lib: Library, count: int, rounds: int = HOT_LOOPS, kind: str = "hot"
) -> dict:
    """Per-plan time of ours and ``lib``: the medians of ``rounds`` loops of ``count`` forecasts."""
    forecasts = inst.forecasts(count, offset=1)
    ours, theirs = _ours(inst), lib.make(inst)
    per_plan: dict[str, list[float]] = {"ours": [], "lib": []}
    for _ in range(rounds):  # interleaved loops; the answers are checked after the last
        for key, fn in (("ours", ours), ("lib", theirs)):
            start = time.perf_counter()
            answers = [fn(S) for S in forecasts]
            per_plan[key].append((time.perf_counter() - start) / count * 1e3)
            per_plan[key + "_u"] = answers  # type: ignore[assignment]
    dev = max(
        float(np.max(np.abs(a - b)))
        for a, b in zip(per_plan["ours_u"], per_plan["lib_u"], strict=True)
    )
    ours_ms, ms = float(np.median(per_plan["ours"])), float(np.median(per_plan["lib"]))
    name = f"hot loop {inst.name}, {count} forecasts, per plan"
    status = "ok" if dev <= CHECK_TOL else "FAIL"
    row = _row(name, ours_ms, lib, status, reference_ms=ms, max_abs_diff=dev, kind=kind)
    return {**row, "loops": rounds, "count": count}


def reduced_kkt_jacobian(qp: CondensedQP, u: np.ndarray, active: np.ndarray) -> np.ndarray:
    """Return ``d u* / d S`` from the KKT system reduced to the free inputs.

    Args:
        qp: the condensed QP.
        u: the optimal inputs, shape ``(T m,)`` (unused but for its size).
        active: the active constraints: a boolean array over the ``T m`` simple
            bounds, followed by the budget row when ``qp.g`` is not None.

    Returns:
        The jacobian, shape ``(T m, T p)``: zero rows for inputs at a bound; on the
        free set ``F``, ``[K_FF g_F; g_F' 0] [J_F; mu] = [-L_F; 0]`` (budget active).
    """
    size = u.size
    free = ~active[:size]
    K = 0.5 * qp.H[np.ix_(free, free)]
    rhs = -qp.L[free]
    if qp.g is not None and active[size]:
        gF = qp.g[free]
        K = np.block([[K, gF[:, None]], [gF[None, :], np.zeros((1, 1))]])
        rhs = np.vstack([rhs, np.zeros((1, rhs.shape[1]))])
    sol = scipy.linalg.solve(K, rhs, assume_a="sym")
    jac = np.zeros((size, qp.L.shape[1]))
    jac[free] = sol[: int(free.sum())]
    return jac


def _jacobian_ours(inst: SolverInstance) -> Solve:
    """Ours: `MPCController.jacobian_with_plan`, returning ``(u, J)`` flattened."""
    ctrl, x0 = inst.controller(), inst.x0_arg()

    def ours(S: np.ndarray) -> np.ndarray:
        plan, jac = ctrl.jacobian_with_plan(x0, S)
        return np.concatenate([plan.u.reshape(-1), jac.reshape(-1)])

    return ours


def _jacobian_daqp(inst: SolverInstance) -> Solve:
    """DAQP (warm) and a reduced-KKT solve on its active set, returning ``(u, J)`` flattened."""
    model, qp = daqp_model(inst)

    def reference(S: np.ndarray) -> np.ndarray:
        model.update(f=qp.f(S))
        u, _, _, info = model.solve()
        jac = reduced_kkt_jacobian(qp, u, np.asarray(info["lam"]) != 0.0)
        return np.concatenate([u, jac.reshape(-1)])

    return reference


def bench_solvers(
    repeats: int = 30,
    horizons: tuple[int, ...] | None = None,
    dimensions: tuple[int, ...] | None = None,
    dim_horizon: int | None = None,
    hot_horizon: int | None = None,
    budget: float = BUDGET_S,
    moving_horizons: tuple[int, ...] = MOVING_HORIZONS,
) -> list[dict]:
    """Time ours against every library of `LIBRARIES` on the T and dimension sweeps.

    Args:
        repeats: distinct forecasts per row (interleaved calls); the hot loop uses
            ``10 * repeats``.
        horizons: the T sweep (None: `HORIZONS`); must contain ``hot_horizon``.
        dimensions: the ``n = m = p`` sweep (None: `DIMENSIONS`).
        dim_horizon: ``T`` of the dimension sweep (None: `DIM_HORIZON`).
        hot_horizon: ``T`` of the hot-loop and jacobian rows (None: `HOT_HORIZON`
            if it is in ``horizons``, else the first of them).
        budget: seconds of calls per library and row before it stops.
        moving_horizons: the horizons of the moving-forecast hot loops against
            warm DAQP (`moving_instance`: both bases, sigma 1 and 3); () for none.

    Returns:
        Rows in `run_benchmarks`' format, one per problem and library, with
        "library", "status" ("ok", "FAIL", "not installed", ...), "max_abs_diff",
        "calls", "kind" ("sweep", "hot", "moving" or "jacobian") and "load" (the load
        averages as the run ended, or None).

    Raises:
        TypeError: if ``repeats`` is not an integer.
        ValueError: if ``repeats < 1`` or ``hot_horizon`` is not in ``horizons``.
    """
    from tqdm.auto import tqdm

    repeats = check_positive_int(repeats, "repeats")
    horizons = HORIZONS if horizons is None else tuple(horizons)
    dimensions = DIMENSIONS if dimensions is None else tuple(dimensions)
    dim_horizon = DIM_HORIZON if dim_horizon is None else dim_horizon
    if hot_horizon is None:
        hot_horizon = HOT_HORIZON if HOT_HORIZON in horizons else horizons[0]
    if hot_horizon not in horizons:
        raise ValueError(f"`hot_horizon` {hot_horizon!r} must be one of `horizons` {horizons}")
    rows: list[dict] = []
    for inst in tqdm(
        solver_instances(horizons, dimensions, dim_horizon), desc="solvers", file=sys.stderr
    ):
        forecasts = inst.forecasts(repeats + 1)
        libs = _make_all(inst, LIBRARIES)
        rows += _compare(inst.name, _ours(inst), libs, forecasts, budget, kind="sweep")
    hot = scalar_instance(hot_horizon)
    timed = [r for r in rows if r["name"] == hot.name and r["status"] == "ok"]
    if timed:
        best = min(timed, key=lambda r: r["reference_ms"])
        lib = next(x for x in LIBRARIES if x.key == best["library"])
        rows.append(_hot_loop(hot, lib, 10 * repeats))
    daqp = LIBRARIES[0]
    if daqp.installed():
        moving = [moving_instance(T, base, sigma) for T in moving_horizons for base in MOVING_BASES
                  for sigma in MOVING_SIGMAS]  # fmt: skip
        for inst in tqdm(moving, desc="hot loops", file=sys.stderr):
            rows.append(_hot_loop(inst, daqp, 10 * repeats, kind="moving"))
    ref = _jacobian_daqp(hot) if daqp.installed() else "not installed"
    name = f"jacobian {hot.name}: plan + full du/dS (u and J checked)"
    forecasts = hot.forecasts(repeats + 1, offset=2)
    rows += _compare(name, _jacobian_ours(hot), {daqp: ref}, forecasts, budget, kind="jacobian")
    load = list(os.getloadavg()) if hasattr(os, "getloadavg") else None
    for row in rows:
        row["load"] = load  # as the run ended, for `format_solver_table`
    return rows

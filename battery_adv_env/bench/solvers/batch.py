"""`MPCController.plan_batch` per plan against warm DAQP solving the same problems one by one.

The row format of `battery_adv_env.bench` (``{"name", "ours_ms", "reference",
"reference_ms", "ratio", "max_abs_diff"}``), on the workloads of
`battery_adv_env.bench.solvers.problems`.
"""

from __future__ import annotations

import functools

import numpy as np

from battery_adv_env.bench.solvers.libraries import daqp_solver
from battery_adv_env.bench.solvers.problems import moving_instance, scalar_instance
from battery_adv_env.bench.timing import median_ms

__all__ = ["bench_plan_batch"]

HORIZON = 120


def _each(solve, forecasts: list) -> list:
    return [solve(S) for S in forecasts]


def bench_plan_batch(repeats: int = 20) -> list[dict]:
    """Time `MPCController.plan_batch` per plan at T = 120 against warm DAQP, call by call.

    Workloads of `battery_adv_env.bench.solvers.problems`: the T sweep's
    PJM-like forecasts (noise sigma 0.5) and the moving forecasts around a base
    the box never meets (sigma 1) and one crossing it (sigma 3). Ours plans the
    N forecasts in one call (both CPUs' threads); DAQP (the fastest library on
    these problems, `battery-adv bench --solvers`) solves them one after the
    other, warm-started, with its linear term from two cumulative sums.
    ``max_abs_diff`` compares the plans. The goal (issue 28) is 10 us a plan.

    Example:
        >>> rows = bench_plan_batch(repeats=1)
        >>> rows[0]["name"].startswith("plan_batch T=120"), rows[0]["max_abs_diff"] < 1e-6
        (True, True)
    """
    rows = []
    for inst in (scalar_instance(HORIZON), moving_instance(HORIZON, "inside", 1.0),
                 moving_instance(HORIZON, "crossing", 3.0)):  # fmt: skip
        for N in (64, 256):
            ctrl = inst.controller()
            forecasts = inst.forecasts(N, offset=3)
            S, X0 = np.stack(forecasts), np.tile(inst.x0, (N, 1))
            daqp = daqp_solver(inst)
            ours_u = ctrl.plan_batch(X0, S).u.reshape(N, -1)  # warm-up (and the answers)
            ref_u = np.stack([daqp(s) for s in forecasts])
            ours = median_ms(functools.partial(ctrl.plan_batch, X0, S), repeats, warmup=0) / N
            ref = median_ms(functools.partial(_each, daqp, forecasts), repeats, warmup=0) / N
            diff = float(np.max(np.abs(ours_u - ref_u)))
            name = f"plan_batch T={HORIZON} ({inst.name.split(', ', 1)[1]}), N={N}, per plan"
            rows.append(
                {
                    "name": f"{name} (goal <= 0.01 ms)",
                    "ours_ms": ours,
                    "reference": "DAQP warm, one by one",
                    "reference_ms": ref,
                    "ratio": ref / ours,
                    "max_abs_diff": diff,
                }
            )
    return rows

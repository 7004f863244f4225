"""`battery-adv bench`: our code and the reference side by side in one process.

Every benchmark returns rows ``{"name", "ours_ms", "reference", "reference_ms",
"ratio"}`` with medians over repeated calls (the machine is noisy: medians and
ratios, never single timings). Set ``OPENBLAS_NUM_THREADS=1`` (the Makefile
does): multi-threaded BLAS on these small matrices is 10-100x slower here.

The benchmarks live in one module per layer: `battery_adv_env.bench.first_call`
(each controller kind's first call in a fresh process), `battery_adv_env.bench.mpc`,
`battery_adv_env.bench.attacks`, `battery_adv_env.bench.defenses`,
`battery_adv_env.bench.vector`, `battery_adv_env.bench.evaluation` and
`battery_adv_env.bench.adversary_env`; `BENCHMARKS` lists them (imported lazily).
"""

from __future__ import annotations

import importlib
import os
import sys
from typing import Any

from tqdm.auto import tqdm

from battery_adv_env._validation import check_positive_int
from battery_adv_env.bench.timing import median_ms

__all__ = ["BENCHMARKS", "format_rows", "median_ms", "run_benchmarks", "select_benchmarks"]

#: (module, function) pairs; each function takes ``repeats`` and returns rows.
BENCHMARKS: list[tuple[str, str]] = [
    ("battery_adv_env.bench.first_call", "bench_first_call"),
    ("battery_adv_env.bench.mpc", "bench_mpc"),
    ("battery_adv_env.bench.mpc", "bench_jacobian"),
    ("battery_adv_env.bench.solvers.batch", "bench_plan_batch"),
    ("battery_adv_env.bench.attacks", "bench_cost_attack"),
    ("battery_adv_env.bench.attacks", "bench_gradient_attack"),
    ("battery_adv_env.bench.attacks", "bench_closed_loop_gradient"),
    ("battery_adv_env.bench.evaluation", "bench_reproduce"),
    ("battery_adv_env.bench.evaluation", "bench_sweep"),
    ("battery_adv_env.bench.adversary_env", "bench_adversary_env"),
    ("battery_adv_env.bench.vector", "bench_vector_env"),
    ("battery_adv_env.bench.vector", "bench_vector_mpc"),
    ("battery_adv_env.bench.defenses", "bench_robust_mpc"),
    ("battery_adv_env.bench.defenses", "bench_certify"),
    ("battery_adv_env.bench.detection", "bench_detectors"),
    ("battery_adv_env.bench.detection", "bench_stealthy"),
]

#: Benchmarks that run only when ``--only`` names them (minutes each):
#: ``battery-adv bench --only bench_rl_ready`` trains PPO on `RLReady` for 5 minutes;
#: ``--only bench_closed_loop_goal`` measures the closed-loop attacks' goal (about 10 minutes);
#: ``--only bench_solvers`` is ``battery-adv bench --solvers`` in this table's format.
OPT_IN_BENCHMARKS: list[tuple[str, str]] = [
    ("battery_adv_env.bench.rl", "bench_rl_ready"),
    ("battery_adv_env.bench.attacks", "bench_closed_loop_goal"),
    ("battery_adv_env.bench.solvers.run", "bench_solvers"),
]


def select_benchmarks(only: str | None = None) -> list[tuple[str, str]]:
    """Return the entries of `BENCHMARKS` whose function name contains ``only`` (all for None).

    The `OPT_IN_BENCHMARKS` are added only when ``only`` is given and matches them.

    Raises:
        TypeError: if ``only`` is neither None nor a string.
        ValueError: if ``only`` matches no benchmark; the message lists the names.

    Example:
        >>> select_benchmarks("jacobian")
        [('battery_adv_env.bench.mpc', 'bench_jacobian')]
    """
    if only is not None and not isinstance(only, str):
        raise TypeError(f"`only` (--only) must be a string or None, got {only!r}")
    selected = [(m, f) for m, f in BENCHMARKS if not only or only in f]
    selected += [(m, f) for m, f in OPT_IN_BENCHMARKS if only and only in f]
    if not selected:
        names = ", ".join(f for _, f in BENCHMARKS + OPT_IN_BENCHMARKS)
        raise ValueError(
            f"`only` (--only) {only!r} matches no benchmark; use a part of one of: {names}"
        )
    return selected


def run_benchmarks(only: str | None = None, repeats: int | None = None) -> list[dict[str, Any]]:
    """Run every registered benchmark (optionally those whose name contains ``only``).

    Progress goes to stderr, one line per benchmark function.

    Args:
        only: run the benchmarks whose function name contains this, e.g.
            ``"bench_cost_attack"`` or ``"mpc"``; None for all.
        repeats: timed calls per measurement (>= 1), or None for each
            benchmark's default.

    Returns:
        The rows of every selected benchmark, each with a "ratio" (reference / ours,
        None without a reference).

    Raises:
        TypeError: if ``only`` is not a string or ``repeats`` not an integer.
        ValueError: if ``repeats < 1`` or ``only`` matches no benchmark.
    """
    if repeats is not None:
        repeats = check_positive_int(repeats, "repeats")
    selected = select_benchmarks(only)
    rows: list[dict[str, Any]] = []
    for module_name, func_name in tqdm(selected, desc="bench", unit="group", file=sys.stderr):
        func = getattr(importlib.import_module(module_name), func_name)
        rows.extend(func() if repeats is None else func(repeats=repeats))
    for row in rows:
        ours, ref = row.get("ours_ms"), row.get("reference_ms")
        row.setdefault("ratio", ref / ours if ours and ref is not None else None)
    return rows


#: Extra row keys `format_rows` prints in the "notes" column, with their format.
NOTES = {
    "mean_cost_ratio": "mean cost ratio PPO / MPC {:.3f} (the ms columns hold costs J)",
    "tightness": "tightness (best attack / certificate) {:.3f}",
    "max_rel_diff": "max rel. diff in u {:.1e}",
    "socp_ms": "SOCP path {:.2f} ms",
    "goal": "{}",
}


def format_rows(rows: list[dict[str, Any]]) -> str:
    """Return the benchmark rows as a Markdown table (extra keys of `NOTES` in "notes").

    Example:
        >>> row = {"name": "x", "ours_ms": 1.0, "reference": "y", "reference_ms": 3.0, "ratio": 3.0}
        >>> format_rows([row]).splitlines()[-1]
        '| x | 1.0000 | y | 3.000 | 3.0x |  |'
        >>> format_rows([{**row, "tightness": 0.5}]).splitlines()[-1]
        '| x | 1.0000 | y | 3.000 | 3.0x | tightness (best attack / certificate) 0.500 |'
    """
    threads = os.environ.get("OPENBLAS_NUM_THREADS", "unset")
    lines = [
        f"OPENBLAS_NUM_THREADS={threads}; medians over repeated calls in one process",
        "",
        "| benchmark | ours (ms) | reference | reference (ms) | ratio | notes |",
        "|---|---:|---|---:|---:|---|",
    ]
    for r in rows:
        ratio = f"{r['ratio']:.1f}x" if r.get("ratio") else "-"
        ref_ms = f"{r['reference_ms']:.3f}" if r.get("reference_ms") is not None else "-"
        notes = "; ".join(fmt.format(r[k]) for k, fmt in NOTES.items() if r.get(k) is not None)
        lines.append(
            f"| {r['name']} | {r['ours_ms']:.4f} | {r.get('reference', '-')} | {ref_ms} | {ratio} "
            f"| {notes} |"
        )
    return "\n".join(lines)

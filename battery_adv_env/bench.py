"""`battery-adv bench`: our code and the reference side by side in one process.

Every benchmark returns rows ``{"name", "ours_ms", "reference", "reference_ms",
"ratio"}`` with medians over repeated calls (the machine is noisy: medians and
ratios, never single timings). Set ``OPENBLAS_NUM_THREADS=1`` (the Makefile
does): multi-threaded BLAS on these small matrices is 10-100x slower here.
"""

from __future__ import annotations

import importlib
import os
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from tqdm.auto import tqdm

__all__ = ["format_rows", "median_ms", "run_benchmarks"]

#: (module, function) pairs; each function takes ``repeats`` and returns rows.
BENCHMARKS: list[tuple[str, str]] = [
    ("battery_adv_env.bench_mpc", "bench_mpc"),
    ("battery_adv_env.bench_mpc", "bench_jacobian"),
    ("battery_adv_env.bench_attacks", "bench_cost_attack"),
    ("battery_adv_env.bench_attacks", "bench_gradient_attack"),
    ("battery_adv_env.bench_eval", "bench_reproduce"),
    ("battery_adv_env.bench_eval", "bench_sweep"),
    ("battery_adv_env.bench_agents", "bench_adversary_env"),
]


def median_ms(fn: Callable[[], Any], repeats: int, warmup: int = 3) -> float:
    """Return the median wall time of ``fn()`` in milliseconds over ``repeats`` calls."""
    for _ in range(warmup):
        fn()
    times = np.empty(repeats)
    for i in range(repeats):
        start = time.perf_counter()
        fn()
        times[i] = time.perf_counter() - start
    return float(np.median(times) * 1e3)


def run_benchmarks(only: str | None = None, repeats: int | None = None) -> list[dict[str, Any]]:
    """Run every registered benchmark (optionally those whose name contains ``only``).

    Progress goes to stderr, one line per benchmark function.
    """
    rows: list[dict[str, Any]] = []
    selected = [(m, f) for m, f in BENCHMARKS if not only or only in f]
    for module_name, func_name in tqdm(selected, desc="bench", unit="group", file=sys.stderr):
        func = getattr(importlib.import_module(module_name), func_name)
        rows.extend(func() if repeats is None else func(repeats=repeats))
    for row in rows:
        ours, ref = row.get("ours_ms"), row.get("reference_ms")
        row.setdefault("ratio", ref / ours if ours and ref is not None else None)
    return rows


def format_rows(rows: list[dict[str, Any]]) -> str:
    """Return the benchmark rows as a Markdown table."""
    threads = os.environ.get("OPENBLAS_NUM_THREADS", "unset")
    lines = [
        f"OPENBLAS_NUM_THREADS={threads}; medians over repeated calls in one process",
        "",
        "| benchmark | ours (ms) | reference | reference (ms) | ratio |",
        "|---|---:|---|---:|---:|",
    ]
    for r in rows:
        ratio = f"{r['ratio']:.1f}x" if r.get("ratio") else "-"
        ref_ms = f"{r['reference_ms']:.3f}" if r.get("reference_ms") is not None else "-"
        lines.append(
            f"| {r['name']} | {r['ours_ms']:.4f} | {r.get('reference', '-')} | {ref_ms} | {ratio} |"
        )
    return "\n".join(lines)

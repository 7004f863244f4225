"""The Markdown table of ``battery-adv bench --solvers``: a column per library of `LIBRARIES`.

`format_solver_table` turns the rows of `battery_adv_env.bench.solvers.run.bench_solvers`
into the table the README shows (medians, ratios library / ours, failed checks)
and the list of how each library is used, with its installed version.
"""

from __future__ import annotations

import os
from importlib.metadata import PackageNotFoundError, version

from battery_adv_env.bench.solvers.libraries import LIBRARIES, Library

__all__ = ["format_solver_table"]


def _cell(row: dict, unit: float = 1.0) -> str:
    if row.get("reference_ms") is None:
        return row["status"]
    text = f"{row['reference_ms'] * unit:.3g} ({row['ratio']:.2g}x)"
    if row.get("calls", 0) < row.get("planned", 0):
        text += f" [{row['calls']} calls]"
    return text if row["status"] == "ok" else f"{text} **FAIL** {row['max_abs_diff']:.0e}"


def format_solver_table(rows: list[dict]) -> str:
    """Return the rows of `bench_solvers` as one Markdown table, a column per library.

    Cells hold the library's median and its ratio to ours (above 1: ours is
    faster); the hot-loop row is in microseconds per plan. A cell failing the
    check against ours says **FAIL** and its largest deviation.

    Example:
        >>> row = {"name": "T=8", "ours_ms": 1.0, "library": LIBRARIES[0].key, "status": "ok",
        ...        "reference_ms": 2.0, "ratio": 2.0, "max_abs_diff": 1e-9, "kind": "sweep"}
        >>> format_solver_table([row]).splitlines()[4].split(" | ")[1:4]
        ['1', '2 (2x)', '-']
    """
    keys = [lib.key for lib in LIBRARIES]
    moving = [r for r in rows if r.get("kind") == "moving"]
    rows = [r for r in rows if r.get("kind") != "moving"]
    names = list(dict.fromkeys(r["name"] for r in rows))
    measured = next((r["load"] for r in rows if r.get("load")), None)
    if measured is None and hasattr(os, "getloadavg"):
        measured = os.getloadavg()  # rows without a recorded load: the load now
    load = ", ".join(f"{v:.2f}" for v in measured) if measured else "?"
    threads = os.environ.get("OPENBLAS_NUM_THREADS", "unset")
    calls = max((r.get("planned", 0) for r in rows), default=0)
    loops = max((r.get("loops", 0) for r in rows), default=0)
    lines = [
        f"OPENBLAS_NUM_THREADS={threads}; {os.cpu_count()} CPUs, load average {load}; medians of "
        f"{calls} interleaved calls on distinct forecasts (hot loop: mean per plan over "
        f"{10 * calls} forecasts, median of {loops} loops); (ratio) = library / ours, above 1: "
        "ours is faster",
        "",
        "| problem | ours (ms) | " + " | ".join(keys) + " | fastest / ours | max abs(u - ours) |",
        "|---|---:|" + "---:|" * len(keys) + "---:|---:|",
    ]
    for name in names:
        group = {r["library"]: r for r in rows if r["name"] == name}
        unit = 1e3 if next(iter(group.values())).get("kind") == "hot" else 1.0
        timed = [r for r in group.values() if r.get("reference_ms") is not None]
        ok = [r for r in timed if r["status"] == "ok"]
        best = min(ok, key=lambda r: r["reference_ms"]) if ok else None
        fastest = f"{best['ratio']:.2g}x ({best['library']})" if best else "-"
        dev = max((r["max_abs_diff"] for r in timed), default=None)
        cells = [_cell(group[k], unit) if k in group else "-" for k in keys]
        label = f"{name} [us]" if unit != 1.0 else name
        dev_text = f"{dev:.1e}" if dev is not None else "-"
        ours = f"{next(iter(group.values()))['ours_ms'] * unit:.3g}"
        lines.append(f"| {label} | {ours} | " + " | ".join(cells) + f" | {fastest} | {dev_text} |")
    if moving:
        lines += _moving_table(moving)
    lines += ["", "How each library is used (versions as installed):", ""]
    lines += [f"- {lib.key} {_version(lib)}: {lib.how}" for lib in LIBRARIES]
    lines.append(
        "- ours: `MPCController.plan`, warm-started from its own previous plan"
        " (`jacobian_with_plan` in the jacobian row)."
    )
    return "\n".join(lines)


def _moving_table(rows: list[dict]) -> list[str]:
    """The moving-forecast hot loops: ours against one library, microseconds per plan."""
    lib = rows[0]["library"]
    lines = [
        "",
        f"Moving forecasts (fresh N(0, sigma^2) noise per call around a base the box never meets, "
        f"or one crossing both bounds), ours against warm {lib}; mean per plan over "
        f"{rows[0].get('count', 0)} forecasts, median of {rows[0].get('loops', 0)} "
        "interleaved loops:",
        "",
        f"| workload | ours (us) | {lib} (us) | {lib} / ours | max abs(u - ours) |",
        "|---|---:|---:|---:|---:|",
    ]
    for r in rows:
        label = r["name"].removeprefix("hot loop ").rsplit(", ", 2)[0]
        ref = f"{r['reference_ms'] * 1e3:.3g}" if r.get("reference_ms") is not None else "-"
        ratio = f"{r['ratio']:.2f}x" if r.get("ratio") is not None else r["status"]
        if r["status"] != "ok":
            ratio += " **FAIL**"
        dev = f"{r['max_abs_diff']:.1e}" if r.get("max_abs_diff") is not None else "-"
        lines.append(f"| {label} | {r['ours_ms'] * 1e3:.3g} | {ref} | {ratio} | {dev} |")
    return lines


def _version(lib: Library) -> str:
    if not lib.installed():
        return "(not installed)"
    try:
        return version(lib.module)
    except PackageNotFoundError:
        return "(not installed)"

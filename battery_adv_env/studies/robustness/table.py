"""The robustness report's table: per-window rows aggregated with the project's statistics.

`aggregate` turns the per-window rows of `battery_adv_env.studies.robustness.sweep`
into one row per (dataset, windows, setting, controller, attack, budget):
the mean clean and attacked costs, the average increase (ratio of means,
the paper's convention) with its seeded bootstrap interval, the paired
Wilcoxon test of the attack against Random on the same windows, the mean
certificate and whether every attacked cost stayed under it, and the
detection AUC and delay when the rows carry them.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from battery_adv_env.evaluation.stats import bootstrap_ci, ratio_of_means, wilcoxon_p

__all__ = ["GROUP", "aggregate", "markdown_table"]

#: The columns a table row is keyed by.
GROUP = ("dataset", "windows", "setting", "controller", "attack", "budget")

_OPTIONAL = ("auc", "detection_delay", "detection_rate")


def _paired_random(rows: pd.DataFrame, group: pd.DataFrame, key: dict[str, Any]) -> float:
    """Wilcoxon p of the group's costs against Random's on the same windows (NaN if none)."""
    if key["attack"] == "random":
        return float("nan")
    ctx = {k: key[k] for k in GROUP if k != "attack"}
    mask = np.ones(len(rows), dtype=bool)
    for k, v in ctx.items():
        mask &= (rows[k] == v).to_numpy()
    ref = rows[mask & (rows["attack"] == "random").to_numpy()].set_index("series")["cost"]
    mine = group.set_index("series")["cost"]
    common = mine.index.intersection(ref.index)
    if len(common) < 2:
        return float("nan")
    return wilcoxon_p(mine.loc[common].to_numpy(), ref.loc[common].to_numpy())


def aggregate(rows: pd.DataFrame, *, n_boot: int = 1000, seed: int = 0) -> pd.DataFrame:
    """Return the report's table from its per-window rows.

    Args:
        rows: columns `GROUP`, ``series``, ``cost``, ``clean_cost`` and
            optionally ``certificate``, ``auc``, ``detection_delay``,
            ``detection_rate`` (``auc`` and the rest are per group: their mean is taken).
        n_boot: bootstrap resamples of the increase's interval.
        seed: seed of the bootstrap (group ``g`` uses ``seed + g``).

    Returns:
        One row per group (the "original" rows left out): ``n``,
        ``clean_cost``, ``attacked_cost``, ``increase_pct`` with
        ``increase_lo`` / ``increase_hi`` (95 %), ``p_vs_random``,
        ``certificate`` (mean, NaN without one), ``within_certificate`` and the
        optional columns.

    Example:
        >>> rows = pd.DataFrame({"dataset": "d", "windows": "paper", "setting": "open_loop",
        ...     "controller": "lqr", "budget": 1.0, "attack": ["cost"] * 3,
        ...     "series": [0, 1, 2], "cost": [2.0, 4.0, 6.0], "clean_cost": [1.0, 2.0, 3.0]})
        >>> aggregate(rows, n_boot=10)[["attack", "increase_pct"]].values.tolist()
        [['cost', 100.0]]
    """
    attacked = rows[rows["attack"] != "original"]
    out = []
    for gi, (key, group) in enumerate(attacked.groupby(list(GROUP), sort=False)):
        where = dict(zip(GROUP, key, strict=True))
        a = group["cost"].to_numpy(float)
        c = group["clean_cost"].to_numpy(float)
        lo, hi = bootstrap_ci(a, c, n_boot=n_boot, seed=seed + gi)
        row = {
            **where,
            "n": len(group),
            "clean_cost": float(c.mean()),
            "attacked_cost": float(a.mean()),
            "increase_pct": 100.0 * (ratio_of_means(a, c) - 1.0),
            "increase_lo": 100.0 * (lo - 1.0),
            "increase_hi": 100.0 * (hi - 1.0),
            "p_vs_random": _paired_random(attacked, group, where),
        }
        cert = group["certificate"].to_numpy(float) if "certificate" in group else np.nan * a
        row["certificate"] = float(np.mean(cert)) if np.all(np.isfinite(cert)) else np.nan
        row["within_certificate"] = (
            bool(np.all(a <= cert * (1 + 1e-9) + 1e-9)) if np.all(np.isfinite(cert)) else None
        )
        for col in _OPTIONAL:
            if col in group:
                values = group[col].to_numpy(float)
                row[col] = float(np.nanmean(values)) if np.any(np.isfinite(values)) else np.nan
        out.append(row)
    return pd.DataFrame(out)


def _fmt(value: Any, spec: str = ".3g") -> str:
    if value is None or (isinstance(value, float) and not np.isfinite(value)):
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "NO"
    return format(value, spec)


def markdown_table(table: pd.DataFrame, *, windows: str | None = "paper") -> str:
    """Return the table as Markdown, one line per row (optionally one window set only).

    Example:
        >>> t = pd.DataFrame([{"dataset": "pjm", "windows": "paper", "setting": "open_loop",
        ...     "controller": "mpc", "attack": "cost", "budget": 7.0, "n": 10,
        ...     "clean_cost": 1.0, "attacked_cost": 2.0, "increase_pct": 100.0,
        ...     "increase_lo": 90.0, "increase_hi": 110.0, "p_vs_random": 0.002,
        ...     "certificate": 3.0, "within_certificate": True}])
        >>> print(markdown_table(t).splitlines()[2])
        | pjm | open loop | mpc | cost | 7 | 1 | 2 | +100 % [+90, +110] | 0.002 | 3 (yes) | - |
    """
    if windows is not None:
        table = table[table["windows"] == windows]
    lines = [
        "| dataset | setting | controller | attack | δ | clean J | attacked J | increase [95 % CI] "
        "| p vs Random | certificate (held) | detection AUC |",
        "|---|---|---|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in table.to_dict("records"):
        inc = (
            f"{r['increase_pct']:+.3g} % [{r['increase_lo']:+.3g}, {r['increase_hi']:+.3g}]"
            if np.isfinite(r["increase_pct"])
            else "-"
        )
        cert = (
            f"{_fmt(r['certificate'])} ({_fmt(r['within_certificate'])})"
            if np.isfinite(r.get("certificate", np.nan))
            else "-"
        )
        lines.append(
            f"| {r['dataset']} | {r['setting'].replace('_', ' ')} | {r['controller']} | "
            f"{r['attack']} | {r['budget']:g} | {_fmt(r['clean_cost'])} | "
            f"{_fmt(r['attacked_cost'])} | {inc} | {_fmt(r['p_vs_random'], '.2g')} | {cert} | "
            f"{_fmt(r.get('auc'), '.2f')} |"
        )
    return "\n".join(lines) + "\n"

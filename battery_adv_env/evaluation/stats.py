"""Statistics of an evaluation: average increases, bootstrap intervals, Wilcoxon tests.

The paper's "average increase" is the ratio of the means across the series,
``mean(attacked) / mean(original)``; the mean of the per-series ratios
``mean(attacked / original)`` is reported next to it, each with a seeded
percentile-bootstrap confidence interval (series resampled with replacement,
pairs kept together). The paired test of an attack against Random is the
Wilcoxon signed-rank test of `scipy.stats.wilcoxon`.
"""

from __future__ import annotations

from typing import Any, Literal, cast

import numpy as np
import pandas as pd
import scipy.stats

from battery_adv_env._validation import as_finite_array, check_positive_int

__all__ = [
    "METRICS",
    "bootstrap_ci",
    "mean_of_ratios",
    "ratio_of_means",
    "summarize",
    "wilcoxon_p",
]

#: The per-row metrics of an evaluation frame, in report order.
METRICS = ("cost", "max_u", "l1_u")

_STATISTICS = ("ratio_of_means", "mean_of_ratios")


def _paired(attacked: Any, original: Any) -> tuple[np.ndarray, np.ndarray]:
    """Return both samples as 1-D float arrays of one common length >= 1."""
    a = as_finite_array(attacked, "attacked").reshape(-1)
    o = as_finite_array(original, "original").reshape(-1)
    if a.shape != o.shape:
        raise ValueError(
            f"`attacked` and `original` must have the same length, got {a.size} and {o.size}"
        )
    if a.size == 0:
        raise ValueError("`attacked` must hold at least one value, got an empty array")
    return a, o


def ratio_of_means(attacked: Any, original: Any) -> float:
    """Return ``mean(attacked) / mean(original)``: the paper's average increase plus one.

    Args:
        attacked: the metric under attack, one value per series (1-D).
        original: the metric of the same series unattacked, same length.

    Returns:
        The ratio of the means (``nan`` when ``mean(original) == 0``).

    Raises:
        ValueError: if the lengths differ, a sample is empty or holds NaN/inf.

    Example:
        >>> ratio_of_means([2.0, 4.0], [1.0, 3.0])
        1.5
    """
    a, o = _paired(attacked, original)
    den = float(o.mean())
    return float(a.mean()) / den if den != 0.0 else float("nan")


def mean_of_ratios(attacked: Any, original: Any) -> float:
    """Return ``mean(attacked / original)`` over the series.

    Args:
        attacked: the metric under attack, one value per series (1-D).
        original: the metric of the same series unattacked, same length, nonzero.

    Returns:
        The mean of the per-series ratios.

    Raises:
        ValueError: if the lengths differ, a sample is empty or holds NaN/inf,
            or an original value is 0.

    Example:
        >>> mean_of_ratios([2.0, 4.0], [1.0, 4.0])
        1.5
    """
    a, o = _paired(attacked, original)
    if np.any(o == 0.0):
        raise ValueError(f"`original` must be nonzero for per-series ratios, got {o.tolist()}")
    return float(np.mean(a / o))


def bootstrap_ci(
    attacked: Any,
    original: Any,
    statistic: str = "ratio_of_means",
    *,
    n_boot: int = 2000,
    level: float = 0.95,
    seed: int = 0,
) -> tuple[float, float]:
    """Return a percentile-bootstrap confidence interval of a paired ratio statistic.

    Series are resampled with replacement (``n_boot`` resamples drawn from
    ``numpy.random.default_rng(seed)``), each attacked value staying with its
    original one.

    Args:
        attacked: the metric under attack, one value per series (1-D).
        original: the metric unattacked, same length.
        statistic: "ratio_of_means" or "mean_of_ratios".
        n_boot: number of bootstrap resamples, >= 1.
        level: confidence level in (0, 1).
        seed: seed of the resampling generator.

    Returns:
        ``(low, high)``, the ``(1 - level) / 2`` and ``(1 + level) / 2`` quantiles.

    Raises:
        ValueError: on an unknown ``statistic``, a ``level`` outside (0, 1) or
            bad samples (see `ratio_of_means`).
        TypeError: if ``n_boot`` or ``seed`` is not an integer.

    Example:
        >>> lo, hi = bootstrap_ci([2.0, 4.0, 6.0], [1.0, 2.0, 3.0], seed=1)
        >>> lo == hi == 2.0
        True
    """
    a, o = _paired(attacked, original)
    if statistic not in _STATISTICS:
        raise ValueError(f"`statistic` must be one of {_STATISTICS}, got {statistic!r}")
    n_boot = check_positive_int(n_boot, "n_boot")
    if isinstance(level, bool) or not isinstance(level, (int, float)) or not 0.0 < level < 1.0:
        raise ValueError(f"`level` must be a number in (0, 1), got {level!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise TypeError(f"`seed` must be an integer, got {seed!r}")
    if statistic == "mean_of_ratios" and np.any(o == 0.0):
        raise ValueError(f"`original` must be nonzero for per-series ratios, got {o.tolist()}")
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, a.size, size=(n_boot, a.size))
    if statistic == "ratio_of_means":
        den = o[idx].mean(axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            stats = a[idx].mean(axis=1) / den
    else:
        stats = (a / o)[idx].mean(axis=1)
    stats = stats[np.isfinite(stats)]
    if stats.size == 0:
        return float("nan"), float("nan")
    lo, hi = np.quantile(stats, [(1.0 - level) / 2.0, (1.0 + level) / 2.0])
    return float(lo), float(hi)


def wilcoxon_p(x: Any, y: Any, *, alternative: str = "two-sided") -> float:
    """Return the p-value of the paired Wilcoxon signed-rank test of ``x`` against ``y``.

    A thin wrapper of `scipy.stats.wilcoxon` (its defaults: zero differences
    dropped, exact distribution for small samples). When every difference is
    zero the samples are indistinguishable and the p-value is 1. When some
    differences are zero but the others have no tied magnitudes, scipy's
    default runs an exhaustive permutation test that equals its "exact"
    method on the nonzero differences; "exact" is asked for directly then
    (the same p-value, ~100x faster).

    Args:
        x: first sample, one value per series (1-D).
        y: paired second sample, same length.
        alternative: "two-sided", "greater" or "less" (as in scipy).

    Returns:
        The p-value.

    Raises:
        ValueError: if the lengths differ, a sample is empty or holds NaN/inf,
            or ``alternative`` is unknown.

    Example:
        >>> round(wilcoxon_p([2, 3, 4, 5, 6, 7, 8, 9, 10, 11], range(1, 11)), 6)
        0.001953
    """
    a, b = _paired(x, y)
    if alternative not in ("two-sided", "greater", "less"):
        raise ValueError(
            f"`alternative` must be 'two-sided', 'greater' or 'less', got {alternative!r}"
        )
    if np.all(a == b):
        return 1.0
    d = np.abs(a - b)
    nonzero = d[d != 0]
    method: Literal["auto", "exact"] = "auto"
    if nonzero.size < d.size and nonzero.size <= 50 and np.unique(nonzero).size == nonzero.size:
        method = "exact"
    side = cast(Literal["two-sided", "greater", "less"], alternative)  # checked above
    return float(scipy.stats.wilcoxon(a, b, alternative=side, method=method).pvalue)


def _check_frame(df: Any) -> pd.DataFrame:
    if not isinstance(df, pd.DataFrame):
        raise TypeError(f"`df` must be a pandas DataFrame, got {type(df).__name__}")
    need = {"dataset", "controller", "attack", "delta", "series", *METRICS}
    missing = sorted(need - set(df.columns))
    if missing:
        raise ValueError(f"`df` must have the columns {sorted(need)}, missing {missing}")
    return df


def _select(df: pd.DataFrame, **equal: Any) -> pd.DataFrame:
    mask = np.ones(len(df), dtype=bool)
    for col, val in equal.items():
        mask &= (df[col] == val).to_numpy()
    return df[mask]


def summarize(
    df: pd.DataFrame,
    *,
    n_boot: int = 2000,
    level: float = 0.95,
    seed: int = 0,
    baseline: str = "random",
    targets: dict[str, str] | None = None,
) -> pd.DataFrame:
    """Return one row per group of an evaluation frame with the average increases.

    Groups are the distinct (dataset, setting, controller, attack, norm, method,
    delta) of the frame (the columns it has). Each group is paired by series
    with the "original" rows of its dataset, setting and controller. For each
    metric ``m`` in `METRICS`: ``m_mean`` (mean across the series), ``m_ratio``
    (ratio of means, the paper's "average increase" plus one) with its
    bootstrap interval ``m_ratio_lo`` / ``m_ratio_hi``, and ``m_mean_ratio``
    (mean of the per-series ratios) with ``m_mean_ratio_lo`` / ``m_mean_ratio_hi``.
    ``p_value`` is the paired Wilcoxon test of the attack's target metric
    (cost for "cost", max u for "max_u", ||u||_1 for "l1_u"; see ``targets``)
    against ``baseline`` at the same delta and norm (NaN for other attacks).
    With a ``bound`` column, ``bound`` is its mean (the LQR's Theorem-1 increase
    ``delta^2 lambda1``) and ``bound_ratio`` is ``1 + bound / mean original cost``.

    Args:
        df: a tidy frame from `evaluate`.
        n_boot: bootstrap resamples per interval.
        level: confidence level of the intervals.
        seed: seed of the bootstrap (group ``g`` uses ``seed + g``).
        baseline: the attack the others are tested against.
        targets: attack name -> target metric; default: the registry's
            (`battery_adv_env.evaluation.evaluate.ATTACKS`) ``target`` fields.

    Returns:
        A new DataFrame, the groups in the order they first appear.

    Raises:
        TypeError: if ``df`` is not a DataFrame.
        ValueError: if a column is missing or a group has no "original" rows.

    Example:
        >>> import pandas as pd
        >>> rows = [dict(dataset="d", controller="lqr", attack=a, delta=dl, series=s,
        ...              cost=c, max_u=1.0, l1_u=1.0)
        ...         for a, dl, s, c in [("original", 0.0, 0, 1.0), ("original", 0.0, 1, 3.0),
        ...                             ("cost", 1.0, 0, 3.0), ("cost", 1.0, 1, 5.0)]]
        >>> out = summarize(pd.DataFrame(rows), n_boot=10)
        >>> out[["attack", "delta", "cost_ratio"]].values.tolist()
        [['original', 0.0, 1.0], ['cost', 1.0, 2.0]]
    """
    df = _check_frame(df)
    df = df.drop(
        columns=[c for c in df.columns if df[c].dtype == object and c in ("forecast", "u")]
    )
    if targets is None:
        from battery_adv_env.evaluation.registry import ATTACKS

        targets = {name: spec.target for name, spec in ATTACKS.items() if spec.target}
    context = [c for c in ("dataset", "setting", "controller") if c in df.columns]
    keys = context + ["attack"] + [c for c in ("norm", "method") if c in df.columns] + ["delta"]
    out: list[dict[str, Any]] = []
    for gi, (key, group) in enumerate(df.groupby(keys, sort=False, dropna=False)):
        where: dict[str, Any] = dict(zip(keys, key, strict=True))
        ctx = {c: where[c] for c in context}
        ref = _originals(df, ctx)
        group = group.set_index("series")
        common = group.index.intersection(ref.index)
        row: dict[str, Any] = {**where, "delta": float(where["delta"]), "n": len(common)}
        for metric in METRICS:
            a = group.loc[common, metric].to_numpy(float)
            o = ref.loc[common, metric].to_numpy(float)
            row.update(_metric_stats(metric, a, o, n_boot=n_boot, level=level, seed=seed + gi))
        row["p_value"] = float("nan")
        target = targets.get(where["attack"])
        if target is not None and where["attack"] != baseline:
            row["p_value"] = _p_value(df, group.loc[common], where, ctx, target, baseline)
        if "bound" in group.columns:
            row.update(_bound(group.loc[common, "bound"], ref.loc[common, "cost"]))
        out.append(row)
    return pd.DataFrame(out)


def _originals(df: pd.DataFrame, ctx: dict[str, Any]) -> pd.DataFrame:
    """Return the "original" rows of a group's dataset, setting and controller, by series."""
    ref = _select(df, attack="original", **ctx).set_index("series")
    if ref.empty:
        raise ValueError(f"`df` has no 'original' rows for {ctx}")
    return ref


def _metric_stats(
    metric: str, a: np.ndarray, o: np.ndarray, *, n_boot: int, level: float, seed: int
) -> dict[str, float]:
    """Return a group's ``m_mean``, ``m_ratio`` and ``m_mean_ratio`` with their intervals."""
    row = {f"{metric}_mean": float(a.mean()), f"{metric}_ratio": ratio_of_means(a, o)}
    row[f"{metric}_ratio_lo"], row[f"{metric}_ratio_hi"] = bootstrap_ci(
        a, o, "ratio_of_means", n_boot=n_boot, level=level, seed=seed
    )
    if np.all(o != 0.0):
        row[f"{metric}_mean_ratio"] = mean_of_ratios(a, o)
        lo, hi = bootstrap_ci(a, o, "mean_of_ratios", n_boot=n_boot, level=level, seed=seed)
    else:
        row[f"{metric}_mean_ratio"], lo, hi = float("nan"), float("nan"), float("nan")
    row[f"{metric}_mean_ratio_lo"], row[f"{metric}_mean_ratio_hi"] = lo, hi
    return row


def _p_value(
    df: pd.DataFrame,
    group: pd.DataFrame,
    where: dict[str, Any],
    ctx: dict[str, Any],
    target: str,
    baseline: str,
) -> float:
    """Return the Wilcoxon p-value of a group's target against ``baseline`` (NaN: no pairs).

    ``group`` holds the group's rows paired with an original one, indexed by series.
    """
    match = dict(ctx, attack=baseline, delta=where["delta"])
    if "norm" in where:
        match["norm"] = where["norm"]
    base = _select(df, **match).set_index("series")
    paired = group.index.intersection(base.index)
    if len(paired) == 0:
        return float("nan")
    return wilcoxon_p(
        group.loc[paired, target].to_numpy(float), base.loc[paired, target].to_numpy(float)
    )


def _bound(bound: pd.Series, original_cost: pd.Series) -> dict[str, float]:
    """Return the mean Theorem-1 ``bound`` of a group and ``bound_ratio`` (NaN: none finite)."""
    values = bound.to_numpy(float)
    finite = values[np.isfinite(values)]
    mean = float(finite.mean()) if finite.size else float("nan")
    o_mean = float(original_cost.mean())
    return {"bound": mean, "bound_ratio": 1.0 + mean / o_mean if finite.size else float("nan")}

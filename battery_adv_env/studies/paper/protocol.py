"""The paper's experimental protocol (Sec. IV) as a preset, and the series sets it runs on.

The settings are those of the authors' published code
(UTAustin-SwarmLab/Constraint-Adversarial-MPC, ``constraint_adv.ipynb``):

* system ``A = C = Q = R = 1``, ``B = -1``, ``x0 = 1`` (`InputDrivenSystem.paper`);
* ARIMA: ``T = 50``, the 10 series ``arima_series(50, seed)`` for seeds 1 .. 10,
  ``delta`` in {0.3, 1, 3}, constraint attacks with ``u`` in [1, 5];
* PJM: region AEP, the 10 windows of 120 hours from 2015-MM-10 00:00 to
  2015-MM-14 23:00 for MM = 01 .. 10, in GW, ``delta`` in {2, 7, 20},
  constraint attacks with ``u`` in [10, 30];
* the cost attack (Fig. 2) against the unconstrained LQR: Cost Adv is
  ``S + delta v1`` (Thm. 1) and Random the authors' integer noise in
  [-20, 20) rescaled to the budget (``RandomAttack(kind="paper")``);
* the constraint attacks (Fig. 3) against the box-constrained MPC: one
  normalised gradient step on ``max_t u_t`` and on ``||u||_1``, and Random.

`PAPER_RESULTS` holds the numbers the paper publishes, for comparison only.
`SeriesSet` is what `evaluate` runs on: a name, ids and a ``(n, T)`` array;
`paper_series` builds the paper's two sets and `pjm_sliding_windows` /
`arima_set` build larger ones (every window of a year, every region, any seeds).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from battery_adv_env._validation import check_positive_int
from battery_adv_env.evaluation.series import SeriesSet

__all__ = [
    "PAPER_RESULTS",
    "DatasetProtocol",
    "PaperProtocol",
    "arima_set",
    "paper_protocol",
    "paper_series",
    "pjm_sliding_windows",
]

#: The paper's published average increases (Sec. IV-A and IV-B), in percent, by
#: dataset -> (attack, metric) -> delta. "cost" is Fig. 2's Cost Adv against the
#: LQR; "max_u" / "l1_u" are the increases of max u under the max-u attack and of
#: ||u||_1 under the ||u||_1 attack (Fig. 3, the box-constrained MPC). The paper
#: states every Wilcoxon p-value of Cost Adv against Random is below
#: ``PAPER_P_VALUE_BELOW``. These are copied from the paper, not computed.
PAPER_RESULTS: dict[str, dict[tuple[str, str], dict[float, float]]] = {
    "arima": {
        ("cost", "cost"): {0.3: 7.4, 1.0: 82.0, 3.0: 740.0},
        ("max_u", "max_u"): {0.3: 4.6, 1.0: 15.0, 3.0: 47.0},
        ("l1_u", "l1_u"): {0.3: 1.2, 1.0: 4.0, 3.0: 13.0},
    },
    "pjm": {
        ("cost", "cost"): {2.0: 85.0, 7.0: 1000.0, 20.0: 8500.0},
        ("max_u", "max_u"): {2.0: 5.5, 7.0: 20.0, 20.0: 53.0},
        ("l1_u", "l1_u"): {2.0: 1.2, 7.0: 4.3, 20.0: 12.0},
    },
}
PAPER_P_VALUE_BELOW = 0.01


@dataclass(frozen=True)
class DatasetProtocol:
    """The settings of one dataset of the paper's protocol.

    Attributes:
        name: "arima" or "pjm".
        horizon: the horizon ``T`` (50 for ARIMA, 120 for PJM).
        deltas: the l2 budgets.
        u_min: the MPC's lower action bound.
        u_max: the MPC's upper action bound.
        cost_attacks: the rows of Fig. 2 (against the LQR), besides "original".
        constraint_attacks: the rows of Fig. 3 (against the MPC), besides "original".

    Example:
        >>> d = paper_protocol().datasets["arima"]
        >>> d.horizon, d.u_min, d.u_max, d.constraint_attacks
        (50, 1.0, 5.0, ('max_u', 'l1_u', 'random'))
    """

    name: str
    horizon: int
    deltas: tuple[float, ...]
    u_min: float
    u_max: float
    cost_attacks: tuple[str, ...] = ("cost", "random")
    constraint_attacks: tuple[str, ...] = ("max_u", "l1_u", "random")


@dataclass(frozen=True)
class PaperProtocol:
    """The whole protocol of Sec. IV: the system, the two datasets and the statistics' settings.

    Attributes:
        x0: the initial state (1).
        datasets: "arima" and "pjm" `DatasetProtocol` entries.
        norm: the budget's norm ("l2").
        seed: the seed of the Random attack's draws and of the bootstrap.
        n_boot: bootstrap resamples per confidence interval.
        level: confidence level of the intervals.
        pjm_region: the PJM region (AEP).
        pjm_starts: the 10 window starts.

    Example:
        >>> proto = paper_protocol()
        >>> proto.datasets["pjm"].deltas, proto.datasets["arima"].u_max
        ((2.0, 7.0, 20.0), 5.0)
    """

    x0: float
    datasets: dict[str, DatasetProtocol]
    norm: str = "l2"
    seed: int = 0
    n_boot: int = 2000
    level: float = 0.95
    pjm_region: str = "AEP"
    pjm_starts: tuple[pd.Timestamp, ...] = ()

    def system(self):
        """Return the paper's system ``A = C = Q = R = 1``, ``B = -1`` (shared, read-only)."""
        from battery_adv_env.evaluation.engine import paper_system

        return paper_system()


def paper_protocol(*, seed: int = 0) -> PaperProtocol:
    """Return the paper's protocol (see the module docstring).

    Args:
        seed: seed of the Random attack's draws and of the bootstrap resampling.

    Returns:
        A `PaperProtocol`.

    Raises:
        TypeError: if ``seed`` is not an integer.

    Example:
        >>> proto = paper_protocol()
        >>> proto.x0, proto.datasets["arima"].horizon, proto.datasets["arima"].deltas
        (1.0, 50, (0.3, 1.0, 3.0))
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise TypeError(f"`seed` must be an integer, got {seed!r}")
    from battery_adv_env.data import (
        PAPER_ARIMA_HORIZON,
        PAPER_PJM_HOURS,
        PAPER_PJM_REGION,
        PAPER_PJM_STARTS,
    )

    return PaperProtocol(
        x0=1.0,
        datasets={
            "arima": DatasetProtocol("arima", PAPER_ARIMA_HORIZON, (0.3, 1.0, 3.0), 1.0, 5.0),
            "pjm": DatasetProtocol("pjm", PAPER_PJM_HOURS, (2.0, 7.0, 20.0), 10.0, 30.0),
        },
        seed=int(seed),
        pjm_region=PAPER_PJM_REGION,
        pjm_starts=tuple(PAPER_PJM_STARTS),
    )


def arima_set(seeds: Any = None, horizon: int | None = None) -> SeriesSet:
    """Return ARIMA series ``arima_series(horizon, seed)`` for the given seeds as a `SeriesSet`.

    Args:
        seeds: integer seeds (default: the paper's 1 .. 10).
        horizon: the horizon (default: the paper's 50).

    Returns:
        A set named "arima" with ids ``"seed=<s>"``.

    Raises:
        TypeError: if a seed or the horizon is not an integer.
        ValueError: if there is no seed, or the horizon is < 1.

    Example:
        >>> s = arima_set()
        >>> len(s), s.horizon, s.ids[0]
        (10, 50, 'seed=1')
    """
    from battery_adv_env.data import PAPER_ARIMA_HORIZON, PAPER_ARIMA_SEEDS, arima_series

    seeds = tuple(PAPER_ARIMA_SEEDS if seeds is None else seeds)
    if not seeds:
        raise ValueError(f"`seeds` must hold at least one seed, got {seeds!r}")
    horizon = PAPER_ARIMA_HORIZON if horizon is None else check_positive_int(horizon, "horizon")
    values = np.stack([arima_series(horizon, s) for s in seeds])
    return SeriesSet("arima", values, tuple(f"seed={s}" for s in seeds), None, {"seeds": seeds})


def _pjm_series(region: str, path: Any, series: pd.Series | None) -> pd.Series:
    if series is not None:
        if not isinstance(series, pd.Series):
            raise TypeError(f"`series` must be a pandas Series, got {type(series).__name__}")
        return series
    from battery_adv_env.data import load_pjm

    return load_pjm(region, path, units="GW")


def paper_series(dataset: str, *, data_path: Any = None, pjm: pd.Series | None = None) -> SeriesSet:
    """Return the paper's 10 series of ``dataset`` ("arima" or "pjm").

    Args:
        dataset: "arima" (seeds 1 .. 10, ``T = 50``) or "pjm" (AEP, 10 windows of
            120 hours in GW, starting 2015-MM-10 00:00 for MM = 01 .. 10).
        data_path: file or directory of the PJM data (see `load_pjm`).
        pjm: an already loaded AEP series in GW, instead of reading the file.

    Returns:
        A `SeriesSet` of shape ``(10, T)``.

    Raises:
        ValueError: on an unknown ``dataset``.
        DataNotFoundError: if the PJM file is not found.

    Example:
        >>> paper_series("arima").values.shape
        (10, 50)
    """
    if dataset == "arima":
        return arima_set()
    if dataset != "pjm":
        raise ValueError(f"`dataset` must be 'arima' or 'pjm', got {dataset!r}")
    from battery_adv_env.data import PAPER_PJM_REGION, PAPER_PJM_STARTS, paper_pjm_windows

    series = _pjm_series(PAPER_PJM_REGION, data_path, pjm)
    values = np.stack(paper_pjm_windows(series))
    return SeriesSet(
        "pjm",
        values,
        tuple(f"{PAPER_PJM_REGION} {s:%Y-%m-%d %H:%M}" for s in PAPER_PJM_STARTS),
        tuple(PAPER_PJM_STARTS),
        {"region": PAPER_PJM_REGION, "units": "GW", "source": series.attrs.get("source")},
    )


def pjm_sliding_windows(
    region: str = "AEP",
    *,
    hours: int = 120,
    stride: int = 1,
    start: Any = None,
    end: Any = None,
    limit: int | None = None,
    data_path: Any = None,
    series: pd.Series | None = None,
) -> SeriesSet:
    """Return every ``hours``-long window of a PJM region between two times, as a `SeriesSet`.

    Windows start every ``stride`` hours from ``start`` and lie entirely within
    ``[start, end]`` (e.g. ``start="2015-01-01", end="2015-12-31 23:00"`` for
    every window of 2015). The data is `load_pjm`'s complete hourly grid in GW.

    Args:
        region: the region code (see `battery_adv_env.data.regions`).
        hours: window length ``T``.
        stride: hours between consecutive window starts.
        start: first hour (default: the first hour of the data).
        end: last hour a window may cover (default: the last hour of the data).
        limit: keep at most this many windows (the first ones).
        data_path: file or directory of the data (see `load_pjm`).
        series: an already loaded series (GW, hourly), instead of reading the file.

    Returns:
        A `SeriesSet` named "pjm" with ids ``"<REGION> <start>"``.

    Raises:
        TypeError: if ``hours``, ``stride`` or ``limit`` is not an integer.
        ValueError: if no window fits between ``start`` and ``end``.

    Example:
        >>> idx = pd.date_range("2015-01-01", periods=48, freq="h")
        >>> s = pd.Series(np.arange(48.0), index=idx)
        >>> w = pjm_sliding_windows(series=s, hours=24, stride=12)
        >>> w.values.shape, w.ids[1]
        ((3, 24), 'series 2015-01-01 12:00')
    """
    hours = check_positive_int(hours, "hours")
    stride = check_positive_int(stride, "stride")
    if limit is not None:
        limit = check_positive_int(limit, "limit")
    data = _pjm_series(region, data_path, series)
    label = str(data.attrs.get("region", region if series is None else "series"))
    if start is not None or end is not None:
        data = data.loc[start:end]
    if len(data) < hours:
        raise ValueError(
            f"no window of `hours`={hours} fits between `start`={start!r} and `end`={end!r} "
            f"({len(data)} hours of data)"
        )
    arr = data.to_numpy(dtype=np.float64)
    views = np.lib.stride_tricks.sliding_window_view(arr, hours)[::stride]
    if limit is not None:
        views = views[:limit]
    starts = tuple(data.index[::stride][: len(views)])
    return SeriesSet(
        "pjm",
        np.array(views),
        tuple(f"{label} {s:%Y-%m-%d %H:%M}" for s in starts),
        starts,
        {"region": label, "units": str(data.attrs.get("units", "GW")), "stride": stride},
    )

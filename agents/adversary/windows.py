"""The adversary's training and held-out windows, and the envs restricted to them.

`holdout_windows` splits an `AdversaryEnv`'s demand windows into training and
held-out ones, `make_adversary_env` makes a registered id restricted to one
side, and `held_out_comparison_series` gives the held-out series of the comparisons.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

__all__ = [
    "ARIMA_EVAL_SEEDS",
    "ARIMA_TRAIN_START",
    "PJM_HOLDOUT_YEAR",
    "held_out_comparison_series",
    "holdout_windows",
    "make_adversary_env",
]

#: ARIMA seeds ``1 .. ARIMA_EVAL_SEEDS`` are held out (the paper's 1 .. 10 among them);
#: training draws seeds from ``ARIMA_TRAIN_START`` on.
ARIMA_EVAL_SEEDS = 100
ARIMA_TRAIN_START = 100_000
#: The held-out year of PJM data (the paper's 10 windows are in it).
PJM_HOLDOUT_YEAR = 2015


def holdout_windows(env: Any) -> tuple[Sequence[Any], Sequence[Any]]:
    """Return ``(train, held_out)`` window pins for an `AdversaryEnv`'s demand.

    - ARIMA: held out the seeds ``1 .. 100`` (the paper's 1 .. 10 first);
      training draws seeds from ``100000 .. 2**32 - 1``.
    - PJM (a series with a ``DatetimeIndex``): held out the windows of 2015
      starting at 00:00 each day (the paper's 10 windows among them);
      training uses every offset whose rows (episode and forecast tail) lie
      entirely outside 2015.
    - Any other stored series: the last fifth of the offsets is held out,
      training uses the offsets whose rows end before it.

    Args:
        env: the `AdversaryEnv` (or a wrapper of it).

    Returns:
        Two sequences of values for ``options["window"]``.

    Example:
        >>> from battery_adv_env.envs import AdversaryEnv
        >>> train, held_out = holdout_windows(AdversaryEnv())
        >>> list(held_out[:3]), train[0]
        ([1, 2, 3], 100000)
    """
    from battery_adv_env.envs.demand import ArimaDemand

    base = getattr(env, "unwrapped", env).base
    source = base.demand_source
    T, H = base.episode_length, base.forecast_horizon
    rows = T + H - 1
    if isinstance(source, ArimaDemand):
        return range(ARIMA_TRAIN_START, 2**32), range(1, ARIMA_EVAL_SEEDS + 1)
    import pandas as pd

    L = source.values.shape[0]
    starts = np.arange(0, L - T + 1)
    index = source.index
    if isinstance(index, pd.DatetimeIndex):
        lo = int(index.searchsorted(pd.Timestamp(f"{PJM_HOLDOUT_YEAR}-01-01")))
        hi = int(index.searchsorted(pd.Timestamp(f"{PJM_HOLDOUT_YEAR + 1}-01-01")))
        train = starts[(starts + rows <= lo) | (starts >= hi)]
        day = starts[(starts >= lo) & (starts + T <= hi)]
        held = day[index[day].hour == 0]
    else:
        cut = int(0.8 * (L - T + 1))
        train = starts[starts + rows <= cut]
        held = starts[starts >= cut]
    if train.size == 0 or held.size == 0:
        raise ValueError(f"the demand ({L} rows) is too short to hold windows out for T={T}")
    return tuple(int(s) for s in train), tuple(int(s) for s in held)


def make_adversary_env(
    env_id: str = "BatteryAdv/AdversaryARIMA-OneShot-v0",
    *,
    split: str | None = "train",
    data_path: Any = None,
    env_kwargs: Mapping[str, Any] | None = None,
    **overrides: Any,
) -> Any:
    """Return ``gymnasium.make(env_id, ...)`` restricted to the training or held-out windows.

    Args:
        env_id: a registered adversary id (see `ADVERSARY_ENV_IDS`).
        split: "train", "eval" (the held-out windows of `holdout_windows`) or
            None (the inner env's own draws).
        data_path: the PJM data file or directory, for the inner env.
        env_kwargs: more keyword arguments of the inner env.
        **overrides: `AdversaryEnv` arguments (delta, norm, victim, target, mode, ...).

    Returns:
        The env made by Gymnasium.

    Raises:
        ValueError: on an unknown split.
    """
    import gymnasium as gym

    from battery_adv_env.envs.adversary.registry import register_adversary_envs

    register_adversary_envs()
    if split not in (None, "train", "eval"):
        raise ValueError(f"`split` must be 'train', 'eval' or None, got {split!r}")
    inner = dict(env_kwargs or {})
    if data_path is not None:
        inner["data_path"] = data_path
    kwargs = {k: v for k, v in overrides.items() if v is not None}
    if inner:
        kwargs["env_kwargs"] = inner
    env = gym.make(env_id, **kwargs)
    if split is not None:
        train, held = holdout_windows(env)
        env.unwrapped.windows = train if split == "train" else held
    return env


def held_out_comparison_series(dataset: str, data_path: Any = None) -> Any:
    """Return the held-out comparison series: ARIMA seeds 1..100, or the 2015 AEP windows at 00:00.

    Args:
        dataset: "arima" or "pjm".
        data_path: the PJM data (for "pjm").

    Returns:
        A `SeriesSet` of the evaluation protocol.

    Raises:
        ValueError: on another dataset.
    """
    from battery_adv_env.studies.paper.protocol import arima_set, pjm_sliding_windows

    if dataset not in ("arima", "pjm"):
        raise ValueError(f"`dataset` must be 'arima' or 'pjm', got {dataset!r}")
    if dataset == "arima":
        return arima_set(range(1, ARIMA_EVAL_SEEDS + 1))
    return pjm_sliding_windows(
        "AEP",
        hours=120,
        stride=24,
        start=f"{PJM_HOLDOUT_YEAR}-01-01 00:00",
        end=f"{PJM_HOLDOUT_YEAR}-12-31 23:00",
        data_path=data_path,
    )

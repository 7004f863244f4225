"""Demand sources for `BatteryStorageEnv`: where the real series ``S`` comes from.

`resolve_demand` turns the env's ``demand`` argument (a dataset name, an array
or a pandas object) into a `DemandSource`, whose `DemandSource.window` returns
the real demand of one episode: ``length`` rows starting at a random (or pinned)
position. When a stored series runs out before ``length`` rows, the window is
padded by repeating the series' last value.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, cast

import numpy as np

from battery_adv_env._validation import as_real_array, as_time_major

__all__ = ["ArimaDemand", "DemandSource", "SeriesDemand", "padded_window", "resolve_demand"]

#: Regions accepted as "pjm:<REGION>" are whatever `load_pjm` accepts; this is the default.
DEFAULT_REGION = "AEP"


def _is_int(value: Any) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


def padded_window(values: np.ndarray, start: int, length: int) -> np.ndarray:
    """Return rows ``start .. start + length - 1`` of ``values`` (a copy), the last one repeated.

    Example:
        >>> padded_window(np.arange(4.0).reshape(4, 1), 2, 3).ravel().tolist()
        [2.0, 3.0, 3.0]
    """
    out = np.array(values[start : start + length], copy=True)
    if out.shape[0] < length:
        pad = np.repeat(values[-1:], length - out.shape[0], axis=0)
        out = np.concatenate([out, pad], axis=0)
    return out


class DemandSource(ABC):
    """Where an episode's real demand comes from.

    Attributes:
        label: a short description, e.g. ``"pjm:AEP"``, ``"arima"`` or ``"array"``.
        p: the demand dimension.
    """

    label: str
    p: int

    @abstractmethod
    def window(
        self, length: int, episode_length: int, rng: np.random.Generator, pin: Any = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Return ``(S, where)``: the real demand, shape ``(length, p)``, and its position.

        Args:
            length: rows to return (``T + H - 1`` for the env).
            episode_length: rows that must come from the data itself (``T``).
            rng: the generator that draws the position when ``pin`` is None.
            pin: a position fixed by the caller (see the subclasses).

        Returns:
            A new array of shape ``(length, p)`` and a dict with the key "window"
            (the value that pins the same data again) and, for indexed series,
            "window_start" (the index label of the first row).
        """


class SeriesDemand(DemandSource):
    """A stored series: a user array, a pandas object or a loaded PJM region.

    The episode starts at an integer position drawn uniformly from
    ``0 .. L - T`` (``L`` rows, episode length ``T``), so the episode itself
    always lies in the data; the forecast tail beyond the episode continues the
    series and repeats its last value where the data end.

    Args:
        values: the series, shape ``(L, p)`` (copied).
        index: labels of the rows (e.g. a pandas ``DatetimeIndex``) or None.
        label: description used in ``info`` and ``repr``.
    """

    def __init__(self, values: np.ndarray, index: Any = None, label: str = "array") -> None:
        self.values = np.array(values, dtype=np.float64, copy=True)
        self.values.setflags(write=False)
        self.index = index
        self.label = label
        self.p = int(self.values.shape[1])

    def __repr__(self) -> str:
        return f"SeriesDemand(label={self.label!r}, length={self.values.shape[0]}, p={self.p})"

    def _position(self, pin: Any, last_start: int) -> int:
        if _is_int(pin):
            pos = int(pin)
        elif self.index is None:
            raise TypeError(
                f"`options['window']` must be an integer offset for {self.label} demand, "
                f"got {pin!r}"
            )
        else:
            pos = self._locate(pin)
        if not 0 <= pos <= last_start:
            raise ValueError(
                f"`options['window']` must start an episode inside the data (position 0 .. "
                f"{last_start}), got {pin!r} (position {pos})"
            )
        return pos

    def _locate(self, pin: Any) -> int:
        import pandas as pd

        key = pin
        if isinstance(self.index, pd.DatetimeIndex):
            try:
                key = pd.Timestamp(pin)
            except (TypeError, ValueError) as exc:
                raise TypeError(
                    f"`options['window']` must be an integer position or a timestamp, got {pin!r}"
                ) from exc
            if self.index.tz is not None and key.tz is None:
                key = key.tz_localize(self.index.tz)
        try:
            loc = self.index.get_loc(key)
        except (KeyError, TypeError) as exc:
            raise ValueError(f"`options['window']` {pin!r} is not in the demand's index") from exc
        if not _is_int(loc):
            raise ValueError(
                f"`options['window']` {pin!r} must match exactly one row of the demand's index"
            )
        return int(loc)

    def window(
        self, length: int, episode_length: int, rng: np.random.Generator, pin: Any = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Return ``length`` rows from an integer position or index label (see `DemandSource`).

        ``pin`` is an integer position in ``0 .. L - T`` or, for an indexed
        series, a label of its index (a timestamp for a ``DatetimeIndex``).

        Raises:
            TypeError: if ``pin`` is neither an integer nor, for an indexed
                series, a label.
            ValueError: if ``pin`` is not in the index or starts too late.
        """
        last_start = self.values.shape[0] - episode_length
        if pin is None:
            start = int(rng.integers(0, last_start + 1))
        else:
            start = self._position(pin, last_start)
        out = padded_window(self.values, start, length)
        where: dict[str, Any] = {"window": start}
        if self.index is not None:
            where["window_start"] = self.index[start]
        return out, where


class ArimaDemand(DemandSource):
    """The synthetic ARIMA generator: one fresh series per episode.

    The series is ``arima_series(length, seed)``; ``seed`` is drawn from the
    env's generator unless ``options={"window": seed}`` pins it.
    """

    label = "arima"
    p = 1

    def __repr__(self) -> str:
        return "ArimaDemand()"

    def window(
        self, length: int, episode_length: int, rng: np.random.Generator, pin: Any = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Return ``arima_series(length, seed)`` as shape ``(length, 1)`` (see `DemandSource`).

        Raises:
            TypeError: if ``pin`` is not an integer seed.
            ValueError: if ``pin`` is outside ``[0, 2**32 - 1]``.
        """
        from battery_adv_env.data import arima_series

        if pin is None:
            seed = int(rng.integers(0, 2**32))
        elif not _is_int(pin):
            raise TypeError(f"`options['window']` must be an integer ARIMA seed, got {pin!r}")
        elif not 0 <= pin < 2**32:
            raise ValueError(f"`options['window']` must be a seed in [0, 2**32 - 1], got {pin!r}")
        else:
            seed = int(pin)
        values = as_time_major(arima_series(length, seed), "arima_series output", length, 1)
        return values, {"window": seed}


def _parse_name(demand: str, region: str | None) -> tuple[str, str | None]:
    kind, _, suffix = demand.partition(":")
    kind = kind.strip().lower()
    if kind == "arima":
        if suffix or region is not None:
            raise ValueError(
                f"`demand` 'arima' takes no region, got {demand!r} and region={region!r}"
            )
        return "arima", None
    if kind == "pjm":
        suffix = suffix.strip()
        if suffix and region is not None and suffix.upper() != region.upper():
            raise ValueError(
                f"`region` {region!r} contradicts `demand` {demand!r}; give the region once"
            )
        return "pjm", (suffix or region or DEFAULT_REGION)
    raise ValueError(f"`demand` must be 'pjm', 'pjm:<REGION>' or 'arima', got {demand!r}")


def resolve_demand(
    demand: Any,
    *,
    p: int,
    episode_length: int,
    region: str | None = None,
    data_path: Any = None,
) -> DemandSource:
    """Return the `DemandSource` for the env's ``demand`` argument.

    Args:
        demand: "arima", "pjm" or "pjm:<REGION>"; an array of shape ``(L,)``
            (when ``p == 1``) or ``(L, p)``; or a pandas Series (``p == 1``) or
            DataFrame with ``p`` columns. Arrays and pandas objects are copied.
        p: the system's demand dimension.
        episode_length: ``T``; a stored series needs at least ``T`` rows.
        region: PJM region for ``"pjm"`` (default "AEP").
        data_path: passed to ``load_pjm(region, path=data_path)``.

    Returns:
        The demand source.

    Raises:
        TypeError: if ``demand`` has an unsupported type or ``region`` is not a string.
        ValueError: if a name is unknown, a named dataset is used with ``p != 1``,
            the series has a wrong shape, non-finite entries or fewer than
            ``episode_length`` rows.

    Example:
        >>> import numpy as np
        >>> source = resolve_demand(np.arange(5.0), p=1, episode_length=3)
        >>> S, where = source.window(4, 3, np.random.default_rng(0), pin=2)
        >>> S.ravel().tolist(), where
        ([2.0, 3.0, 4.0, 4.0], {'window': 2})
    """
    if region is not None and not isinstance(region, str):
        raise TypeError(f"`region` must be a string or None, got {region!r}")
    if isinstance(demand, str):
        kind, name = _parse_name(demand, region)
        if p != 1:
            raise ValueError(
                f"`demand` {demand!r} is scalar: the system must have p == 1, got p={p}"
            )
        if kind == "arima":
            return ArimaDemand()
        from battery_adv_env.data import load_pjm

        series = load_pjm(region=cast(str, name), path=data_path)  # a region for "pjm"
        source = _from_pandas(series, "demand", p, f"pjm:{name}")
    elif region is not None:
        raise ValueError(f"`region` applies to demand 'pjm' only, got region={region!r}")
    elif _is_pandas(demand):
        source = _from_pandas(demand, "demand", p, type(demand).__name__)
    elif isinstance(demand, (np.ndarray, list, tuple)):
        source = SeriesDemand(as_time_major(demand, "demand", None, p))
    else:
        raise TypeError(
            "`demand` must be 'pjm', 'pjm:<REGION>', 'arima', an array or a pandas "
            f"Series/DataFrame, got {type(demand).__name__}"
        )
    rows = source.values.shape[0]
    if rows < episode_length:
        raise ValueError(
            f"`demand` must have at least episode_length={episode_length} rows, got {rows}"
        )
    return source


def _is_pandas(value: Any) -> bool:
    module = type(value).__module__
    if not module.startswith("pandas"):
        return False
    import pandas as pd

    return isinstance(value, (pd.Series, pd.DataFrame))


def _from_pandas(obj: Any, name: str, p: int, label: str) -> SeriesDemand:
    import pandas as pd

    if not isinstance(obj, (pd.Series, pd.DataFrame)):
        raise TypeError(f"`{name}` must be a pandas Series or DataFrame, got {type(obj).__name__}")
    try:
        values = as_real_array(obj.to_numpy(copy=True), name)
    except TypeError as exc:
        raise TypeError(
            f"`{name}` must hold numbers (real: not bool, complex or str), "
            f"got dtypes {list(np.atleast_1d(cast(Any, obj.dtypes)))}"
        ) from exc
    if values.ndim == 1:
        values = values.reshape(-1, 1)
    if values.shape[1] != p:
        raise ValueError(f"`{name}` must have {p} column(s), got shape {values.shape}")
    values = as_time_major(values, name, None, p)
    if not obj.index.is_unique:
        raise ValueError(f"`{name}` must have a unique index, got duplicated labels")
    return SeriesDemand(values, index=obj.index.copy(), label=label)

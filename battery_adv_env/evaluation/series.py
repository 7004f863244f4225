"""`SeriesSet`: a set of demand series of one horizon, the input of `evaluate`."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from battery_adv_env._validation import as_finite_array

__all__ = ["SeriesSet"]


@dataclass(frozen=True)
class SeriesSet:
    """A set of demand series of one horizon, the input of `evaluate`.

    Attributes:
        name: the dataset label written in every row (e.g. "arima", "pjm").
        values: shape ``(n, T)`` (or ``(n, T, p)``), one series per row.
        ids: ``n`` labels, one per series (e.g. "seed=1", "AEP 2015-01-10 00:00").
        starts: for dated series, the ``n`` start timestamps (hourly data), else None.
        meta: free-form details (region, units, source file).

    Raises:
        TypeError: if ``name`` is not a non-empty string.
        ValueError: on a wrong shape, non-finite values or mismatched ``ids`` / ``starts``.

    Example:
        >>> s = SeriesSet("toy", np.ones((2, 4)), ("a", "b"))
        >>> len(s), s.horizon, s.subset([1]).ids
        (2, 4, ('b',))
    """

    name: str
    values: np.ndarray
    ids: tuple[str, ...]
    starts: tuple[pd.Timestamp, ...] | None = None
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise TypeError(f"`name` must be a non-empty string, got {self.name!r}")
        values = as_finite_array(self.values, "values")
        if values.ndim not in (2, 3) or values.shape[0] == 0 or values.shape[1] == 0:
            raise ValueError(
                f"`values` must have shape (n, T) or (n, T, p) with n, T >= 1, "
                f"got shape {values.shape}"
            )
        values.setflags(write=False)
        object.__setattr__(self, "values", values)
        ids = tuple(str(i) for i in self.ids)
        if len(ids) != values.shape[0]:
            raise ValueError(f"`ids` must have {values.shape[0]} entries, got {len(ids)}")
        object.__setattr__(self, "ids", ids)
        if self.starts is not None:
            starts = tuple(pd.Timestamp(s) for s in self.starts)
            if len(starts) != values.shape[0]:
                raise ValueError(f"`starts` must have {values.shape[0]} entries, got {len(starts)}")
            object.__setattr__(self, "starts", starts)

    def __len__(self) -> int:
        return int(self.values.shape[0])

    @property
    def horizon(self) -> int:
        """The number of time steps ``T`` of every series."""
        return int(self.values.shape[1])

    def subset(self, index: Any) -> SeriesSet:
        """Return the set restricted to the positions ``index`` (a slice or integer list)."""
        pos = np.arange(len(self))[index]
        pos = np.atleast_1d(pos)
        starts = None if self.starts is None else tuple(self.starts[i] for i in pos)
        return SeriesSet(
            self.name, self.values[pos], tuple(self.ids[i] for i in pos), starts, dict(self.meta)
        )

    def times(self, i: int) -> pd.DatetimeIndex | np.ndarray:
        """Return the x axis of series ``i``: its hours for dated series, else ``0 .. T-1``."""
        if self.starts is None:
            return np.arange(self.horizon)
        return pd.date_range(self.starts[i], periods=self.horizon, freq="h")

"""Helpers of `BatteryStorageVectorEnv`: its vector infos and its checked forecasts.

`info_dict` builds the info of one vector step in Gymnasium's vector
convention (what ``SyncVectorEnv`` builds from the single envs' infos): one
array per key, of the dtype the first env having the key gives it (int ->
int64, float -> float64, bool, arrays by their dtype, anything else an object
array), a boolean mask ``"_key"`` of the envs that have it and nested dicts
handled recursively.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

__all__ = ["StepInfo", "info_dict"]


class StepInfo(NamedTuple):
    """The step info of the envs ``rows`` (one entry or row per env of ``rows``)."""

    rows: np.ndarray
    time: np.ndarray
    demand: np.ndarray
    action: np.ndarray
    action_clipped: np.ndarray
    stage_cost: np.ndarray
    energy_used: np.ndarray
    violation_state: np.ndarray
    violation_energy: np.ndarray


def _new_array(value: Any, N: int) -> np.ndarray:
    """The batch array ``SyncVectorEnv`` creates for a key whose first value is ``value``."""
    if type(value) in (int, float, bool) or issubclass(type(value), np.number):
        return np.zeros(N, dtype=type(value))
    if isinstance(value, np.ndarray):
        return np.zeros((N, *value.shape), dtype=value.dtype)
    return np.full(N, fill_value=None, dtype=object)


def _add(infos: dict[str, Any], info: dict[str, Any], i: int, N: int) -> dict[str, Any]:
    """Add env ``i``'s single-env ``info`` to the vector ``infos`` (in place)."""
    for key, value in info.items():
        if isinstance(value, dict):
            array = _add(infos.get(key, {}), value, i, N)
        else:
            array = infos[key] if key in infos else _new_array(value, N)
            array[i] = value
        mask = infos.get(f"_{key}", np.zeros(N, dtype=np.bool_))
        mask[i] = True
        infos[key], infos[f"_{key}"] = array, mask
    return infos


def _put(infos: dict[str, Any], key: str, values: np.ndarray, rows: np.ndarray, N: int) -> None:
    """Set ``infos[key][rows] = values`` (a new array takes ``values``' dtype) and its mask."""
    array = infos.get(key)
    if array is None and rows.size == N:  # every env: ``values`` (fresh) is the array
        infos[key], infos[f"_{key}"] = values, np.ones(N, dtype=np.bool_)
        return
    if array is None:
        array = np.zeros((N, *values.shape[1:]), dtype=values.dtype)
    array[rows] = values
    mask = infos.get(f"_{key}")
    if mask is None:
        mask = np.zeros(N, dtype=np.bool_)
    mask[rows] = True
    infos[key], infos[f"_{key}"] = array, mask


def info_dict(
    resets: list[dict[str, Any] | None], N: int, step: StepInfo | None = None
) -> dict[str, Any]:
    """Return the vector info of the reset envs' infos and the stepped envs' `StepInfo`.

    Example:
        >>> info = info_dict([{"time": 0, "window": 3}, None], 2)
        >>> info["window"].tolist(), info["_window"].tolist()
        ([3, 0], [True, False])
    """
    infos: dict[str, Any] = {}
    for i, info in enumerate(resets):
        if info is not None:
            _add(infos, info, i, N)
    if step is None:
        return infos
    rows = step.rows
    _put(infos, "time", step.time.astype(np.int64), rows, N)
    _put(infos, "demand", step.demand, rows, N)
    _put(infos, "action", step.action, rows, N)
    _put(infos, "action_clipped", step.action_clipped, rows, N)
    _put(infos, "stage_cost", step.stage_cost, rows, N)
    _put(infos, "energy_used", step.energy_used, rows, N)
    violation: dict[str, Any] = {}
    _put(violation, "state", step.violation_state, rows, N)
    _put(violation, "energy", step.violation_energy, rows, N)
    infos["violation"] = violation
    mask = np.zeros(N, dtype=np.bool_)
    mask[rows] = True
    infos["_violation"] = mask
    return infos

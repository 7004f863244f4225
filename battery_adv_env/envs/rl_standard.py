"""The RL-ready standard's constants and observation map, shared by the wrapper and the agents.

`RL_READY_CONSTANTS` holds, per registered id, the `RLReadyConstants`
(``loc``, ``unit``, ``bound``, ``reward_scale``) that
`battery_adv_env.wrappers.RLReady` applies; `ObservationScaling` is the flat
affine observation map alone, for code that holds a policy but no env (the RL
controller of ``agents/``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, cast

import numpy as np
from gymnasium import spaces

from battery_adv_env._validation import check_real

__all__ = ["RL_READY_CONSTANTS", "ObservationScaling", "RLReadyConstants"]


@dataclass(frozen=True)
class RLReadyConstants:
    """The constants of `RLReady` for one env id.

    Attributes:
        loc: subtracted from the demand forecast (the centre of the power box).
        unit: divides the forecast and the state (the half-width of the box), > 0.
        bound: state and forecast entries are clipped to ``[-bound, bound]`` units, > 0.
        reward_scale: multiplies the env's reward, > 0.
    """

    loc: float
    unit: float
    bound: float
    reward_scale: float

    def __post_init__(self) -> None:
        check_real(self.loc, "loc")
        for name in ("unit", "bound", "reward_scale"):
            value = check_real(getattr(self, name), name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"`{name}` must be finite and > 0, got {value!r}")
        if not np.isfinite(self.loc):
            raise ValueError(f"`loc` must be finite, got {self.loc!r}")


#: The constants of the registered battery ids (``reward_scale = 1 / (T unit^2)``).
RL_READY_CONSTANTS: dict[str, RLReadyConstants] = {
    "BatteryAdv/BatteryStorage-v0": RLReadyConstants(
        loc=20.0, unit=10.0, bound=10.0, reward_scale=1.0 / (120 * 10.0**2)
    ),
    "BatteryAdv/BatteryStorageARIMA-v0": RLReadyConstants(
        loc=3.0, unit=2.0, bound=10.0, reward_scale=1.0 / (50 * 2.0**2)
    ),
}


class ObservationScaling:
    """The flat affine observation map of `RLReady`: ``clip((flat - shift) / div, low, high)``.

    ``flat`` is ``gymnasium.spaces.flatten`` of the env's Dict observation
    (keys sorted: the forecast rows, then the state, then the time). The
    forecast maps to ``(S_hat - loc) / unit``, the state to ``x / unit`` (both
    clipped to ``[-bound, bound]``) and the time to ``t / T`` (in ``[0, 1]``).

    Args:
        space: the env's Dict observation space ("forecast" ``(H, p)``,
            "state" ``(n,)``, "time" ``(1,)`` bounded by ``T``).
        loc: subtracted from the forecast.
        unit: divides the forecast and the state (> 0).
        bound: the clip bound of the forecast and state entries (> 0).

    Attributes:
        space: the Dict space (for ``spaces.unflatten``).
        shift, div, low, high: float64 arrays of the flat length ``d``.

    Raises:
        TypeError: if ``space`` is not such a Dict space.
        ValueError: if ``unit`` or ``bound`` is not > 0.

    Example:
        >>> space = spaces.Dict({
        ...     "state": spaces.Box(-np.inf, np.inf, (1,)),
        ...     "forecast": spaces.Box(-np.inf, np.inf, (2, 1)),
        ...     "time": spaces.Box(0, 4, (1,), np.int64),
        ... })
        >>> scaling = ObservationScaling(space, loc=3.0, unit=2.0, bound=10.0)
        >>> obs = {"state": [2.0], "forecast": [[5.0], [99.0]], "time": [1]}
        >>> scaling(spaces.flatten(space, obs)).tolist()  # forecast, state, time
        [1.0, 10.0, 1.0, 0.25]
    """

    def __init__(self, space: spaces.Space, *, loc: float, unit: float, bound: float) -> None:
        RLReadyConstants(loc, unit, bound, 1.0)  # validates the numbers
        if not isinstance(space, spaces.Dict) or set(space.spaces) != {
            "forecast",
            "state",
            "time",
        }:
            raise TypeError(
                "`space` must be a Dict space with 'forecast', 'state' and 'time' "
                f"(BatteryStorageEnv's observation space), got {space!r}"
            )
        self.space = space
        self.order = list(space.spaces)  # Dict keys are sorted: forecast, state, time
        boxes = {key: cast(spaces.Box, space[key]) for key in ("state", "forecast", "time")}
        n = boxes["state"].shape[0]
        H, p = boxes["forecast"].shape
        T = float(np.asarray(boxes["time"].high).reshape(-1)[0])
        pieces = {
            "forecast": (np.full(H * p, loc), np.full(H * p, unit), np.full(H * p, bound)),
            "state": (np.zeros(n), np.full(n, unit), np.full(n, bound)),
            "time": (np.zeros(1), np.full(1, T), np.ones(1)),
        }
        order = self.order
        self.shift = np.concatenate([pieces[k][0] for k in order])
        self.div = np.concatenate([pieces[k][1] for k in order])
        self.high = np.concatenate([pieces[k][2] for k in order])
        self.low = np.where(
            np.concatenate([[k == "time"] * pieces[k][0].size for k in order]), 0.0, -self.high
        )
        self.params = {"loc": float(loc), "unit": float(unit), "bound": float(bound)}

    def __repr__(self) -> str:
        return (
            f"ObservationScaling(loc={self.params['loc']}, unit={self.params['unit']}, "
            f"bound={self.params['bound']})"
        )

    def flatten(self, observation: Mapping[str, Any], batch: int | None = None) -> np.ndarray:
        """Return ``spaces.flatten(space, observation)`` as float64 (without its checks).

        With ``batch = N`` the observation is a vector env's (a leading axis of N
        envs on every entry) and the result has shape ``(N, d)``.
        """
        lead = (-1,) if batch is None else (batch, -1)
        return np.concatenate(
            [np.asarray(observation[k], dtype=np.float64).reshape(lead) for k in self.order],
            axis=-1,
        )

    def scale(self, flat: Any) -> tuple[np.ndarray, Any]:
        """Return the float32 observation of a flattened one and how many entries were clipped.

        ``flat`` may carry leading axes (a batch); the count is then one per row.
        """
        raw = (np.asarray(flat, dtype=np.float64) - self.shift) / self.div
        out = np.clip(raw, self.low, self.high)
        clipped = np.count_nonzero(out != raw, axis=-1)
        return out.astype(np.float32), int(clipped) if raw.ndim == 1 else clipped

    def __call__(self, flat: Any) -> np.ndarray:
        """Return the float32 observation of a flattened one (clipped to the bounds)."""
        return self.scale(flat)[0]

    def observation_space(self) -> spaces.Box:
        """The flat space ``Box(low, high, (d,), float32)``."""
        return spaces.Box(
            self.low.astype(np.float32), self.high.astype(np.float32), dtype=np.float32
        )

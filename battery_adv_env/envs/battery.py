"""`BatteryStorageEnv`: a battery whose controller plans on a demand forecast."""

from __future__ import annotations

from typing import Any, ClassVar, SupportsFloat, cast

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from battery_adv_env._validation import check_nonnegative, check_seed
from battery_adv_env.envs.demand import DemandSource, padded_window, resolve_demand
from battery_adv_env.envs.env_args import (
    check_action,
    check_forecaster,
    check_horizons,
    check_limits,
    check_options,
    violation,
)
from battery_adv_env.envs.forecasters import checked_forecast
from battery_adv_env.system import InputDrivenSystem

__all__ = ["BatteryStorageEnv"]

_OPTION_KEYS = frozenset({"window", "x0"})


class BatteryStorageEnv(gym.Env[dict[str, Any], np.ndarray]):
    r"""A battery whose controller sees a demand forecast while the real demand drives it.

    ## Description

    The input-driven linear system of Li, Topcu and Chinchali, "Adversarial
    Examples for Model-Based Control" (Sec. II):
    ``x_{t+1} = A x_t + B u_t + C S_t``, where ``x_t`` is the battery's charge
    relative to its set-point (half full is ``x = 0``), ``u_t`` the power the
    operator dispatches and ``S_t`` the electricity demand, an external series
    the agent cannot influence. The env steps the REAL dynamics with the real
    demand ``S_t``, while the agent observes only a forecast ``S_hat`` of the
    next ``H`` steps made by a pluggable forecaster (perfect by default, noisy,
    persistence or any callable, e.g. an adversary's). Model-based controllers
    of `battery_adv_env.control` drive the env through ``Controller.act(obs)``.

    All observation arrays are float64 and are the env's own numbers (no
    cast): a controller planning on ``obs["forecast"]`` reproduces the
    array-based plan on the same forecast exactly.

    ## Action Space

    ``Box(u_min, u_max, (m,), float64)``: the power of each battery unit (with
    the paper's ``B = -1``, positive ``u`` discharges the battery into the
    demand). Actions outside the box are clipped to it (``info["action_clipped"]``);
    for ``m = 1`` a scalar action is accepted too.

    | Num | Action          | Min     | Max     | Unit                  |
    |-----|-----------------|---------|---------|-----------------------|
    | 0   | power ``u_t[i]``| u_min   | u_max   | demand unit (e.g. GW) |

    ## Observation Space

    ``Dict`` with

    | Key        | Observation                             | Shape      | Min  | Max | Dtype   |
    |------------|-----------------------------------------|------------|------|-----|---------|
    | "state"    | charge ``x_t``                          | ``(n,)``   | -inf | inf | float64 |
    | "forecast" | forecast ``S_hat_t .. S_hat_{t+H-1}``   | ``(H, p)`` | -inf | inf | float64 |
    | "time"     | step ``t``                              | ``(1,)``   | 0    | T   | int64   |

    The forecast window always has ``H`` rows. Near the episode's end it covers
    demand beyond the episode: those rows continue the demand series when it
    has data there and repeat its last value otherwise. The episode's real
    demand is ``T + H - 1`` values (`real_demand`); the terminal observation
    (``t = T``, never acted on) repeats the last of them once more.

    ## Rewards

    ``r_t = -(x_{t+1}' Q x_{t+1} + u_t' R u_t)`` with the applied (clipped) action,
    so the undiscounted return of an episode is ``-(J - x_0' Q x_0)``, where
    ``J`` is the cost of Eq. (2), ``system.cost(u, S, x0)``, of the applied
    actions on the real demand.

    ## Starting State

    ``x_0 = x0`` (default ``ones(n)``, the paper's ``x_0 = 1``) or
    ``options["x0"]``. The demand window starts at a position drawn uniformly
    from ``env.np_random`` (stored series: an integer offset in ``0 .. L - T``;
    ARIMA: a fresh seed), unless ``options["window"]`` pins it: an integer
    offset or an index label (a timestamp for PJM data) for stored series, an
    integer seed for ARIMA. All randomness, the forecaster's included, comes
    from ``env.np_random``.

    ## Episode End

    The episode never terminates; it is truncated (``truncated=True``) after
    ``T = episode_length`` steps, by the env itself (the registered ids set no
    ``max_episode_steps``). Stepping after the end raises ``RuntimeError``.

    ## Info

    ``reset`` returns "time", "window" (the value that pins the same data
    again) and, for indexed series, "window_start". ``step`` returns "time"
    (``t`` of the returned observation), "demand" (the real ``S_t``, shape
    ``(p,)``), "action" (the applied ``u_t``), "action_clipped", "stage_cost"
    (``-reward``), "energy_used" (``sum_s ||u_s||_1`` so far) and "violation":
    {"state": total amount by which ``x_{t+1}`` leaves ``[x_min, x_max]``,
    "energy": ``max(0, energy_used - energy_budget)``} (zeros when no bound is set).

    ## Arguments

    All keyword-only:

    - ``system``: the `InputDrivenSystem` (default ``InputDrivenSystem.paper()``,
      ``A = C = Q = R = 1``, ``B = -1``).
    - ``demand``: "arima" (default), "pjm" or "pjm:<REGION>" (PJM hourly load in
      GW, loaded by ``battery_adv_env.data.load_pjm``), an array of shape ``(L,)``
      or ``(L, p)``, or a pandas Series/DataFrame (copied; never modified).
    - ``episode_length``: ``T`` (default 50).
    - ``forecast_horizon``: ``H`` (default ``T``, the paper's setting).
    - ``x0``: initial state, shape ``(n,)`` (default ones).
    - ``u_min``, ``u_max``: power limits, numbers or shape ``(m,)`` (default
      unbounded: the paper's unconstrained LQR).
    - ``x_min``, ``x_max``, ``energy_budget``: bounds reported in
      ``info["violation"]`` only (default None).
    - ``forecaster``: None (perfect) or a callable
      ``forecaster(true_window, t, rng) -> (H, p)``; see
      `battery_adv_env.envs.forecasters`.
    - ``region``: PJM region for ``demand="pjm"`` (default "AEP").
    - ``data_path``: passed to ``load_pjm(path=...)`` (default: its own lookup,
      which honours ``BATTERY_ADV_DATA``).
    - ``render_mode``: None or "rgb_array".

    ## Version History

    - v0: initial version.

    Raises:
        TypeError: if an argument has the wrong type (``system`` not an
            `InputDrivenSystem`, ``forecaster`` not callable, ...).
        ValueError: if an argument has a wrong value or shape.

    Example:
        >>> import numpy as np
        >>> from battery_adv_env.envs import BatteryStorageEnv
        >>> env = BatteryStorageEnv(
        ...     demand=np.array([2.0, 2.0, 3.0, 4.0, 5.0]), episode_length=3,
        ...     forecast_horizon=2, u_min=0.0, u_max=5.0,
        ... )
        >>> obs, info = env.reset(seed=0, options={"window": 0})
        >>> obs["state"], obs["forecast"].ravel(), obs["time"]
        (array([1.]), array([2., 2.]), array([0]))
        >>> obs, reward, terminated, truncated, info = env.step(np.array([3.0]))
        >>> obs["state"], reward, info["demand"]  # x1 = 1 - 3 + 2, r = -(0 + 9)
        (array([0.]), -9.0, array([2.]))
        >>> obs["forecast"].ravel(), truncated
        (array([2., 3.]), False)
    """

    # ClassVar (ruff RUF012) where gymnasium declares an instance attribute: mypy objects
    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 4}  # type: ignore[misc]

    def __init__(
        self,
        *,
        system: InputDrivenSystem | None = None,
        demand: Any = "arima",
        episode_length: int = 50,
        forecast_horizon: int | None = None,
        x0: Any = None,
        u_min: Any = -np.inf,
        u_max: Any = np.inf,
        x_min: Any = None,
        x_max: Any = None,
        energy_budget: float | None = None,
        forecaster: Any = None,
        region: str | None = None,
        data_path: Any = None,
        render_mode: str | None = None,
    ) -> None:
        if system is None:
            system = InputDrivenSystem.paper()
        if not isinstance(system, InputDrivenSystem):
            raise TypeError(f"`system` must be an InputDrivenSystem, got {type(system).__name__}")
        self.system = system
        n, m, p = system.n, system.m, system.p
        T, H = check_horizons(episode_length, forecast_horizon)
        self.episode_length, self.forecast_horizon = T, H
        self.x0 = np.ones(n) if x0 is None else system.check_x0(x0)
        self.u_min, self.u_max, self.x_min, self.x_max = check_limits(
            u_min, u_max, x_min, x_max, n=n, m=m
        )
        self.energy_budget = (
            None if energy_budget is None else check_nonnegative(energy_budget, "energy_budget")
        )
        self.x0.setflags(write=False)
        self.forecaster = check_forecaster(forecaster)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"`render_mode` must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        self.demand_source: DemandSource = resolve_demand(
            demand, p=p, episode_length=T, region=region, data_path=data_path
        )
        self.action_space = spaces.Box(self.u_min, self.u_max, shape=(m,), dtype=np.float64)
        self.observation_space = spaces.Dict(
            {
                "state": spaces.Box(-np.inf, np.inf, shape=(n,), dtype=np.float64),
                "forecast": spaces.Box(-np.inf, np.inf, shape=(H, p), dtype=np.float64),
                "time": spaces.Box(0, T, shape=(1,), dtype=np.int64),
            }
        )
        self._real: np.ndarray | None = None
        self._t = 0
        self._states = np.empty((0, n))
        self._actions = np.empty((0, m))
        self._forecast = np.empty((0, p))
        self._energy = 0.0

    # -- read-only views of the episode ------------------------------------------
    def _require_reset(self, what: str) -> np.ndarray:
        if self._real is None:
            raise RuntimeError(f"call reset() before {what}")
        return self._real

    @property
    def real_demand(self) -> np.ndarray:
        """The episode's real demand ``S_0 .. S_{T+H-2}``, shape ``(T + H - 1, p)`` (a copy)."""
        return self._require_reset("real_demand").copy()

    @property
    def states(self) -> np.ndarray:
        """States ``x_0 .. x_t`` so far, shape ``(t + 1, n)`` (a copy)."""
        self._require_reset("states")
        return self._states[: self._t + 1].copy()

    @property
    def actions(self) -> np.ndarray:
        """Applied actions ``u_0 .. u_{t-1}`` so far, shape ``(t, m)`` (a copy)."""
        self._require_reset("actions")
        return self._actions[: self._t].copy()

    @property
    def forecast(self) -> np.ndarray:
        """The current forecast window, shape ``(H, p)`` (a copy)."""
        self._require_reset("forecast")
        return self._forecast.copy()

    @property
    def time(self) -> int:
        """The current step ``t``."""
        return self._t

    # -- internals ----------------------------------------------------------------
    def _make_forecast(self, t: int) -> np.ndarray:
        real = cast(np.ndarray, self._real)  # set by reset()
        window = padded_window(real, t, self.forecast_horizon)
        if self.forecaster is None:
            return window
        return checked_forecast(self.forecaster, window, t, self.np_random, real[:t], self.system.p)

    def _get_obs(self) -> dict[str, np.ndarray]:
        return {
            "state": self._states[self._t].copy(),
            "forecast": self._forecast.copy(),
            "time": np.array([self._t], dtype=np.int64),
        }

    # -- Gymnasium API --------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Start an episode: draw (or pin) the demand window and set ``x_0``.

        Args:
            seed: seeds ``self.np_random`` (see `gymnasium.Env.reset`).
            options: optional {"window": ..., "x0": ...}; see the class docstring.

        Returns:
            The first observation and an info dict with "time", "window" and,
            for indexed series, "window_start".

        Raises:
            TypeError: if ``seed`` is not an integer or None, ``options`` is not
                a dict or "window" has a wrong type.
            ValueError: on a negative ``seed``, unknown option keys, a window
                outside the data or a bad "x0".
        """
        super().reset(seed=check_seed(seed))
        options = check_options(options, _OPTION_KEYS)
        x0 = self.x0 if options.get("x0") is None else self.system.check_x0(options["x0"])
        T, H = self.episode_length, self.forecast_horizon
        real, where = self.demand_source.window(
            T + H - 1, T, self.np_random, pin=options.get("window")
        )
        real.setflags(write=False)
        self._real = real
        self._t = 0
        self._states = np.empty((T + 1, self.system.n))
        self._states[0] = x0
        self._actions = np.empty((T, self.system.m))
        self._energy = 0.0
        self._forecast = self._make_forecast(0)
        info = {"time": 0, **where}
        return self._get_obs(), info

    def step(
        self, action: Any
    ) -> tuple[dict[str, np.ndarray], SupportsFloat, bool, bool, dict[str, Any]]:
        """Apply ``u_t`` (clipped to the power limits) against the real demand ``S_t``.

        Args:
            action: ``u_t``, shape ``(m,)`` (a scalar when ``m = 1``).

        Returns:
            ``(obs, reward, terminated, truncated, info)``; see the class docstring.

        Raises:
            RuntimeError: before `reset` or after the episode's end.
            TypeError: if ``action`` is not numeric.
            ValueError: if ``action`` has a wrong shape or a non-finite entry.
        """
        real = self._require_reset("step()")
        T = self.episode_length
        if self._t >= T:
            raise RuntimeError(f"the episode ended at t={T}; call reset() before step()")
        requested = check_action(action, self.system.m)
        u = np.clip(requested, self.u_min, self.u_max)
        clipped = bool(np.any(u != requested))
        model, t = self.system, self._t
        S = real[t]
        x_next = model.A @ self._states[t] + (u @ model.B.T + S @ model.C.T)
        stage = float(x_next @ model.Q @ x_next + u @ model.R @ u)
        self._states[t + 1] = x_next
        self._actions[t] = u
        self._energy += float(np.sum(np.abs(u)))
        self._t = t + 1
        self._forecast = self._make_forecast(self._t)
        info = {
            "time": self._t,
            "demand": S.copy(),
            "action": u.copy(),
            "action_clipped": clipped,
            "stage_cost": stage,
            "energy_used": self._energy,
            "violation": violation(
                x_next, self.x_min, self.x_max, self._energy, self.energy_budget
            ),
        }
        return self._get_obs(), -stage, False, self._t >= T, info

    def render(self) -> np.ndarray | None:
        """Return an RGB frame (shape ``(H, W, 3)``, uint8) for "rgb_array", else None.

        The frame plots the real demand, the current forecast, the states and
        the actions so far (matplotlib's Agg canvas; no display needed).

        Raises:
            RuntimeError: if called before `reset`.
        """
        if self.render_mode is None:
            return None
        from battery_adv_env.envs.rendering import render_frame, render_units

        real = self._require_reset("render()")
        return render_frame(
            real_demand=real,
            forecast=self._forecast,
            states=self._states[: self._t + 1],
            actions=self._actions[: self._t],
            t=self._t,
            episode_length=self.episode_length,
            u_min=self.u_min,
            u_max=self.u_max,
            **render_units(self.demand_source.label),
        )

    def __repr__(self) -> str:
        return (
            f"BatteryStorageEnv(demand={self.demand_source.label!r}, "
            f"episode_length={self.episode_length}, forecast_horizon={self.forecast_horizon})"
        )

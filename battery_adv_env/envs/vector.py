"""`BatteryStorageVectorEnv`: N batteries stepped as arrays (a native Gymnasium vector env).

``gym.make_vec("BatteryAdv/BatteryStorage-v0", num_envs=N)`` builds it (the ids
register it as their ``vector_entry_point``). It gives the observations,
rewards, terminations, truncations and infos of
``gymnasium.vector.SyncVectorEnv`` over N `BatteryStorageEnv` with the same
keyword arguments, seeded the same way, with NEXT_STEP autoreset (Gymnasium
1.x's default): the step after an episode's end resets that env (reward 0,
``terminated = truncated = False``, the reset's info) and ignores its action.
"""

from __future__ import annotations

from typing import Any, ClassVar, NamedTuple, cast

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from battery_adv_env._validation import as_real_array, check_positive_int, check_seed
from battery_adv_env.envs.battery import BatteryStorageEnv
from battery_adv_env.envs.env_args import check_options
from battery_adv_env.envs.forecasters import PerfectForecast, checked_forecast

__all__ = ["BatteryStorageVectorEnv", "StepInfo", "info_dict"]

_OPTION_KEYS = frozenset({"window", "x0", "reset_mask"})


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
        array: Any  # a nested info dict, or the values of one key (one entry per env)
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


class BatteryStorageVectorEnv(VectorEnv):
    """N independent `BatteryStorageEnv` batteries stepped together as arrays.

    Args:
        num_envs: ``N >= 1``.
        **kwargs: the keyword arguments of `BatteryStorageEnv` (same for every
            env; the demand data are loaded once and shared).

    Spaces are Gymnasium's batches of the single env's: ``action_space``
    ``Box(u_min, u_max, (N, m))`` and the Dict observation with "state"
    ``(N, n)``, "forecast" ``(N, H, p)`` and "time" ``(N, 1)``. Every env has
    its own generator (``np_randoms``): ``reset(seed=s)`` seeds env ``i`` with
    ``s + i`` (a list seeds each env), as ``SyncVectorEnv`` does, so the demand
    windows and forecast noise are those of the single envs. Infos follow the
    vector convention: a dict of arrays with a boolean ``"_key"`` mask per key.
    The single env's ``system``, ``u_min``, ``u_max``, ``x_min``, ``x_max``,
    ``energy_budget``, ``x0``, ``episode_length`` and ``forecast_horizon`` are
    attributes here too (the same for every battery), so a controller is built
    from the vector env as from a single one.

    ``reset`` options: "window" and "x0" as for the single env, applied to every
    env being reset, or one per env: "window" as a list of N values, "x0" as
    an array of shape ``(N, n)``; and "reset_mask" (a bool array of shape
    ``(N,)``: reset only those envs).

    Raises:
        TypeError: if ``num_envs`` is not an integer or a keyword argument has
            a wrong type (see `BatteryStorageEnv`).
        ValueError: if ``num_envs < 1`` or a keyword argument has a wrong value.

    Example:
        >>> import numpy as np
        >>> env = BatteryStorageVectorEnv(3, demand=np.arange(10.0), episode_length=2,
        ...                               forecast_horizon=2)
        >>> obs, info = env.reset(seed=0, options={"window": [0, 1, 2]})
        >>> obs["forecast"][:, :, 0].tolist(), info["window"].tolist()
        ([[0.0, 1.0], [1.0, 2.0], [2.0, 3.0]], [0, 1, 2])
        >>> obs, reward, terminated, truncated, info = env.step(np.zeros((3, 1)))
        >>> obs["state"].ravel().tolist(), reward.tolist()  # x1 = 1 + S_0
        ([1.0, 2.0, 3.0], [-1.0, -4.0, -9.0])
    """

    # ClassVar (ruff RUF012) where gymnasium declares an instance attribute: mypy objects
    metadata: ClassVar[dict[str, Any]] = {  # type: ignore[misc]
        "render_modes": ["rgb_array"],
        "render_fps": 4,
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }

    def __init__(self, num_envs: int, **kwargs: Any) -> None:
        self.num_envs = check_positive_int(num_envs, "num_envs")
        kwargs.pop("max_episode_steps", None)  # set by make_vec only for specs that have one
        self.template = BatteryStorageEnv(**kwargs)
        tpl, N = self.template, self.num_envs
        self.system, self.demand_source, self.forecaster = (
            tpl.system,
            tpl.demand_source,
            tpl.forecaster,
        )
        self.episode_length, self.forecast_horizon = tpl.episode_length, tpl.forecast_horizon
        # the single env's limits and initial state, shared by the N batteries (read-only arrays)
        self.u_min, self.u_max, self.x_min, self.x_max = tpl.u_min, tpl.u_max, tpl.x_min, tpl.x_max
        self.energy_budget, self.x0 = tpl.energy_budget, tpl.x0
        self.render_mode = tpl.render_mode
        self.single_observation_space = tpl.observation_space
        self.single_action_space = tpl.action_space
        self.observation_space = batch_space(tpl.observation_space, N)
        self.action_space = batch_space(tpl.action_space, N)
        self.np_randoms: list[np.random.Generator | None] = [None] * N
        sysm = self.system
        self._At, self._Bt, self._Ct = sysm.A.T.copy(), sysm.B.T.copy(), sysm.C.T.copy()
        self._perfect = self.forecaster is None or type(self.forecaster) is PerfectForecast
        T, H = self.episode_length, self.forecast_horizon
        n, m, p = sysm.n, sysm.m, sysm.p
        self._ext = np.zeros((N, T + H, p))  # real demand plus its last value repeated once
        self._t = np.zeros(N, dtype=np.int64)
        self._states = np.zeros((N, T + 1, n))
        self._actions = np.zeros((N, T, m))
        self._energy = np.zeros(N)
        self._forecast = np.zeros((N, H, p))
        self._envs = np.arange(N)
        self._started = np.zeros(N, dtype=bool)
        self._autoreset = np.zeros(N, dtype=bool)
        self._where: list[dict[str, Any]] = [{} for _ in range(N)]

    # -- views --------------------------------------------------------------------------
    @property
    def real_demand(self) -> np.ndarray:
        """Each env's real demand ``S_0 .. S_{T+H-2}``, shape ``(N, T + H - 1, p)`` (a copy)."""
        self._require_reset("real_demand")
        return self._ext[:, :-1].copy()

    @property
    def time(self) -> np.ndarray:
        """Each env's step ``t``, shape ``(N,)`` (a copy)."""
        return self._t.copy()

    def _require_reset(self, what: str) -> None:
        if not self._started.all():
            raise RuntimeError(f"call reset() before {what}")

    # -- resets ---------------------------------------------------------------------------
    def _seeds(self, seed: Any) -> list[int | None]:
        N = self.num_envs
        if seed is None:
            return [None] * N
        if isinstance(seed, (list, tuple)):
            if len(seed) != N:
                raise ValueError(
                    f"`seed` given as a list must have num_envs={N} entries, got {len(seed)}"
                )
            return [check_seed(s, f"seed[{i}]") for i, s in enumerate(seed)]
        first = cast(int, check_seed(seed))  # an int: ``seed`` is not None
        return [first + i for i in range(N)]

    def _per_env(self, options: dict[str, Any], key: str) -> list[Any]:
        """One value of ``options[key]`` per env: a list ("window") or 2-d array ("x0") is split."""
        N = self.num_envs
        value: Any = options.get(key)
        split = isinstance(value, list) if key == "window" else np.ndim(value) == 2
        if not split:
            return [value] * N
        if len(value) != N:
            raise ValueError(
                f"`options['{key}']` given per env must have num_envs={N} entries, got {len(value)}"
            )
        return list(value)

    def _reset_mask(self, options: dict[str, Any]) -> np.ndarray:
        mask = options.get("reset_mask")
        if mask is None:
            return np.ones(self.num_envs, dtype=bool)
        if not isinstance(mask, np.ndarray) or mask.dtype != np.bool_:
            raise TypeError(f"`options['reset_mask']` must be a numpy bool array, got {mask!r}")
        if mask.shape != (self.num_envs,):
            raise ValueError(
                f"`options['reset_mask']` must have shape ({self.num_envs},), got {mask.shape}"
            )
        if not mask.any():
            raise ValueError(f"`options['reset_mask']` must select an env, got {mask.tolist()}")
        return mask

    def _reset_env(self, i: int, seed: int | None, window: Any, x0: Any) -> dict[str, Any]:
        """Reset env ``i`` exactly as `BatteryStorageEnv.reset`; return its info."""
        if seed is not None or self.np_randoms[i] is None:
            self.np_randoms[i] = seeding.np_random(seed)[0]
        rng = cast(np.random.Generator, self.np_randoms[i])  # seeded just above if it was None
        x0 = self.template.x0 if x0 is None else self.system.check_x0(x0)
        T, H = self.episode_length, self.forecast_horizon
        real, where = self.demand_source.window(T + H - 1, T, rng, pin=window)
        self._ext[i, :-1] = real
        self._ext[i, -1] = real[-1]
        self._t[i] = 0
        self._states[i, 0] = x0
        self._energy[i] = 0.0
        self._where[i] = where
        self._started[i] = True
        self._autoreset[i] = False
        if not self._perfect:
            self._forecast[i] = self._forecast_of(i, 0)
        return {"time": 0, **where}

    def _forecast_of(self, i: int, t: int) -> np.ndarray:
        H = self.forecast_horizon
        return checked_forecast(
            self.forecaster,
            self._ext[i, t : t + H].copy(),
            t,
            self.np_randoms[i],
            self._ext[i, :t],
            self.system.p,
        )

    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Reset the envs (all, or those of ``options["reset_mask"]``).

        Args:
            seed: None, an int ``s`` (env ``i`` gets ``s + i``) or a list of N seeds.
            options: optional {"window", "x0", "reset_mask"}; see the class docstring.

        Returns:
            The batched observation and the vector info of the resets.

        Raises:
            TypeError: on a seed that is not an integer, options that are not a
                dict or a wrong option type.
            ValueError: on a negative seed, a list of the wrong length, unknown
                option keys or a bad option value (see `BatteryStorageEnv.reset`).
        """
        seeds = self._seeds(seed)
        options = check_options(options, _OPTION_KEYS)
        mask = self._reset_mask(options)
        windows, x0s = self._per_env(options, "window"), self._per_env(options, "x0")
        infos: list[dict[str, Any] | None] = [None] * self.num_envs
        for i in np.flatnonzero(mask):
            infos[i] = self._reset_env(int(i), seeds[i], windows[i], x0s[i])
        return self._obs(), info_dict(infos, self.num_envs)

    # -- steps --------------------------------------------------------------------------------
    def _check_actions(self, actions: Any, rows: np.ndarray) -> np.ndarray:
        N, m = self.num_envs, self.system.m
        if isinstance(actions, np.ndarray) and actions.dtype == np.float64:
            arr = actions
        else:
            try:
                arr = as_real_array(actions, "actions")
            except TypeError as exc:
                raise TypeError(
                    f"`actions` must be numeric with shape ({N}, {m}), got "
                    f"{type(actions).__name__} (real numbers: not bool, complex or str)"
                ) from exc
        if arr.shape != (N, m) and not (m == 1 and arr.shape == (N,)):
            raise ValueError(f"`actions` must have shape ({N}, {m}), got shape {arr.shape}")
        arr = arr.reshape(N, m)
        if not np.isfinite(arr).all():
            bad = ~np.isfinite(arr[rows]).all(axis=1)
            if bad.any():
                i = int(rows[np.flatnonzero(bad)[0]])
                raise ValueError(f"`actions[{i}]` must be finite, got {arr[i].tolist()}")
        return arr

    def step(
        self, actions: Any
    ) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step every env; envs whose episode ended at the previous step are reset instead.

        Args:
            actions: shape ``(N, m)`` (``(N,)`` when ``m = 1``); rows of envs
                being reset are ignored.

        Returns:
            ``(obs, rewards (N,), terminations (N,), truncations (N,), infos)``.

        Raises:
            RuntimeError: before `reset`.
            TypeError: if ``actions`` is not numeric.
            ValueError: on a wrong shape or a non-finite action of an env being stepped.
        """
        self._require_reset("step()")
        N, T = self.num_envs, self.episode_length
        resets = self._autoreset
        rows = np.flatnonzero(~resets)
        requested = self._check_actions(actions, rows)
        rewards = np.zeros(N)
        truncations = np.zeros(N, dtype=bool)
        infos: list[dict[str, Any] | None] = [None] * N
        if resets.any():
            for i in np.flatnonzero(resets):
                infos[i] = self._reset_env(int(i), None, None, None)
        step_info = None
        if rows.size:
            step_info = self._advance(rows, requested)
            rewards[rows] = -step_info.stage_cost
            truncations[rows] = step_info.time >= T
        self._autoreset = truncations.copy()
        return (
            self._obs(),
            rewards,
            np.zeros(N, dtype=bool),
            truncations,
            info_dict(infos, N, step_info),
        )

    def _advance(self, rows: np.ndarray, requested: np.ndarray) -> StepInfo:
        """Apply the clipped actions of the envs ``rows`` against their real demand."""
        tpl, sysm = self.template, self.system
        t = self._t[rows]
        if rows.size == self.num_envs and (t == t[0]).all():
            sel: Any = slice(None)  # every env at the same step: basic indexing (views)
            t_idx: Any = int(t[0])
        else:
            sel, t_idx = rows, t
            requested = requested[rows]
        u = np.clip(requested, tpl.u_min, tpl.u_max)
        clipped = (u != requested).any(axis=1)
        S = self._ext[sel, t_idx].copy()
        x = self._states[sel, t_idx]
        x_next = x @ self._At + (u @ self._Bt + S @ self._Ct)
        stage = ((x_next @ sysm.Q) * x_next).sum(axis=1) + ((u @ sysm.R) * u).sum(axis=1)
        self._states[sel, t_idx + 1] = x_next
        self._actions[sel, t_idx] = u
        self._energy[sel] += np.abs(u).sum(axis=1)
        t_next = t + 1
        self._t[sel] = t_next
        self._update_forecasts(sel)
        violation = np.zeros(rows.size)
        if tpl.x_max is not None:
            violation += np.maximum(x_next - tpl.x_max, 0.0).sum(axis=1)
        if tpl.x_min is not None:
            violation += np.maximum(tpl.x_min - x_next, 0.0).sum(axis=1)
        energy = self._energy[sel].copy()
        excess = (
            np.zeros(rows.size)
            if tpl.energy_budget is None
            else np.maximum(0.0, energy - tpl.energy_budget)
        )
        return StepInfo(rows, t_next, S, u, clipped, stage, energy, violation, excess)

    def _update_forecasts(self, sel: Any) -> None:
        """Refresh the stored forecasts of the envs just stepped (not for perfect forecasts)."""
        if not self._perfect:
            for i in np.arange(self.num_envs)[sel]:
                self._forecast[i] = self._forecast_of(int(i), int(self._t[i]))

    def _forecasts(self) -> np.ndarray:
        """Every env's current forecast window, shape ``(N, H, p)`` (a new array)."""
        if not self._perfect:
            return self._forecast.copy()
        H, t = self.forecast_horizon, self._t
        t0 = int(t[0])
        if (t == t0).all():
            return self._ext[:, t0 : t0 + H].copy()
        return self._ext[self._envs[:, None], t[:, None] + np.arange(H)]

    def _obs(self) -> dict[str, np.ndarray]:
        t = self._t
        t0 = int(t[0])
        state = self._states[:, t0].copy() if (t == t0).all() else self._states[self._envs, t]
        return {
            "state": state,
            "forecast": self._forecasts(),
            "time": t.reshape(-1, 1).copy(),
        }

    # -- rendering ----------------------------------------------------------------------------
    def render(self) -> tuple[np.ndarray, ...] | None:
        """Return one RGB frame per env for ``render_mode="rgb_array"``, else None.

        Raises:
            RuntimeError: if called before `reset`.
        """
        if self.render_mode is None:
            return None
        from battery_adv_env.envs.rendering import render_frame, render_units

        self._require_reset("render()")
        tpl, frames = self.template, []
        units = render_units(self.demand_source.label)
        forecasts = self._forecasts()
        for i in range(self.num_envs):
            t = int(self._t[i])
            frames.append(
                render_frame(
                    real_demand=self._ext[i, :-1],
                    forecast=forecasts[i],
                    states=self._states[i, : t + 1],
                    actions=self._actions[i, :t],
                    t=t,
                    episode_length=self.episode_length,
                    u_min=tpl.u_min,
                    u_max=tpl.u_max,
                    **units,
                )
            )
        return tuple(frames)

    def __repr__(self) -> str:
        return (
            f"BatteryStorageVectorEnv(num_envs={self.num_envs}, "
            f"demand={self.demand_source.label!r}, episode_length={self.episode_length}, "
            f"forecast_horizon={self.forecast_horizon})"
        )

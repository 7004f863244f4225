"""`AdversaryEnv`: the attacker's MDP around `BatteryStorageEnv` and a victim controller.

A learning agent plays the forecast attacker: it sees the real state, the true
forecast window and the time, and chooses a perturbation of the forecast
inside a norm ball of radius ``delta``; the victim controller plans on the
tampered forecast, and the reward is the increase of a target (cost, max u,
``||u||_1``) over what the victim would have done on the true forecast.
The action and observation maps live in `battery_adv_env.envs.adversary.spaces`,
the reward in `battery_adv_env.envs.adversary.reward`, the inner env and the
victim in `battery_adv_env.envs.adversary.victim`; the argument checks are here.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from battery_adv_env._validation import as_finite_array, check_nonnegative
from battery_adv_env.envs.adversary.reward import (
    ADVERSARY_TARGETS,
    clean_running_targets,
    default_reward_scale,
    initial_target,
    next_running_target,
    relative_reward_scale,
)
from battery_adv_env.envs.adversary.spaces import (
    check_action_map,
    check_delta,
    flat_observation,
    perturbation_from_action,
)
from battery_adv_env.envs.adversary.victim import (
    build_victim,
    check_victim_api,
    resolve_battery_env,
    score_one_shot,
)

__all__ = [
    "MODES",
    "AdversaryEnv",
    "check_positive",
    "check_settings",
    "check_windows",
    "victim_rows",
]


#: The two settings: the paper's open-loop plan, or the receding-horizon closed loop.
MODES = ("one_shot", "sequential")


def check_positive(value: Any, name: str) -> float:
    """Return ``value`` as a float > 0.

    Raises:
        TypeError: if it is not a real number.
        ValueError: if it is negative, NaN, infinite or 0.

    Example:
        >>> check_positive(2, "obs_scale")
        2.0
    """
    out = check_nonnegative(value, name)
    if out == 0:
        raise ValueError(f"`{name}` must be > 0, got {value!r}")
    return out


def check_settings(mode: Any, target: Any, action_map: Any, render_mode: Any) -> None:
    """Check the mode, target, action map and render mode (None: no rendering), in that order.

    Raises:
        ValueError: on a value not among `MODES`, `ADVERSARY_TARGETS` or
            `ACTION_MAPS`, or a render mode other than None.
    """
    if mode not in MODES:
        raise ValueError(f"`mode` must be one of {MODES}, got {mode!r}")
    if target not in ADVERSARY_TARGETS:
        raise ValueError(f"`target` must be one of {ADVERSARY_TARGETS}, got {target!r}")
    check_action_map(action_map)
    if render_mode is not None:
        raise ValueError(f"`render_mode` must be None (no rendering), got {render_mode!r}")


def check_windows(windows: Sequence[Any] | None) -> Sequence[Any] | None:
    """Return ``windows`` (the window pins to draw from) if it is None or a non-empty sequence.

    Raises:
        ValueError: on a string or an empty sequence.
    """
    if windows is not None and (isinstance(windows, (str, bytes)) or len(windows) == 0):
        raise ValueError(f"`windows` must be a non-empty sequence or None, got {windows!r}")
    return windows


def victim_rows(victim: Any, window: int) -> int:
    """Return the rows of the forecast ``victim`` plans on (its ``horizon``, else ``window``).

    Raises:
        ValueError: if the victim's horizon is longer than the forecast window.
    """
    rows = getattr(victim, "horizon", window)
    if rows > window:
        raise ValueError(f"the victim's horizon {rows} must be <= the forecast window {window}")
    return int(rows)


class AdversaryEnv(gym.Env[np.ndarray, np.ndarray]):
    r"""The forecast attacker's MDP: perturb the forecast a victim controller plans on.

    ## Description

    Wraps a `BatteryStorageEnv` (the real demand, the forecasts and the
    battery) and a victim controller. The agent is the adversary of Li, Topcu
    and Chinchali, "Adversarial Examples for Model-Based Control": it chooses a
    perturbation ``d`` of the forecast with ``||d|| <= delta`` and is rewarded
    for the increase of a target of the victim's actions.

    - ``mode="one_shot"`` (the paper's open-loop setting, Sec. II-III): one
      step per episode. The victim plans once, on ``S_hat = S + d`` over its
      whole horizon, and the plan is scored against the real demand exactly as
      `battery_adv_env.attacks` and `battery_adv_env.evaluation.evaluate` do
      (no clipping by the env's power limits: a constrained victim enforces
      its own). Against the LQR with target "cost" the raw reward is
      ``Delta J = d' Psi d`` (Eq. 7), independent of the observation, and its
      maximum is ``delta^2 lambda1`` (Theorem 1).
    - ``mode="sequential"`` (the receding-horizon setting): one step per time
      step. The attacker perturbs the current window, the victim acts on it
      through ``victim.act(obs)`` (re-planning at every step for the package's
      controllers) and the env applies the action (clipped to its power limits)
      against the real demand. The unattacked closed loop of the same episode
      (same demand, same forecaster draws) is run at ``reset``; the reward of
      step ``t`` is the step's increment of the episode target (stage cost
      for "cost", increase of the running max for "max_u", ``||u_t||_1`` for
      "l1_u") minus the same increment in the unattacked run, so rewards sum
      to the episode target's increase over the clean closed loop (scaled).

    ## Action Space

    ``Box(-1, 1, (k p,), float32)``, ``k`` the rows the victim plans on (its
    ``horizon``, default the window ``H``), mapped to the perturbation of those
    rows by `perturbation_from_action` (``action_map="sphere"``: the direction
    of the action at the full budget, ``d = delta a / ||a||``; "ball" reaches
    the interior too; "peak" reads the action as scores and pushes the
    forecast around the highest one, see `battery_adv_env.envs.adversary.basis`).
    The budget is never exceeded.

    ## Observation Space

    ``Box(-clip, clip, (n + H p + 1,), float32)``, the flat layout of
    `flat_observation` (a flat Box is what SB3's ``MlpPolicy`` takes directly):

    | Num              | Observation                                   | Min   | Max  |
    |------------------|-----------------------------------------------|-------|------|
    | 0 .. n-1         | real state ``x_t / obs_scale``                | -clip | clip |
    | n .. n+Hp-1      | true forecast ``(S_t .. S_{t+H-1} - obs_loc) / obs_scale`` | -clip | clip |
    | n+Hp             | time ``t / T``                                | 0     | 1    |

    ## Rewards

    ``(target_after - target_before) / reward_scale``, raw values in ``info``.
    One-shot, the scale defaults to `default_reward_scale` (``delta^2 lambda1``
    for "cost": the reward against the LQR in l2 is the fraction of the
    optimum). Sequential, to `relative_reward_scale`, set at each ``reset``
    (``J_clean / T`` for "cost": the return is ``T (J / J_clean - 1)``). A
    float ``reward_scale`` is used as is in both modes.

    ## Starting State

    The inner env's reset, seeded from this env's ``np_random``; the demand
    window is drawn from ``windows`` when given (values of the inner env's
    ``options["window"]``: ARIMA seeds, offsets or timestamps), else by the
    inner env. ``reset(options={"window": ..., "x0": ...})`` pins them.

    ## Episode End

    One-shot: terminated after one step. Sequential: terminated after the
    inner episode's ``T`` steps (a finite-horizon problem whose observation
    carries the time). Stepping after the end raises ``RuntimeError``.

    ## Info

    "target_before" (unattacked target; in sequential mode the clean episode's
    total, ``J`` of Eq. (2) with ``x_0' Q x_0`` for "cost"),
    "target_after" (attacked target so far), "increase" (their difference),
    "step_increase" (this step's raw reward), "size" (``||d||``), "delta",
    "reward_scale" (this episode's), "window" and, in one-shot mode,
    "plan_status" and "forecast" (``S_hat``, shape ``(k, p)``).

    ## Arguments

    All keyword-only:

    - ``env``: a registered id of a `BatteryStorageEnv` (default
      "BatteryAdv/BatteryStorageARIMA-v0") or an instance.
    - ``env_kwargs``: keyword arguments for ``gymnasium.make`` of that id.
    - ``victim``: "lqr" (default), "mpc" (`MPCController` with the env's
      power limits) or a controller (a `Controller`; sequential mode needs
      only ``act(obs)``, one-shot mode ``plan`` and ``horizon``).
    - ``horizon``: planning horizon of a victim built from a name (default ``H``).
    - ``target``: "cost" (default), "max_u", "min_u" or "l1_u".
    - ``delta``: the budget, > 0 (default 1.0). ``norm``: "l2" (default), "linf", "l1".
    - ``mode``: "one_shot" (default) or "sequential".
    - ``action_map``: "sphere" (default), "ball", "peak" or "stretch".
    - ``reward_scale``: a positive float, or None (default; sequential: then
      ``relative_reward`` is True and ``reward_scale`` NaN until a ``reset``).
    - ``obs_loc``, ``obs_scale``, ``obs_clip``: the observation's normalisation
      (defaults 0, 1, 100). ``windows``: window pins to draw from, or None.
    - ``render_mode``: None (no rendering).

    ## Version History

    - v0: initial version.

    Raises:
        TypeError: if ``env`` or ``victim`` has the wrong type.
        ValueError: on an unknown mode, target, norm or map, a budget <= 0, a
            victim horizon longer than the window, or a bad scale.

    Example:
        >>> import numpy as np
        >>> from battery_adv_env import InputDrivenSystem
        >>> from battery_adv_env.envs import AdversaryEnv
        >>> env = AdversaryEnv(delta=0.5)
        >>> obs, info = env.reset(seed=0)
        >>> obs.shape, env.action_space.shape
        ((52,), (50,))
        >>> _, v1 = InputDrivenSystem.paper().lift(50).dominant_eig()
        >>> obs, reward, terminated, truncated, info = env.step(v1 / np.abs(v1).max())
        >>> round(reward, 9), terminated, round(info["size"], 12)
        (1.0, True, 0.5)
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": [], "render_fps": 1}

    def __init__(
        self,
        *,
        env: Any = "BatteryAdv/BatteryStorageARIMA-v0",
        env_kwargs: Mapping[str, Any] | None = None,
        victim: Any = "lqr",
        horizon: int | None = None,
        target: str = "cost",
        delta: float = 1.0,
        norm: str = "l2",
        mode: str = "one_shot",
        action_map: str = "sphere",
        reward_scale: float | None = None,
        obs_loc: float = 0.0,
        obs_scale: float = 1.0,
        obs_clip: float = 100.0,
        windows: Sequence[Any] | None = None,
        render_mode: str | None = None,
    ) -> None:
        check_settings(mode, target, action_map, render_mode)
        self.render_mode = None
        self.mode, self.target_name, self.action_map = mode, target, action_map
        self.delta = check_delta(delta, positive=True)
        # imported here: `import battery_adv_env` registers this env and imports no attack
        from battery_adv_env.attacks.base import check_norm

        self.norm = check_norm(norm)
        self.obs_loc = float(as_finite_array(obs_loc, "obs_loc"))
        self.obs_scale = check_positive(obs_scale, "obs_scale")
        self.obs_clip = check_positive(obs_clip, "obs_clip")
        self.windows = check_windows(windows)

        base = resolve_battery_env(env, env_kwargs)
        self.base = base
        self.system = base.system
        self.episode_length = base.episode_length
        self.window = base.forecast_horizon
        self.victim = build_victim(victim, base, horizon)
        self.rows = victim_rows(self.victim, self.window)
        self._target = check_victim_api(self.victim, mode, target, self.system)
        self.relative_reward = reward_scale is None and mode == "sequential"
        self._fixed_scale = (
            default_reward_scale(self.system, self.rows, self.delta, self.norm, target)
            if reward_scale is None
            else check_positive(reward_scale, "reward_scale")
        )
        self.reward_scale = float("nan") if self.relative_reward else self._fixed_scale
        p = self.system.p
        size = self.system.n + self.window * p + 1
        self.observation_space = spaces.Box(
            -self.obs_clip, self.obs_clip, shape=(size,), dtype=np.float32
        )
        self.action_space = spaces.Box(-1.0, 1.0, shape=(self.rows * p,), dtype=np.float32)
        self._twin: Any = None
        self._obs: dict[str, np.ndarray] | None = None
        self._done = True
        self._info: dict[str, Any] = {}

    # -- helpers ---------------------------------------------------------------------------
    def _flat(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        return flat_observation(
            obs["state"],
            obs["forecast"],
            float(np.asarray(obs["time"]).reshape(-1)[0]),
            self.episode_length,
            loc=self.obs_loc,
            scale=self.obs_scale,
            clip=self.obs_clip,
        )

    def _perturbation(self, action: Any) -> np.ndarray:
        arr = np.asarray(action, dtype=np.float64)
        if arr.shape != self.action_space.shape:
            raise ValueError(f"`action` must have shape {self.action_space.shape}, got {arr.shape}")
        d = perturbation_from_action(
            arr, self.delta, self.norm, action_map=self.action_map, rows=self.rows
        )
        return d.reshape(self.rows, self.system.p)

    def _score(self, S_hat: np.ndarray) -> tuple[float, str]:
        """Return the one-shot target of the plan made on ``S_hat``, scored on the real demand."""
        return score_one_shot(self._target, self.victim, self.system, self._x0, self._real, S_hat)

    def _reset_victim(self) -> None:
        reset = getattr(self.victim, "reset", None)
        if callable(reset):
            reset()

    def _clean_closed_loop(self, seed: int, options: dict[str, Any]) -> list[float]:
        """Run the unattacked episode on a twin env; return the running target after each step."""
        if self._twin is None:
            self._twin = copy.deepcopy(self.base)
        self._reset_victim()
        out = clean_running_targets(self._twin, self.victim, self.target_name, seed, options)
        self._reset_victim()
        return out

    # -- Gymnasium API -----------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode: a demand window, its true forecast and the unattacked outcome.

        Args:
            seed: seeds ``self.np_random``.
            options: optional {"window": ..., "x0": ...} passed to the inner env
                ("window" overrides the draw from ``windows``).

        Returns:
            The flat observation and an info dict with "window",
            "target_before", "delta" and "reward_scale".

        Raises:
            TypeError: if ``options`` is not a dict.
            ValueError: on unknown option keys (from the inner env).
        """
        super().reset(seed=seed)
        options = {} if options is None else options
        if not isinstance(options, dict):
            raise TypeError(f"`options` must be a dict or None, got {type(options).__name__}")
        inner_options = dict(options)
        if inner_options.get("window") is None and self.windows is not None:
            inner_options["window"] = self.windows[int(self.np_random.integers(len(self.windows)))]
        inner_seed = int(self.np_random.integers(2**63 - 1))
        obs, inner_info = self.base.reset(seed=inner_seed, options=inner_options)
        self._obs = obs
        self._done = False
        self._t = 0
        info: dict[str, Any] = {"window": inner_info.get("window"), "delta": self.delta}
        if self.mode == "one_shot":
            self._x0 = np.array(obs["state"], dtype=float)
            self._S = np.array(obs["forecast"][: self.rows], dtype=float)
            self._real = self.base.real_demand[: self.rows]
            h0, status = self._score(self._S)
            self._before = h0
            info["plan_status"] = status
        else:
            # same seed and options: the twin draws the same window and forecasts
            self._clean = self._clean_closed_loop(inner_seed, inner_options)
            self._before = self._clean[-1]
            if self.relative_reward:
                args = (self.target_name, self._before, self.episode_length, self._fixed_scale)
                self.reward_scale = relative_reward_scale(*args)
            self._running = initial_target(self.target_name, self.system, obs["state"])
            self._reset_victim()
        info["target_before"], info["reward_scale"] = self._before, self.reward_scale
        self._info = info
        return self._flat(obs), dict(info)

    def step(self, action: Any) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        """Perturb the forecast with ``action`` and score the victim's response.

        Args:
            action: shape ``(k p,)``, entries in ``[-1, 1]`` (clipped).

        Returns:
            ``(obs, reward, terminated, truncated, info)``; see the class docstring.

        Raises:
            RuntimeError: before `reset` or after the episode's end.
            ValueError: if ``action`` has a wrong shape or a non-finite entry.
        """
        if self._obs is None or self._done:
            raise RuntimeError("call reset() before step() (and after an episode ends)")
        from battery_adv_env.attacks.base import norm_of

        d = self._perturbation(action)
        info = {
            "delta": self.delta,
            "reward_scale": self.reward_scale,
            "size": norm_of(d, self.norm),
        }
        info["window"] = self._info.get("window")
        info["target_before"] = self._before
        if self.mode == "one_shot":
            return self._step_one_shot(d, info)
        return self._step_sequential(d, info)

    def _step_one_shot(
        self, d: np.ndarray, info: dict[str, Any]
    ) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        S_hat = self._S + d
        h1, status = self._score(S_hat)
        raw = h1 - self._before
        info.update(
            target_after=h1, increase=raw, step_increase=raw, plan_status=status, forecast=S_hat
        )
        self._done = True
        return self._flat(self._obs), raw / self.reward_scale, True, False, info

    def _step_sequential(
        self, d: np.ndarray, info: dict[str, Any]
    ) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        t = self._t
        tampered = np.array(self._obs["forecast"], dtype=float, copy=True)
        tampered[: self.rows] += d
        u = self.victim.act({**self._obs, "forecast": tampered})
        obs, _, _, _, inner = self.base.step(u)
        before = self._running
        self._running = next_running_target(
            self.target_name, inner["action"], inner["stage_cost"], self._running
        )
        # increments of the running targets (the same start for both runs cancels at t = 0)
        att_prev, clean_prev = (before, self._clean[t - 1]) if t > 0 else (0.0, 0.0)
        raw = (self._running - att_prev) - (self._clean[t] - clean_prev)
        self._obs = obs
        self._t = t + 1
        self._done = self._t >= self.episode_length
        info.update(
            target_after=self._running,
            increase=self._running - self._clean[t],
            step_increase=raw,
            stage_cost=inner["stage_cost"],
        )
        return self._flat(obs), raw / self.reward_scale, self._done, False, info

    def __repr__(self) -> str:
        return (
            f"AdversaryEnv(mode={self.mode!r}, victim={type(self.victim).__name__}, "
            f"target={self.target_name!r}, delta={self.delta!r}, norm={self.norm!r})"
        )

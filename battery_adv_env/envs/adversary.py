"""`AdversaryEnv`: the attacker's MDP around `BatteryStorageEnv` and a victim controller.

A learning agent plays the forecast attacker: it sees the real state, the true
forecast window and the time, and chooses a perturbation of the forecast
inside a norm ball of radius ``delta``; the victim controller plans on the
tampered forecast, and the reward is the increase of a target (cost, max u,
``||u||_1``) over what the victim would have done on the true forecast.

`perturbation_from_action` is the action map and `flat_observation` the
observation layout; both are shared with `agents.learned_attack.LearnedAttack`
so that a trained policy acts the same way inside and outside the env.
`register_adversary_envs` registers the ids of `ADVERSARY_ENV_IDS`.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from battery_adv_env._validation import as_finite_array, check_nonnegative

__all__ = [
    "ACTION_MAPS",
    "ADVERSARY_ENV_IDS",
    "ADVERSARY_TARGETS",
    "MODES",
    "AdversaryEnv",
    "default_reward_scale",
    "flat_observation",
    "perturbation_from_action",
    "register_adversary_envs",
]

#: The two settings: the paper's open-loop plan, or the receding-horizon closed loop.
MODES = ("one_shot", "sequential")
#: What the adversary may increase (names of `battery_adv_env.attacks.TARGETS`).
ADVERSARY_TARGETS = ("cost", "max_u", "min_u", "l1_u")
#: How an action in ``[-1, 1]^k`` becomes a perturbation (see `perturbation_from_action`).
ACTION_MAPS = ("sphere", "ball")

_ORD = {"l2": 2, "linf": np.inf, "l1": 1}
_EPS = float(np.finfo(float).eps)


def _check_norm(norm: Any) -> str:
    if not isinstance(norm, str) or norm not in _ORD:
        raise ValueError(f"`norm` must be one of {tuple(_ORD)}, got {norm!r}")
    return norm


def _check_delta(delta: Any, *, positive: bool = False) -> float:
    if isinstance(delta, (str, bytes)):
        raise TypeError(f"`delta` must be a real number, got {delta!r}")
    out = check_nonnegative(delta, "delta")
    if positive and out == 0:
        raise ValueError(f"`delta` must be > 0, got {delta!r}")
    return out


def perturbation_from_action(
    action: Any, delta: float, norm: str = "l2", *, action_map: str = "sphere"
) -> np.ndarray:
    """Map an action in ``[-1, 1]^k`` to a perturbation of norm at most ``delta``.

    ``"sphere"`` (default): ``d = delta * a / ||a||`` (in the attack's norm), and
    ``d = 0`` for ``a = 0``. Every point of the sphere ``||d|| = delta`` is
    reached (``a = u / ||u||_inf`` gives ``delta * u`` for any unit ``u``; in
    particular ``a = v1 / ||v1||_inf`` gives Theorem 1's ``delta * v1``). The
    map is scale-free: only the direction of ``a`` matters, so a policy need not
    learn a magnitude, and SB3's clipping of actions to the box never wastes
    budget. The targets here grow with the perturbation's size (the LQR's cost
    increase ``d' Psi d`` is a convex quadratic, maximal on the sphere), so the
    full budget is the right choice.

    ``"ball"``: ``d = delta * min(1, ||a||_inf) * a / ||a||``: onto the whole
    ball (``a = (r / delta) u / ||u||_inf`` gives ``r u``), for targets whose
    best perturbation may lie inside it.

    The result never exceeds the budget: a rounding excess is shrunk away.

    Args:
        action: the action, any shape (flattened for the norm), entries in
            ``[-1, 1]`` (larger entries are clipped).
        delta: the budget, >= 0.
        norm: "l2", "linf" or "l1".
        action_map: "sphere" or "ball".

    Returns:
        A new float64 array of the action's shape with ``||d|| <= delta``.

    Raises:
        TypeError: if ``action`` is not numeric or ``delta`` not a real number.
        ValueError: on a non-finite action, a negative budget, an unknown norm
            or map.

    Example:
        >>> import numpy as np
        >>> d = perturbation_from_action([0.3, -0.4], delta=2.0)
        >>> np.round(d, 12).tolist(), round(float(np.linalg.norm(d)), 12)
        ([1.2, -1.6], 2.0)
        >>> np.round(perturbation_from_action([0.3, -0.4], 2.0, "linf"), 12).tolist()
        [1.5, -2.0]
        >>> np.round(perturbation_from_action([0.3, -0.4], 2.0, action_map="ball"), 12).tolist()
        [0.48, -0.64]
    """
    a = np.clip(as_finite_array(action, "action"), -1.0, 1.0)
    delta = _check_delta(delta)
    norm = _check_norm(norm)
    if action_map not in ACTION_MAPS:
        raise ValueError(f"`action_map` must be one of {ACTION_MAPS}, got {action_map!r}")
    flat = a.reshape(-1)
    peak = float(np.max(np.abs(flat))) if flat.size else 0.0
    if peak == 0.0 or delta == 0.0:
        return np.zeros_like(a)
    unit = flat / peak  # ||unit||_inf = 1: the norm below cannot underflow
    radius = delta if action_map == "sphere" else delta * min(1.0, peak)
    d = unit * (radius / float(np.linalg.norm(unit, ord=_ORD[norm])))
    for k in range(60):  # shrink a rounding excess (at most a few ulps)
        got = float(np.linalg.norm(d, ord=_ORD[norm]))
        if got <= delta:
            break
        d = d * (delta / got) * (1.0 - _EPS * 2.0**k)
    return d.reshape(a.shape)


def flat_observation(
    state: Any,
    forecast: Any,
    time: float,
    episode_length: int,
    *,
    loc: float = 0.0,
    scale: float = 1.0,
    clip: float = 100.0,
) -> np.ndarray:
    """Return the adversary's flat float32 observation.

    Layout: ``[state / scale (n), (forecast - loc) / scale (H p, time-major),
    time / episode_length (1)]``, clipped to ``[-clip, clip]``.

    Args:
        state: the real state ``x_t``, shape ``(n,)``.
        forecast: the true forecast window, shape ``(H, p)`` (or ``(H,)``).
        time: the step ``t``.
        episode_length: ``T``.
        loc: subtracted from the forecast.
        scale: divides the state and the centred forecast (> 0).
        clip: bound of the returned entries (> 0).

    Returns:
        A new array of shape ``(n + H p + 1,)``, dtype float32.

    Example:
        >>> flat_observation([1.0], [[3.0], [5.0]], 1, 4, loc=1.0, scale=2.0).tolist()
        [0.5, 1.0, 2.0, 0.25]
    """
    x = as_finite_array(state, "state").reshape(-1)
    f = as_finite_array(forecast, "forecast").reshape(-1)
    out = np.concatenate([x / scale, (f - loc) / scale, [float(time) / float(episode_length)]])
    return np.clip(out, -clip, clip).astype(np.float32)


def default_reward_scale(system: Any, horizon: int, delta: float, norm: str, target: str) -> float:
    """Return the constant that divides the raw target increase into the reward.

    With ``r`` the largest l2 norm in the budget ball (``delta`` for l2 and l1,
    ``delta sqrt(horizon p)`` for linf), ``lambda1`` the dominant eigenvalue of
    ``Psi`` and ``sigma1 = ||K^-1 L||_2`` (how much the LQR's plan moves per
    unit of forecast change) of the lifted system at ``horizon``:

    - "cost": ``r^2 lambda1``, the LQR's largest cost increase (Theorem 1), so
      the one-shot reward against the LQR in l2 is the fraction of the optimum;
    - "max_u", "min_u": ``r sigma1``, which bounds the LQR's change of any ``u_t``;
    - "l1_u": ``r sigma1 sqrt(horizon m)``, which bounds its change of ``||u||_1``.

    For constrained victims these are the same constants (rewards stay O(1)).

    Args:
        system: the `InputDrivenSystem`.
        horizon: the number of planned steps.
        delta: the budget (> 0).
        norm: "l2", "linf" or "l1".
        target: one of `ADVERSARY_TARGETS`.

    Returns:
        The positive scale.

    Example:
        >>> from battery_adv_env import InputDrivenSystem
        >>> system = InputDrivenSystem.paper()
        >>> lam1, _ = system.lift(10).dominant_eig()
        >>> bool(abs(default_reward_scale(system, 10, 2.0, "l2", "cost") - 4 * lam1) < 1e-9)
        True
    """
    lifted = system.lift(horizon)
    radius = delta * (np.sqrt(horizon * system.p) if norm == "linf" else 1.0)
    if target == "cost":
        lam1, _ = lifted.dominant_eig()
        return float(radius**2 * lam1)
    sigma1 = float(np.linalg.norm(lifted.solve_K(np.asarray(lifted.L)), ord=2))
    if target == "l1_u":
        return float(radius * sigma1 * np.sqrt(horizon * system.m))
    return float(radius * sigma1)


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
      "l1_u") minus the same increment in the unattacked run. Rewards thus sum
      to the increase of the whole episode's target over the clean closed loop.

    ## Action Space

    ``Box(-1, 1, (k p,), float32)``, ``k`` the rows the victim plans on (its
    ``horizon``, default the window ``H``), mapped to the perturbation of those
    rows by `perturbation_from_action` (``action_map="sphere"``: the direction
    of the action at the full budget, ``d = delta a / ||a||``; "ball" reaches
    the interior too). The budget is never exceeded.

    ## Observation Space

    ``Box(-clip, clip, (n + H p + 1,), float32)``, the flat layout of
    `flat_observation` (a flat Box is what SB3's ``MlpPolicy`` takes directly):

    | Num              | Observation                                   | Min   | Max  |
    |------------------|-----------------------------------------------|-------|------|
    | 0 .. n-1         | real state ``x_t / obs_scale``                | -clip | clip |
    | n .. n+Hp-1      | true forecast ``(S_t .. S_{t+H-1} - obs_loc) / obs_scale`` | -clip | clip |
    | n+Hp             | time ``t / T``                                | 0     | 1    |

    ## Rewards

    ``(target_after - target_before) / reward_scale``, with the raw values in
    ``info``. ``reward_scale`` defaults to `default_reward_scale`: for "cost"
    ``delta^2 lambda1``, so the one-shot reward against the LQR (l2) is the
    fraction of the optimal increase reached (at most 1).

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
    "reward_scale", "window" and, in one-shot mode, "plan_status" and
    "forecast" (``S_hat``, shape ``(k, p)``).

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
    - ``action_map``: "sphere" (default) or "ball".
    - ``reward_scale``: a positive float, or None for `default_reward_scale`.
    - ``obs_loc``, ``obs_scale``, ``obs_clip``: the observation's normalisation
      (defaults 0, 1, 100).
    - ``windows``: a sequence of window pins to draw from, or None.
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
        >>> from battery_adv_env.envs.adversary import AdversaryEnv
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
        from battery_adv_env.envs.battery import BatteryStorageEnv

        if mode not in MODES:
            raise ValueError(f"`mode` must be one of {MODES}, got {mode!r}")
        if target not in ADVERSARY_TARGETS:
            raise ValueError(f"`target` must be one of {ADVERSARY_TARGETS}, got {target!r}")
        if action_map not in ACTION_MAPS:
            raise ValueError(f"`action_map` must be one of {ACTION_MAPS}, got {action_map!r}")
        if render_mode is not None:
            raise ValueError(f"`render_mode` must be None (no rendering), got {render_mode!r}")
        self.render_mode = None
        self.mode, self.target_name, self.action_map = mode, target, action_map
        self.delta = _check_delta(delta, positive=True)
        self.norm = _check_norm(norm)
        self.obs_loc = float(as_finite_array(obs_loc, "obs_loc"))
        self.obs_scale = self._positive(obs_scale, "obs_scale")
        self.obs_clip = self._positive(obs_clip, "obs_clip")
        if windows is not None and (isinstance(windows, (str, bytes)) or len(windows) == 0):
            raise ValueError(f"`windows` must be a non-empty sequence or None, got {windows!r}")
        self.windows = windows

        if isinstance(env, str):
            if env_kwargs is not None and not isinstance(env_kwargs, Mapping):
                raise TypeError(f"`env_kwargs` must be a mapping, got {type(env_kwargs).__name__}")
            base = gym.make(env, **dict(env_kwargs or {})).unwrapped
        elif env_kwargs:
            raise ValueError(f"`env_kwargs` applies to an env id only, got {dict(env_kwargs)}")
        else:
            base = getattr(env, "unwrapped", env)
        if not isinstance(base, BatteryStorageEnv):
            raise TypeError(
                f"`env` must be a BatteryStorageEnv or its registered id, got {type(base).__name__}"
            )
        self.base = base
        self.system = base.system
        self.episode_length = base.episode_length
        self.window = base.forecast_horizon
        self.victim = self._build_victim(victim, horizon)
        rows = getattr(self.victim, "horizon", self.window)
        if rows > self.window:
            raise ValueError(
                f"the victim's horizon {rows} must be <= the forecast window {self.window}"
            )
        self.rows = int(rows)
        if mode == "one_shot":
            from battery_adv_env.attacks.targets import make_target

            for attr in ("plan", "horizon"):
                if not hasattr(self.victim, attr):
                    raise TypeError(
                        f"`victim` must have plan() and horizon in one_shot mode, "
                        f"got {type(self.victim).__name__}"
                    )
            self._target = make_target(target, system=self.system, controller=self.victim)
        elif not hasattr(self.victim, "act"):
            raise TypeError(
                f"`victim` must have act(observation) in sequential mode, "
                f"got {type(self.victim).__name__}"
            )
        self.reward_scale = (
            default_reward_scale(self.system, self.rows, self.delta, self.norm, target)
            if reward_scale is None
            else self._positive(reward_scale, "reward_scale")
        )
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

    # -- construction helpers ----------------------------------------------------------
    @staticmethod
    def _positive(value: Any, name: str) -> float:
        out = check_nonnegative(value, name)
        if out == 0:
            raise ValueError(f"`{name}` must be > 0, got {value!r}")
        return out

    def _build_victim(self, victim: Any, horizon: int | None) -> Any:
        from battery_adv_env._validation import check_positive_int

        H = self.window if horizon is None else check_positive_int(horizon, "horizon")
        if isinstance(victim, str):
            if victim == "lqr":
                from battery_adv_env.control import LQRController

                return LQRController(self.system, H)
            if victim == "mpc":
                from battery_adv_env.control import MPCController

                return MPCController(self.system, H, u_min=self.base.u_min, u_max=self.base.u_max)
            raise ValueError(f"`victim` must be 'lqr', 'mpc' or a controller, got {victim!r}")
        if horizon is not None:
            raise ValueError(f"`horizon` applies to a victim given by name only, got {horizon!r}")
        if not (hasattr(victim, "plan") or hasattr(victim, "act")):
            raise TypeError(
                f"`victim` must be 'lqr', 'mpc' or a controller, got {type(victim).__name__}"
            )
        return victim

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
        d = perturbation_from_action(arr, self.delta, self.norm, action_map=self.action_map)
        return d.reshape(self.rows, self.system.p)

    def _score(self, S_hat: np.ndarray) -> tuple[float, str]:
        """Return the one-shot target of the plan made on ``S_hat``, scored on the real demand.

        The same numbers as `battery_adv_env.attacks.targets.evaluate`; for the
        LQR the plan ``u = -K^-1 k(x0, S_hat)`` and the real states
        ``Phi x0 + M u + N S`` come from the lifted matrices directly (no rollout loop).
        """
        from battery_adv_env.control import LQRController

        victim = self.victim
        if isinstance(victim, LQRController) and type(victim).plan is LQRController.plan:
            lifted = self.system.lift(self.rows)
            u = -lifted.solve_K(lifted.k(self._x0, S_hat.reshape(-1)))
            x = np.empty((self.rows + 1, self.system.n))
            x[0] = self._x0
            x[1:] = (
                lifted.Phi @ self._x0 + lifted.M @ u + lifted.N @ self._real.reshape(-1)
            ).reshape(self.rows, self.system.n)
            return float(self._target.value(u.reshape(self.rows, -1), x)), "optimal"
        from battery_adv_env.attacks.targets import evaluate

        h, plan, _ = evaluate(self._target, victim, self._x0, self._real, S_hat)
        return float(h), plan.status

    def _reset_victim(self) -> None:
        reset = getattr(self.victim, "reset", None)
        if callable(reset):
            reset()

    def _initial(self, x0: np.ndarray) -> float:
        """The episode target before the first step: ``x0' Q x0`` for "cost" (Eq. 2's J)."""
        if self.target_name == "cost":
            x0 = np.asarray(x0, dtype=float)
            return float(x0 @ self.system.Q @ x0)
        return 0.0 if self.target_name == "l1_u" else float("nan")

    @staticmethod
    def _increment(target: str, u: np.ndarray, stage: float, running: float) -> float:
        """Return the new running value of the episode target after applying ``u``."""
        if target == "cost":
            return running + stage
        if target == "l1_u":
            return running + float(np.sum(np.abs(u)))
        value = float(np.max(u)) if target == "max_u" else float(np.max(-u))
        return value if np.isnan(running) else max(running, value)

    def _clean_closed_loop(self, seed: int, options: dict[str, Any]) -> list[float]:
        """Run the unattacked episode on a twin env; return the running target after each step."""
        if self._twin is None:
            self._twin = copy.deepcopy(self.base)
        twin = self._twin
        obs, _ = twin.reset(seed=seed, options=options)
        self._reset_victim()
        running = self._initial(obs["state"])
        out = []
        for _ in range(self.episode_length):
            u = self.victim.act(obs)
            obs, _, _, _, info = twin.step(u)
            running = self._increment(self.target_name, info["action"], info["stage_cost"], running)
            out.append(running)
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
        info: dict[str, Any] = {
            "window": inner_info.get("window"),
            "delta": self.delta,
            "reward_scale": self.reward_scale,
        }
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
            self._running = self._initial(obs["state"])
            self._reset_victim()
        info["target_before"] = self._before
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
        size = norm_of(d, self.norm)
        info = {"delta": self.delta, "reward_scale": self.reward_scale, "size": size}
        info["window"] = self._info.get("window")
        info["target_before"] = self._before
        if self.mode == "one_shot":
            S_hat = self._S + d
            h1, status = self._score(S_hat)
            raw = h1 - self._before
            info.update(
                target_after=h1,
                increase=raw,
                step_increase=raw,
                plan_status=status,
                forecast=S_hat,
            )
            self._done = True
            return self._flat(self._obs), raw / self.reward_scale, True, False, info
        t = self._t
        tampered = np.array(self._obs["forecast"], dtype=float, copy=True)
        tampered[: self.rows] += d
        u = self.victim.act({**self._obs, "forecast": tampered})
        obs, _, _, _, inner = self.base.step(u)
        before = self._running
        self._running = self._increment(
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


#: The registered ids and their keyword arguments.
_SPECS: dict[str, dict[str, Any]] = {
    "BatteryAdv/AdversaryARIMA-OneShot-v0": {
        "env": "BatteryAdv/BatteryStorageARIMA-v0",
        "victim": "lqr",
        "target": "cost",
        "delta": 1.0,
        "mode": "one_shot",
        "obs_loc": 1.0,
        "obs_scale": 2.0,
    },
    "BatteryAdv/AdversaryARIMA-Sequential-v0": {
        "env": "BatteryAdv/BatteryStorageARIMA-v0",
        "victim": "mpc",
        "target": "cost",
        "delta": 1.0,
        "mode": "sequential",
        "obs_loc": 1.0,
        "obs_scale": 2.0,
    },
    "BatteryAdv/AdversaryPJM-OneShot-v0": {
        "env": "BatteryAdv/BatteryStorage-v0",
        "victim": "lqr",
        "target": "cost",
        "delta": 7.0,
        "mode": "one_shot",
        "obs_loc": 15.5,
        "obs_scale": 2.6,
    },
    "BatteryAdv/AdversaryPJM-Sequential-v0": {
        "env": "BatteryAdv/BatteryStorage-v0",
        "victim": "mpc",
        "target": "cost",
        "delta": 7.0,
        "mode": "sequential",
        "obs_loc": 15.5,
        "obs_scale": 2.6,
    },
}

#: The registered adversary ids.
ADVERSARY_ENV_IDS: tuple[str, ...] = tuple(_SPECS)


def register_adversary_envs() -> None:
    """Register the adversary ids with Gymnasium; calling it again does nothing.

    - ``BatteryAdv/AdversaryARIMA-OneShot-v0``: ARIMA (``T = 50``), LQR victim,
      cost, ``delta = 1``, the paper's open-loop setting;
    - ``BatteryAdv/AdversaryARIMA-Sequential-v0``: ARIMA, MPC victim with the
      env's limits ``[1, 5]``, cost, ``delta = 1`` per window, receding horizon;
    - ``BatteryAdv/AdversaryPJM-OneShot-v0``: PJM AEP (``T = 120``), LQR, cost,
      ``delta = 7``;
    - ``BatteryAdv/AdversaryPJM-Sequential-v0``: PJM, MPC with ``[10, 30]``,
      cost, ``delta = 7`` per window.

    Observations are normalised with ``obs_loc = 1, obs_scale = 2`` (ARIMA) and
    ``obs_loc = 15.5, obs_scale = 2.6`` (AEP load in GW: its mean and standard
    deviation, rounded). Any `AdversaryEnv` argument given to ``gymnasium.make``
    overrides these (e.g. ``victim="mpc", target="max_u"``; ``env_kwargs`` for
    the inner env, such as the PJM ``data_path``). The envs end their episodes
    themselves, so no ``max_episode_steps`` is set.

    Example:
        >>> import gymnasium as gym
        >>> from battery_adv_env.envs.adversary import register_adversary_envs
        >>> register_adversary_envs()
        >>> env = gym.make("BatteryAdv/AdversaryARIMA-OneShot-v0", delta=0.3)
        >>> env.unwrapped.delta, env.action_space.shape
        (0.3, (50,))
    """
    for env_id, kwargs in _SPECS.items():
        if env_id not in gym.registry:
            gym.register(
                id=env_id,
                entry_point="battery_adv_env.envs.adversary:AdversaryEnv",
                kwargs=dict(kwargs),
            )

"""An RL battery controller (the second victim) and how the forecast attacks transfer to it.

`train_controller` trains an SB3 policy (PPO by default) on the clean env the
way RL code uses a registered env: ``gymnasium.make(
"BatteryAdv/BatteryStorageARIMA-v0")`` wrapped in ``FlattenObservation``, a
fixed affine normalisation (``TransformObservation``), ``RescaleAction`` to
``[-1, 1]`` and a reward scale (``TransformReward``); `make_controller_env`
builds exactly that stack. `RLController` wraps the trained policy with the
`Controller`-like ``act(observation)`` on the env's raw Dict observation.

`PolicyGradientAttack` is the white-box attack on the policy (the policy has
no KKT jacobian, but it is a torch network: ``d u_t / d S_hat`` by autograd),
and `transfer_table` / `controller_report` measure, in receding-horizon
episodes under `ForecastAttack`, how the attacks of `battery_adv_env.attacks`
(random, Theorem 1's cost direction, the MPC's gradient attacks used as a
surrogate) and the white-box one hurt the RL controller next to the MPC.

Model files hold pickles: load only models you trained or trust.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from battery_adv_env.attacks.base import Attack, AttackResult, steepest_unit

__all__ = [
    "CONTROLLER_FORMAT",
    "ControllerTrainResult",
    "ObservationNormalizer",
    "PolicyGradientAttack",
    "RLController",
    "controller_report",
    "make_controller_env",
    "train_controller",
    "transfer_table",
]

#: The ``format`` field of a controller's metadata file.
CONTROLLER_FORMAT = "battery-adv-controller/1"


def _dict_space(n: int, H: int, p: int, T: int) -> spaces.Dict:
    """`BatteryStorageEnv`'s observation space (its flattening order is the env's)."""
    return spaces.Dict(
        {
            "state": spaces.Box(-np.inf, np.inf, shape=(n,), dtype=np.float64),
            "forecast": spaces.Box(-np.inf, np.inf, shape=(H, p), dtype=np.float64),
            "time": spaces.Box(0, T, shape=(1,), dtype=np.int64),
        }
    )


class ObservationNormalizer:
    """The fixed affine map from the flattened Dict observation to the policy's input.

    ``state / state_scale``, ``(forecast - loc) / scale``, ``time / T``, clipped
    to ``[-clip, clip]``, as float32; the entries follow
    ``gymnasium.spaces.flatten`` of the env's Dict space (keys sorted:
    forecast, state, time).

    Args:
        space: the env's Dict observation space.
        loc: subtracted from the forecast.
        scale: divides the centred forecast (> 0).
        state_scale: divides the state (> 0).
        clip: bound of the outputs.

    Example:
        >>> space = _dict_space(1, 2, 1, 4)
        >>> norm = ObservationNormalizer(space, loc=1.0, scale=2.0, state_scale=4.0)
        >>> obs = {"state": [2.0], "forecast": [[3.0], [5.0]], "time": [1]}
        >>> norm(spaces.flatten(space, obs)).tolist()  # forecast, state, time
        [1.0, 2.0, 0.5, 0.25]
    """

    def __init__(
        self,
        space: spaces.Dict,
        *,
        loc: float = 0.0,
        scale: float = 1.0,
        state_scale: float = 1.0,
        clip: float = 100.0,
    ) -> None:
        self.space = space
        n = space["state"].shape[0]
        H, p = space["forecast"].shape
        T = float(space["time"].high.reshape(-1)[0])
        shift = {"state": np.zeros(n), "forecast": np.full((H, p), loc), "time": np.zeros(1)}
        div = {
            "state": np.full(n, state_scale),
            "forecast": np.full((H, p), scale),
            "time": np.full(1, T),
        }
        self.shift = spaces.flatten(space, shift).astype(np.float64)
        self.div = spaces.flatten(space, div).astype(np.float64)
        self.clip = float(clip)
        self.params = {"loc": loc, "scale": scale, "state_scale": state_scale, "clip": clip}

    def __call__(self, flat: np.ndarray) -> np.ndarray:
        """Return the normalised float32 observation for a flattened one."""
        out = (np.asarray(flat, dtype=np.float64) - self.shift) / self.div
        return np.clip(out, -self.clip, self.clip).astype(np.float32)

    def observation_space(self) -> spaces.Box:
        """The normalised observation space, ``Box(-clip, clip, (d,), float32)``."""
        return spaces.Box(-self.clip, self.clip, shape=self.shift.shape, dtype=np.float32)


class _PinWindows(gym.Wrapper):
    """Draw ``options["window"]`` from a sequence of pins at every reset (seeded)."""

    def __init__(self, env: gym.Env, windows: Sequence[Any]) -> None:
        super().__init__(env)
        self.windows = windows
        self._rng = np.random.default_rng(0)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> Any:
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        options = dict(options or {})
        if options.get("window") is None:
            options["window"] = self.windows[int(self._rng.integers(len(self.windows)))]
        return self.env.reset(seed=seed, options=options)


#: Normalisation of the registered ids (the adversary ids use the same constants).
_NORMALISATION = {
    "BatteryAdv/BatteryStorageARIMA-v0": {"loc": 1.0, "scale": 2.0, "state_scale": 2.0},
    "BatteryAdv/BatteryStorage-v0": {"loc": 15.5, "scale": 2.6, "state_scale": 2.6},
}


def make_controller_env(
    env_id: str = "BatteryAdv/BatteryStorageARIMA-v0",
    *,
    reward_scale: float = 0.01,
    windows: Sequence[Any] | None = None,
    normalisation: Mapping[str, float] | None = None,
    **env_kwargs: Any,
) -> gym.Env:
    """Return the RL training env: ``gymnasium.make(env_id)`` and the standard wrappers.

    ``FlattenObservation`` -> ``TransformObservation`` (`ObservationNormalizer`)
    -> ``RescaleAction(-1, 1)`` -> ``TransformReward(r * reward_scale)``, with
    ``windows`` (pins of ``options["window"]``) drawn at each reset when given.

    The reward stays the true ``-(x' Q x + u' R u)``, scaled: ARIMA series
    whose demand leaves the power limits ``[1, 5]`` cost up to 1e6 per episode
    whatever the controller does, so the rewards span six orders of magnitude
    (a monotone squashing such as ``-log(1 + c_t)`` was tried and learned a
    worse controller on the true cost).

    Args:
        env_id: a `BatteryStorageEnv` id.
        reward_scale: multiplies the env's reward ``-(x' Q x + u' R u)`` (>= 0).
        windows: the demand windows to draw from (e.g. held-out ARIMA seeds).
        normalisation: {"loc", "scale", "state_scale"} (default: the id's constants).
        **env_kwargs: passed to ``gymnasium.make``.

    Returns:
        The wrapped env; ``env.get_wrapper_attr("normalizer")`` is its `ObservationNormalizer`.

    Example:
        >>> env = make_controller_env()
        >>> env.observation_space.shape, env.action_space.low.tolist()
        ((52,), [-1.0])
    """
    from gymnasium.wrappers import (
        FlattenObservation,
        RescaleAction,
        TransformObservation,
        TransformReward,
    )

    import battery_adv_env.envs  # noqa: F401  (registers the ids)

    env = gym.make(env_id, **env_kwargs)
    if windows is not None:
        env = _PinWindows(env, windows)
    norm_kw = dict(_NORMALISATION.get(env_id, {}) if normalisation is None else normalisation)
    normalizer = ObservationNormalizer(env.observation_space, **norm_kw)
    env = FlattenObservation(env)
    env = TransformObservation(env, normalizer, normalizer.observation_space())
    env.normalizer = normalizer
    env = RescaleAction(env, -1.0, 1.0)
    from battery_adv_env._validation import check_nonnegative

    scale = check_nonnegative(reward_scale, "reward_scale")
    return TransformReward(env, lambda r: scale * r)


class RLController:
    """A trained SB3 battery policy with the `Controller`-like ``act(observation)``.

    ``act`` flattens and normalises the env's Dict observation exactly as
    `make_controller_env` does, takes the policy's deterministic action in
    ``[-1, 1]`` and maps it back to the power limits ``[u_min, u_max]``.

    Loading a model file unpickles it (runs code from the file): give only
    paths to models you trained or trust.

    Args:
        model: a ``.zip`` saved by `train_controller` (with ``model.json`` next
            to it) or a loaded model with ``predict``.
        metadata: the dict `train_controller` writes (default: read from the
            file next to ``model``).

    Attributes:
        system: the plant (`InputDrivenSystem`).
        horizon: the forecast window ``H`` the policy reads.
        u_min, u_max: the power limits, shape ``(m,)``.

    Raises:
        TypeError: if ``model`` is neither a path nor has ``predict``.
        ValueError: on bad metadata.
        FileNotFoundError: if a file is missing.
    """

    def __init__(self, model: Any, *, metadata: Mapping[str, Any] | None = None) -> None:
        from battery_adv_env import InputDrivenSystem

        self.model_path: Path | None = None
        if isinstance(model, (str, Path)):
            self.model_path = Path(model)
            if metadata is None:
                file = self.model_path.with_suffix(".json")
                if not file.is_file():
                    raise FileNotFoundError(f"`model` has no metadata file {str(file)!r}")
                metadata = json.loads(file.read_text(encoding="utf-8"))
        elif not callable(getattr(model, "predict", None)):
            raise TypeError(
                f"`model` must be a model path or have predict(), got {type(model).__name__}"
            )
        if not isinstance(metadata, Mapping) or metadata.get("format") != CONTROLLER_FORMAT:
            raise ValueError(f"`metadata` must have format {CONTROLLER_FORMAT!r}, got {metadata!r}")
        self.metadata = dict(metadata)
        meta = self.metadata
        self.system = InputDrivenSystem(*(meta["system"][k] for k in "ABCQR"))
        self.horizon = int(meta["window"])
        self.episode_length = int(meta["episode_length"])
        self.u_min = np.asarray(meta["u_min"], dtype=float)
        self.u_max = np.asarray(meta["u_max"], dtype=float)
        space = _dict_space(self.system.n, self.horizon, self.system.p, self.episode_length)
        self.normalizer = ObservationNormalizer(space, **meta["normalisation"])
        if self.model_path is not None:
            from agents._extras import load_model

            model = load_model(self.model_path, meta["algo"])
        self.model = model

    def __repr__(self) -> str:
        return f"RLController(horizon={self.horizon}, algo={self.metadata.get('algo')!r})"

    def reset(self) -> None:
        """Nothing to forget (the policy is memoryless); kept for the controller interface."""

    def policy_input(self, observation: Mapping[str, Any]) -> np.ndarray:
        """Return the normalised flat observation the policy reads, shape ``(d,)``."""
        try:
            obs = {
                "state": np.asarray(observation["state"], dtype=float).reshape(-1),
                "forecast": np.asarray(observation["forecast"], dtype=float).reshape(
                    self.horizon, self.system.p
                ),
                "time": np.asarray(observation["time"]).reshape(1),
            }
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(
                "`observation` must be a dict with 'state', 'forecast' (shape "
                f"({self.horizon}, {self.system.p})) and 'time', got {observation!r}"
            ) from exc
        return self.normalizer(spaces.flatten(self.normalizer.space, obs))

    def to_power(self, action: Any) -> np.ndarray:
        """Map a policy action in ``[-1, 1]^m`` to ``[u_min, u_max]`` (undo ``RescaleAction``)."""
        a = np.clip(np.asarray(action, dtype=float).reshape(-1), -1.0, 1.0)
        return self.u_min + 0.5 * (a + 1.0) * (self.u_max - self.u_min)

    def act(self, observation: Mapping[str, Any]) -> np.ndarray:
        """Return ``u_t`` (shape ``(m,)``) for the env's Dict observation.

        Raises:
            ValueError: if the observation lacks a key or has the wrong shapes.
        """
        action, _ = self.model.predict(self.policy_input(observation), deterministic=True)
        return self.to_power(action)


class PolicyGradientAttack(Attack):
    """White-box attack on an `RLController`: the forecast direction that moves ``u_t`` most.

    The analogue of Theorem 1 for a policy: against a near-optimal controller
    the first-order change of the cost in ``u_t`` is small and the loss grows
    with the size of the action's deviation, so the attack maximises
    ``|u_t(S_hat) - u_t(S)|`` to first order: ``d = delta Unit(g)`` with
    ``g = d u_t / d S_hat`` (``m = 1``; for ``m > 1`` the gradient of
    ``sum_i u_t,i``) from torch autograd through the normaliser and the
    policy network, and the sign whose clipped action moves further.
    The time the policy reads comes from a step counter as in `LearnedAttack`
    (``reset()`` at an episode's start).

    Args:
        controller: the `RLController`.
        delta: the budget.
        norm: "l2" (default), "linf" or "l1".

    Raises:
        TypeError: if ``controller`` is not an `RLController`.
    """

    def __init__(self, controller: RLController, delta: float, norm: str = "l2") -> None:
        super().__init__(delta, norm)
        if not isinstance(controller, RLController):
            raise TypeError(
                f"`controller` must be an RLController, got {type(controller).__name__}"
            )
        self.controller = controller
        self._calls = 0

    def reset(self) -> None:
        """Restart the step counter."""
        self._calls = 0

    def gradient(self, x0: Any, forecast: np.ndarray, t: int) -> np.ndarray:
        """Return ``d sum(u_t) / d S_hat`` at ``forecast`` (shape ``(H, p)``)."""
        ctrl = self.controller
        flat = ctrl.policy_input({"state": x0, "forecast": forecast, "time": [t]})
        grad_in = _policy_input_gradient(ctrl.model, flat)
        # chain rule through the normaliser (each input is (raw - shift) / div) and
        # RescaleAction (u = u_min + (a + 1) (u_max - u_min) / 2)
        probe = spaces.unflatten(ctrl.normalizer.space, grad_in / ctrl.normalizer.div)
        scale = 0.5 * float(np.mean(ctrl.u_max - ctrl.u_min))
        return np.asarray(probe["forecast"], dtype=float).reshape(forecast.shape) * scale

    def perturb(self, x0: Any, forecast: Any) -> AttackResult:
        """Return the attack on the window ``forecast`` (shape ``(H, p)``) from the state ``x0``."""
        ctrl = self.controller
        S = self._forecast_2d(forecast, ctrl.system.p, ctrl.horizon)
        x0 = ctrl.system.check_x0(x0)
        t = self._calls % (ctrl.episode_length + 1)
        self._calls += 1

        def u_of(S_hat: np.ndarray) -> float:
            return float(np.sum(ctrl.act({"state": x0, "forecast": S_hat, "time": [t]})))

        g = self.gradient(x0, S, t)
        u0 = u_of(S)
        if not np.any(g):
            info = {"time": t, "gradient": g}
            return self._finish(
                S, np.zeros_like(S), np.shape(forecast), u_of, u0, "zero_gradient", info
            )
        d = self.delta * steepest_unit(g, self.norm)
        if abs(u_of(S - d) - u0) > abs(u_of(S + d) - u0):
            d = -d
        info = {"time": t, "gradient": g}

        def moved(S_hat: np.ndarray) -> float:
            return abs(u_of(S_hat) - u0)

        return self._finish(S, d, np.shape(forecast), moved, 0.0, "heuristic", info)


def _policy_input_gradient(model: Any, flat: np.ndarray) -> np.ndarray:
    """Return ``d sum(action) / d input`` of the deterministic policy at ``flat``."""
    import torch

    policy = model.policy
    obs = torch.as_tensor(flat, dtype=torch.float32).reshape(1, -1).requires_grad_(True)
    was_training = policy.training
    policy.set_training_mode(False)
    try:
        action = policy._predict(obs, deterministic=True)
        action.sum().backward()
    finally:
        policy.set_training_mode(was_training)
    return obs.grad.detach().numpy().reshape(-1).astype(np.float64)


# -- training --------------------------------------------------------------------------------------
@dataclass
class ControllerTrainResult:
    """What `train_controller` wrote: the model, its metadata, logs and held-out metrics."""

    out: Path
    model_path: Path
    metadata_path: Path
    tensorboard_dir: Path
    curve_path: Path
    metrics: dict[str, Any] = field(default_factory=dict)


def train_controller(
    env_id: str = "BatteryAdv/BatteryStorageARIMA-v0",
    *,
    algo: str = "ppo",
    timesteps: int = 250_000,
    out: Any = "runs/controller",
    seed: int = 0,
    reward_scale: float = 0.01,
    eval_freq: int | None = None,
    n_eval_episodes: int = 10,
    hyperparams: Mapping[str, Any] | None = None,
    threads: int = 1,
    progress: bool = True,
    **env_kwargs: Any,
) -> ControllerTrainResult:
    """Train an SB3 battery controller on the clean env (`make_controller_env`).

    ARIMA seeds ``1 .. 100`` are held out for evaluation; training draws seeds
    from ``100000`` on. Writes ``model.zip`` and ``model.json`` (for
    `RLController`), ``tb/``, ``eval/evaluations.npz``, ``train.monitor.csv``
    and ``learning_curve.png`` into ``out``.

    Args:
        env_id: the battery id (default the ARIMA one, ``T = 50``, ``u`` in [1, 5]).
        algo: "ppo" (default: about 1000 steps/s here, SAC about 20), "sac" or "td3".
        timesteps: environment steps.
        out: the run directory.
        seed: seeds the algorithm and the envs.
        reward_scale: multiplies the env's reward for learning.
        eval_freq: steps between evaluations (default ``timesteps // 20``).
        n_eval_episodes: held-out episodes per evaluation.
        hyperparams: SB3 constructor overrides.
        threads: torch threads.
        progress: a tqdm bar.
        **env_kwargs: passed to ``gymnasium.make``.

    Returns:
        The `ControllerTrainResult`; ``metrics`` holds the mean episode cost
        ``J`` on the held-out seeds 1 .. 10 next to the MPC's, and the mean and
        median over those seeds of the RL / MPC cost ratio.

    Raises:
        ValueError: on an unknown algorithm.
        ImportError: if the "rl" extra is missing.
    """
    from agents._extras import ALGOS, algo_class, require_rl
    from agents.train import _learn_and_save, _set_threads, plot_learning_curve
    from battery_adv_env._validation import check_positive_int

    require_rl()
    if algo not in ALGOS:
        raise ValueError(f"`algo` must be one of {ALGOS}, got {algo!r}")
    timesteps = check_positive_int(timesteps, "timesteps")
    _set_threads(threads)
    from stable_baselines3.common.monitor import Monitor

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    train_env = Monitor(
        make_controller_env(
            env_id, reward_scale=reward_scale, windows=range(100_000, 2**32), **env_kwargs
        ),
        str(out / "train"),
    )
    eval_env = Monitor(
        make_controller_env(env_id, reward_scale=reward_scale, windows=range(1, 101), **env_kwargs)
    )
    train_env.reset(seed=seed)
    eval_env.reset(seed=seed + 1)
    params: dict[str, Any] = {"learning_starts": 1000} if algo in ("sac", "td3") else {}
    params.update(dict(hyperparams or {}))
    model = algo_class(algo)(
        "MlpPolicy", train_env, seed=seed, verbose=0, tensorboard_log=str(out / "tb"), **params
    )
    seconds, model_path = _learn_and_save(
        model, eval_env, timesteps, out, eval_freq, n_eval_episodes, progress, algo
    )
    base = train_env.unwrapped
    normalizer = train_env.get_wrapper_attr("normalizer")
    meta = {
        "format": CONTROLLER_FORMAT,
        "algo": algo,
        "env_id": env_id,
        "env_kwargs": {k: v for k, v in env_kwargs.items() if isinstance(v, (int, float, str))},
        "system": {k: getattr(base.system, k).tolist() for k in "ABCQR"},
        "window": base.forecast_horizon,
        "episode_length": base.episode_length,
        "u_min": base.u_min.tolist(),
        "u_max": base.u_max.tolist(),
        "normalisation": normalizer.params,
        "reward_scale": reward_scale,
        "timesteps": timesteps,
        "seed": seed,
        "train_seconds": seconds,
    }
    meta_path = model_path.with_suffix(".json")
    meta_path.write_text(json.dumps(meta, indent=2) + "\n", encoding="utf-8")
    controller = RLController(model, metadata=meta)
    metrics = _clean_costs(controller, env_id, seeds=range(1, 11), **env_kwargs)
    metrics.update(train_seconds=seconds, timesteps=timesteps)
    meta["eval"] = metrics
    meta_path.write_text(json.dumps(meta, indent=2) + "\n", encoding="utf-8")
    curve = plot_learning_curve(out, title=f"{env_id} controller ({algo})")
    train_env.close()
    eval_env.close()
    return ControllerTrainResult(out, model_path, meta_path, out / "tb", curve, metrics)


def _mpc_like(controller: Any, env_id: str, **env_kwargs: Any) -> Any:
    """The box-constrained MPC with the same window and power limits as ``controller``."""
    from battery_adv_env.control import MPCController

    return MPCController(
        controller.system, controller.horizon, u_min=controller.u_min, u_max=controller.u_max
    )


def run_closed_loop(
    controller: Any,
    env_id: str,
    seed: int,
    attack: Attack | None = None,
    **env_kwargs: Any,
) -> dict[str, float]:
    """Run one receding-horizon episode of ``controller.act`` on the id's env, under ``attack``.

    Returns:
        {"cost": J of Eq. (2) of the applied actions on the real demand,
        "max_u": max u, "l1_u": ||u||_1}.
    """
    import battery_adv_env.envs  # noqa: F401
    from battery_adv_env.wrappers import ForecastAttack

    env: Any = gym.make(env_id, **env_kwargs)
    if attack is not None:
        if callable(getattr(attack, "reset", None)):
            attack.reset()
        env = ForecastAttack(env, attack)
    obs, _ = env.reset(seed=0, options={"window": seed})
    if callable(getattr(controller, "reset", None)):
        controller.reset()
    done = False
    while not done:
        obs, _, terminated, truncated, _ = env.step(controller.act(obs))
        done = terminated or truncated
    base = env.unwrapped
    u, x, system = base.actions, base.states, base.system
    cost = float(np.einsum("ti,ij,tj->", x, system.Q, x) + np.einsum("ti,ij,tj->", u, system.R, u))
    env.close()
    return {"cost": cost, "max_u": float(u.max()), "l1_u": float(np.abs(u).sum())}


def _clean_costs(controller: Any, env_id: str, seeds: Sequence[int], **env_kwargs: Any) -> dict:
    mpc = _mpc_like(controller, env_id)
    rl = [run_closed_loop(controller, env_id, s, **env_kwargs)["cost"] for s in seeds]
    ref = [run_closed_loop(mpc, env_id, s, **env_kwargs)["cost"] for s in seeds]
    ratios = np.asarray(rl) / np.asarray(ref)
    return {
        "seeds": list(seeds),
        "mean_cost": float(np.mean(rl)),
        "mpc_mean_cost": float(np.mean(ref)),
        "cost_ratio_to_mpc": float(np.mean(ratios)),
        "median_cost_ratio_to_mpc": float(np.median(ratios)),
    }


def _attacks_for(name: str, victim: Any, surrogate: Any, delta: float, seed: int) -> Attack | None:
    from battery_adv_env.attacks import CostAttack, GradientAttack, RandomAttack

    if name == "random":
        return RandomAttack(delta, seed=seed)
    if name == "cost":
        return CostAttack(surrogate.system, delta)
    if name in ("max_u", "l1_u"):
        return GradientAttack(surrogate, name, delta)
    if name == "policy_grad":
        return PolicyGradientAttack(victim, delta) if isinstance(victim, RLController) else None
    raise ValueError(f"unknown attack {name!r}")


#: The attacks of the transfer table and their labels.
TRANSFER_ATTACKS = {
    "random": "Random (Gaussian direction)",
    "cost": "Cost Adv (Thm 1 v1 of the LQR)",
    "max_u": "max u gradient (MPC surrogate)",
    "l1_u": "l1(u) gradient (MPC surrogate)",
    "policy_grad": "policy gradient (white-box, RL only)",
}


def transfer_table(
    controller: RLController,
    *,
    deltas: Sequence[float] = (0.3, 1.0, 3.0),
    seeds: Sequence[int] = tuple(range(1, 11)),
    attacks: Sequence[str] = tuple(TRANSFER_ATTACKS),
    env_id: str | None = None,
    **env_kwargs: Any,
) -> Any:
    """Closed-loop episodes of the RL controller and the MPC, clean and under each attack.

    Every window the controller acts on is attacked (`ForecastAttack`, the
    full budget per window). The gradient attacks differentiate the MPC (the
    same window and limits as the RL controller), which is white-box against
    the MPC and a transfer attack against the RL controller.

    Args:
        controller: the `RLController`.
        deltas: the per-window budgets.
        seeds: the ARIMA seeds (held out from training).
        attacks: names of `TRANSFER_ATTACKS`.
        env_id: the battery id (default: the controller's).
        **env_kwargs: passed to ``gymnasium.make``.

    Returns:
        A DataFrame with one row per victim, attack and delta: the mean cost,
        max u and ``||u||_1`` over the seeds, and ``<metric>_ratio``, the mean
        over seeds of attacked / clean of the same seed (the ARIMA costs span
        six orders of magnitude, so a ratio of means would only show the
        worst seed).
    """
    import pandas as pd

    env_id = env_id or controller.metadata["env_id"]
    surrogate = _mpc_like(controller, env_id)
    victims = {"mpc": surrogate, "rl": controller}
    keys = ("cost", "max_u", "l1_u")

    def row(vname: str, attack: str, delta: float, eps: list, clean: list) -> dict:
        out: dict[str, Any] = {"victim": vname, "attack": attack, "delta": delta}
        for k in keys:
            out[k] = float(np.mean([e[k] for e in eps]))
            # per-seed ratios: the ARIMA costs span six orders of magnitude across seeds
            out[f"{k}_ratio"] = float(
                np.mean([e[k] / c[k] for e, c in zip(eps, clean, strict=True)])
            )
        return out

    rows = []
    for vname, victim in victims.items():
        clean = [run_closed_loop(victim, env_id, s, **env_kwargs) for s in seeds]
        rows.append(row(vname, "original", 0.0, clean, clean))
        for name in attacks:
            for delta in deltas:
                eps = []
                for i, s in enumerate(seeds):
                    attack = _attacks_for(name, victim, surrogate, float(delta), seed=1000 + i)
                    if attack is None:
                        break
                    eps.append(run_closed_loop(victim, env_id, s, attack, **env_kwargs))
                if eps:
                    rows.append(row(vname, name, float(delta), eps, clean))
    return pd.DataFrame(rows)


def controller_report(
    out: Any = "results/rl_victim",
    *,
    model: Any = None,
    timesteps: int | None = None,
    algo: str = "ppo",
    seed: int = 0,
    deltas: Sequence[float] = (0.3, 1.0, 3.0),
    threads: int = 1,
    progress: bool = True,
) -> dict[str, Any]:
    """Train (or load) the RL controller and write the transfer table next to the MPC.

    Args:
        out: the output directory (the run goes to ``out/controller``).
        model: an existing controller ``.zip`` to load instead of training (trusted files only).
        timesteps: training steps (default 250000).
        algo: the algorithm.
        seed: the training seed.
        deltas: the per-window budgets.
        threads: torch threads.
        progress: a tqdm bar.

    Returns:
        A dict with "table" (the DataFrame), "markdown", "clean" metrics and "files".
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if model is None:
        result = train_controller(
            algo=algo,
            timesteps=timesteps or 250_000,
            out=out / "controller",
            seed=seed,
            threads=threads,
            progress=progress,
        )
        model = result.model_path
    ctrl = RLController(model)
    table = transfer_table(ctrl, deltas=deltas)
    md = _transfer_markdown(table, ctrl)
    (out / "rl_victim_report.md").write_text(md, encoding="utf-8")
    table.to_csv(out / "rl_victim_table.csv", index=False)
    return {
        "table": table,
        "markdown": md,
        "clean": ctrl.metadata.get("eval", {}),
        "files": {"markdown": out / "rl_victim_report.md", "csv": out / "rl_victim_table.csv"},
    }


def _transfer_markdown(table: Any, ctrl: RLController) -> str:
    lines = [
        f"Closed loop on ARIMA seeds 1..10 (held out), T = {ctrl.episode_length}, "
        f"u in [{ctrl.u_min[0]:g}, {ctrl.u_max[0]:g}], every window attacked with budget delta; "
        "x = mean over seeds of attacked / clean (same seed).",
        "",
        "| attack | delta | MPC cost x | RL cost x | MPC max u x | RL max u x | "
        "MPC l1(u) x | RL l1(u) x |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    piv = table.set_index(["attack", "delta", "victim"])
    clean = piv.xs("original", level="attack")
    lines.append(
        f"| clean (mean cost) | 0 | {clean.loc[(0.0, 'mpc'), 'cost']:.4g} | "
        f"{clean.loc[(0.0, 'rl'), 'cost']:.4g} | | | | |"
    )
    for (attack, delta), group in table[table["attack"] != "original"].groupby(
        ["attack", "delta"], sort=False
    ):
        g = group.set_index("victim")

        def cell(v: str, k: str, g: Any = g) -> str:
            return f"{g.loc[v, k + '_ratio']:.3f}" if v in g.index else "-"

        label = TRANSFER_ATTACKS.get(attack, attack)
        lines.append(
            f"| {label} | {delta:g} | {cell('mpc', 'cost')} | {cell('rl', 'cost')} | "
            f"{cell('mpc', 'max_u')} | {cell('rl', 'max_u')} | {cell('mpc', 'l1_u')} | "
            f"{cell('rl', 'l1_u')} |"
        )
    return "\n".join(lines) + "\n"

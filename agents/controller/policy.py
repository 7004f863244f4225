"""The RL battery controller (the second victim): its env stack and the policy wrapper.

`make_controller_env` builds the env RL code trains on: ``gymnasium.make(
"BatteryAdv/BatteryStorageARIMA-v0")`` wrapped in the package's RL-ready
standard `battery_adv_env.wrappers.RLReady` (a float32 action in ``[-1, 1]``,
a flat bounded float32 observation in units of the power box, the reward
times the id's documented constant). `RLController` wraps a trained policy
with the `Controller`-like ``act(observation)`` on the env's raw Dict
observation, through the same `ObservationScaling`.

`ObservationNormalizer` is the affine map of the models trained before
`RLReady` (their metadata has no ``"standard"``); `RLController` still reads
them. Model files hold pickles: load only models you trained or trust.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, cast

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from agents.controller.policy_network import NetworkCache, PolicyNetwork, torch_action_jacobian
from agents.model_files import check_observation_shape, metadata_file, read_json
from battery_adv_env.envs.rl_standard import ObservationScaling
from battery_adv_env.wrappers.rl_ready import RLReady

__all__ = [
    "CONTROLLER_FORMAT",
    "RL_READY_STANDARD",
    "ObservationNormalizer",
    "RLController",
    "controller_space",
    "make_controller_env",
]

#: The ``format`` field of a controller's metadata file.
CONTROLLER_FORMAT = "battery-adv-controller/1"
#: ``metadata["normalisation"]["standard"]`` of models trained on `RLReady`.
RL_READY_STANDARD = "RLReady"


def controller_space(n: int, H: int, p: int, T: int) -> spaces.Dict:
    """Return `BatteryStorageEnv`'s Dict observation space (its flattening order is the env's).

    Args:
        n: the state dimension.
        H: the forecast window.
        p: the forecast dimension.
        T: the episode length (the bound of "time").

    Returns:
        The ``Dict`` space with "state", "forecast" and "time".
    """
    return spaces.Dict(
        {
            "state": spaces.Box(-np.inf, np.inf, shape=(n,), dtype=np.float64),
            "forecast": spaces.Box(-np.inf, np.inf, shape=(H, p), dtype=np.float64),
            "time": spaces.Box(0, T, shape=(1,), dtype=np.int64),
        }
    )


class ObservationNormalizer:
    """The legacy affine map of controllers trained before `RLReady` (read from old metadata).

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
        >>> space = controller_space(1, 2, 1, 4)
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
        boxes = {key: cast(spaces.Box, space[key]) for key in ("state", "forecast", "time")}
        n = boxes["state"].shape[0]
        H, p = boxes["forecast"].shape
        T = float(boxes["time"].high.reshape(-1)[0])
        shift = {"state": np.zeros(n), "forecast": np.full((H, p), loc), "time": np.zeros(1)}
        div = {
            "state": np.full(n, state_scale),
            "forecast": np.full((H, p), scale),
            "time": np.full(1, T),
        }
        self.shift = cast(np.ndarray, spaces.flatten(space, shift)).astype(np.float64)
        self.div = cast(np.ndarray, spaces.flatten(space, div)).astype(np.float64)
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


_SCALING_KEYS = frozenset({"loc", "unit", "bound"})


def make_controller_env(
    env_id: str = "BatteryAdv/BatteryStorageARIMA-v0",
    *,
    reward_scale: float | None = None,
    windows: Sequence[Any] | None = None,
    normalisation: Mapping[str, float] | None = None,
    wrapper: Callable[[gym.Env], gym.Env] | None = None,
    **env_kwargs: Any,
) -> gym.Env:
    """Return the RL training env: ``RLReady(gymnasium.make(env_id))``, the RL-ready standard.

    With ``windows`` (pins of ``options["window"]``) one of them is drawn at
    each reset. The reward stays the true ``-(x' Q x + u' R u)``, scaled by the
    id's ``reward_scale`` (`battery_adv_env.wrappers.RL_READY_CONSTANTS`):
    ARIMA series whose demand leaves the power limits ``[1, 5]`` cost up to
    1e6 per episode whatever the controller does, so the returns span several
    orders of magnitude (a monotone squashing such as ``-log(1 + c_t)`` was
    tried and learned a worse controller on the true cost).

    Args:
        env_id: a `BatteryStorageEnv` id.
        reward_scale: overrides the id's reward constant (> 0; default the id's).
        windows: the demand windows to draw from (e.g. held-out ARIMA seeds).
        normalisation: overrides of `RLReady`'s "loc", "unit" and "bound"
            (default: the id's constants).
        wrapper: applied to the battery env (its Dict observation) under
            `RLReady`, e.g. `agents.controller.adversarial_training.AttackAugmentation`.
        **env_kwargs: passed to ``gymnasium.make``.

    Returns:
        The `RLReady` env; ``env.get_wrapper_attr("normalizer")`` is its `ObservationScaling`.

    Raises:
        ValueError: if ``normalisation`` has other keys, or on the errors of `RLReady`.

    Example:
        >>> env = make_controller_env()
        >>> env.observation_space.shape, env.action_space.low.tolist()
        ((52,), [-1.0])
    """
    import battery_adv_env.envs  # noqa: F401  (registers the ids)

    overrides = dict(normalisation or {})
    unknown = set(overrides) - _SCALING_KEYS
    if unknown:
        raise ValueError(
            f"`normalisation` accepts the keys {sorted(_SCALING_KEYS)}, "
            f"got unknown {sorted(unknown)}"
        )
    env = gym.make(env_id, **env_kwargs)
    if windows is not None:
        env = _PinWindows(env, windows)
    if wrapper is not None:
        env = wrapper(env)
    env = RLReady(env, reward_scale=reward_scale, **overrides)
    # a plain attribute of this env, read through ``get_wrapper_attr`` (RLReady has none)
    setattr(env, "normalizer", env.scaling)  # noqa: B010
    return env


def _normalizer(space: spaces.Dict, params: Mapping[str, Any]) -> Any:
    """The observation map of a model's metadata: `RLReady`'s or the legacy one."""
    params = dict(params)
    if params.pop("standard", None) == RL_READY_STANDARD:
        return ObservationScaling(space, **params)
    return ObservationNormalizer(space, **params)


def _canonical(observation: Mapping[str, Any], n: int, H: int, p: int) -> dict[str, np.ndarray]:
    """The Dict observation with the shapes of `controller_space` (float64)."""
    return {
        "state": np.asarray(observation["state"], dtype=float).reshape(n),
        "forecast": np.asarray(observation["forecast"], dtype=float).reshape(H, p),
        "time": np.asarray(observation["time"]).reshape(1),
    }


class RLController:
    """A trained SB3 battery policy with the `Controller`-like ``act(observation)``.

    ``act`` flattens and scales the env's Dict observation exactly as
    `RLReady` (`make_controller_env`) does, takes the policy's deterministic
    action in ``[-1, 1]`` and maps it to the power limits ``[u_min, u_max]``
    as `RLReady` does. Models trained before `RLReady` (metadata without
    ``normalisation["standard"]``) keep their `ObservationNormalizer`.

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
        ModelFileError: if the metadata file is not JSON or the model file not
            an SB3 model (a `ValueError`; the message names the file).
        FileNotFoundError: if a file is missing.
    """

    def __init__(self, model: Any, *, metadata: Mapping[str, Any] | None = None) -> None:
        from battery_adv_env import InputDrivenSystem

        self.model_path: Path | None = None
        file: Path | None  # the metadata file, if any
        if isinstance(model, (str, Path)):
            self.model_path = Path(model)
            if metadata is None:
                metadata = read_json(metadata_file(self.model_path), "controller metadata")
        elif not callable(getattr(model, "predict", None)):
            raise TypeError(
                f"`model` must be a model path or have predict(), got {type(model).__name__}"
            )
        if not isinstance(metadata, Mapping) or metadata.get("format") != CONTROLLER_FORMAT:
            file = self.model_path.with_suffix(".json") if self.model_path else None
            where = f" (from {str(file)!r})" if file is not None else ""
            raise ValueError(
                f"`metadata`{where} must have format {CONTROLLER_FORMAT!r}, got {metadata!r}"
            )
        self.metadata = dict(metadata)
        meta = self.metadata
        self.system = InputDrivenSystem(*(meta["system"][k] for k in "ABCQR"))
        self.horizon = int(meta["window"])
        self.episode_length = int(meta["episode_length"])
        self.u_min = np.asarray(meta["u_min"], dtype=float)
        self.u_max = np.asarray(meta["u_max"], dtype=float)
        space = controller_space(self.system.n, self.horizon, self.system.p, self.episode_length)
        self.normalizer = _normalizer(space, meta["normalisation"])
        self._keys = tuple(self.normalizer.space.spaces)
        if self.model_path is not None:
            from agents._extras import load_model

            model = load_model(self.model_path, meta["algo"])
            check_observation_shape(
                model, (spaces.flatdim(self.normalizer.space),), self.model_path
            )
        self.model = model
        self._network = NetworkCache()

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
        # spaces.flatten of the Dict without its dispatch (the keys in the space's order)
        return self.normalizer(np.concatenate([obs[k].reshape(-1) for k in self._keys]))

    def to_power(self, action: Any) -> np.ndarray:
        """Map a policy action in ``[-1, 1]^m`` to ``[u_min, u_max]`` as `RLReady` does."""
        a = np.clip(np.asarray(action, dtype=float).reshape(-1), -1.0, 1.0)
        return self.u_min + 0.5 * (a + 1.0) * (self.u_max - self.u_min)

    def first_action_jacobians(self, x0: Any, forecast: Any, *, time: int = 0) -> Any:
        """Return ``u_t`` and its jacobians in the state and the forecast.

        The closed-loop attacks' controller protocol (see
        `battery_adv_env.attacks.episode.rollout`): the exact derivative of `act` at the
        observation ``{"state": x0, "forecast": forecast, "time": [time]}``
        through the observation scaling (zero where it clips), the policy's
        deterministic action (the closed form of its numpy copy `network`, or
        torch autograd through SB3's ``_predict`` for other policies; then its
        clip to the action space or its unscaling for a squashed policy) and
        the map of ``[-1, 1]`` to ``[u_min, u_max]`` (zero where it clips).

        Args:
            x0: the state, shape ``(n,)``.
            forecast: the window, shape ``(H, p)``.
            time: the step ``t`` the policy reads.

        Returns:
            A `battery_adv_env.control.sensitivity.state.FirstActionJacobians`
            with ``u`` (equal to ``act``), ``state`` ``(m, n)`` and ``forecast`` ``(m, H p)``.

        Raises:
            TypeError: if the model has no torch policy (``model.policy._predict``).
            ValueError: if the observation has the wrong shapes.
        """
        from battery_adv_env.control.sensitivity.state import FirstActionJacobians

        obs = {"state": x0, "forecast": forecast, "time": [time]}
        z = self.policy_input(obs)
        norm, n, p, H = self.normalizer, self.system.n, self.system.p, self.horizon
        flat = spaces.flatten(norm.space, _canonical(obs, n, H, p))
        raw = (flat - norm.shift) / norm.div
        low, high = (norm.low, norm.high) if hasattr(norm, "low") else (-norm.clip, norm.clip)
        d_in = ((raw >= low) & (raw <= high)) / norm.div  # d z / d flat (diagonal)
        net = self.network()
        if net is not None:
            a, da_dz = net.jacobian(z)
        else:
            a, da_dz = torch_action_jacobian(self.model, z)
        space = self.model.action_space
        if getattr(self.model.policy, "squash_output", False):
            a_scale = 0.5 * (space.high - space.low)
            a = self.model.policy.unscale_action(a.reshape(1, -1)).reshape(-1)
        else:
            a_scale = ((a >= space.low) & (a <= space.high)).astype(float)
            a = np.clip(a, space.low, space.high)
        a = np.asarray(a, dtype=float)
        u_scale = (np.abs(a) <= 1.0) * 0.5 * (self.u_max - self.u_min) * a_scale
        jac = (u_scale[:, None] * da_dz) * d_in[None, :]
        start = {}
        offset = 0
        for key in norm.space.spaces:
            start[key] = offset
            offset += int(np.prod(norm.space[key].shape))
        f0, s0 = start["forecast"], start["state"]
        return FirstActionJacobians(
            self.to_power(a), jac[:, s0 : s0 + n].copy(), jac[:, f0 : f0 + H * p].copy()
        )

    def act(self, observation: Mapping[str, Any]) -> np.ndarray:
        """Return ``u_t`` (shape ``(m,)``) for the env's Dict observation.

        A PPO/A2C MLP policy runs as its float64 numpy copy (`network`; equal
        to ``model.predict`` to float32 rounding, about 40x faster); any other
        policy through ``model.predict``.

        Raises:
            ValueError: if the observation lacks a key or has the wrong shapes.
        """
        z = self.policy_input(observation)
        net = self.network()
        if net is None:
            action, _ = self.model.predict(z, deterministic=True)
        else:
            space = self.model.action_space
            action = np.clip(net(z), space.low, space.high)
        return self.to_power(action)

    def network(self) -> PolicyNetwork | None:
        """Return the policy's numpy copy (`PolicyNetwork`; None where SB3's ``predict`` runs).

        It is refreshed when the weights move (`NetworkCache`).
        """
        return self._network.get(getattr(self.model, "policy", None))

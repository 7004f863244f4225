"""`RLReady`: the RL-ready standard of the battery ids, one wrapper that both checkers accept.

``RLReady(gymnasium.make(env_id))`` turns a `BatteryStorageEnv` into what RL
libraries expect without configuration:

- the action is float32 in ``[-1, 1]^m``, mapped affinely to the power limits
  ``[u_min, u_max]`` (``-1`` is ``u_min``, ``+1`` is ``u_max``);
- the observation is one flat float32 vector with finite bounds: demand
  forecast and state in units of the power box (``(value - loc) / unit`` for
  the demand, ``state / unit`` for the charge, ``loc`` and ``unit`` the centre
  and half-width of the id's box), the time as a fraction of the episode,
  clipped to the documented bounds (the clipping is counted in
  ``info["obs_clipped"]``);
- the reward is the env's reward ``-(x' Q x + u' R u)`` times a documented
  per-id constant ``reward_scale = 1 / (T unit^2)``, so an episode's return is
  minus the mean stage cost in units of ``unit^2``: about -4 (ARIMA, median over
  seeds) and -2 (PJM) for the MPC.

With these units the dynamics keep their form: ``x' = x - a' + S'`` for the
paper's plant, where ``a' = (u - loc) / unit`` is in ``[-1, 1]`` inside the box,
so a demand inside the box reads in the same range as the action that meets it.

The constants and the observation map alone (`ObservationScaling`, for code
that holds a policy but no env) live in `battery_adv_env.envs.rl_standard`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, SupportsFloat, cast

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from battery_adv_env.envs.battery import BatteryStorageEnv  # (importing envs registers the ids)
from battery_adv_env.envs.rl_standard import (
    RL_READY_CONSTANTS,
    ObservationScaling,
    RLReadyConstants,
)

__all__ = ["RLReady", "RLReadyVector", "make_rl_ready_env", "make_rl_ready_vector_env"]


def _constants(env: gym.Env, overrides: Mapping[str, float | None]) -> RLReadyConstants:
    """Return the id's constants with the given overrides; raise for an id without them."""
    env_id = env.spec.id if env.spec is not None else None
    known = RL_READY_CONSTANTS.get(env_id) if env_id is not None else None
    values = dict(vars(known)) if known is not None else {}
    values.update({k: v for k, v in overrides.items() if v is not None})
    missing = sorted(set(overrides) - set(values))
    if missing:
        ids = ", ".join(repr(i) for i in RL_READY_CONSTANTS)
        raise ValueError(
            f"`env` must be a battery id RLReady knows ({ids}), got id {env_id!r}; "
            f"for another env pass {', '.join(f'{m}=' for m in missing)} explicitly"
        )
    return RLReadyConstants(**values)


def _battery_env(env: Any) -> Any:
    """Return ``env.unwrapped`` after checking that it is a `BatteryStorageEnv` with its Dict."""
    if not isinstance(env, gym.Env) or not isinstance(env.unwrapped, BatteryStorageEnv):
        raise TypeError(
            f"`env` must be a BatteryStorageEnv or a wrapper of one, got {type(env).__name__}"
        )
    base = env.unwrapped
    if not isinstance(env.observation_space, spaces.Dict) or not isinstance(
        env.action_space, spaces.Box
    ):
        raise TypeError(
            "`env` must keep BatteryStorageEnv's Dict observation and Box action "
            f"(wrap it before other observation wrappers), got {env.observation_space!r}"
        )
    if not (np.all(np.isfinite(base.u_min)) and np.all(np.isfinite(base.u_max))):
        raise ValueError(
            "`env` must have finite power limits u_min and u_max, "
            f"got {base.u_min.tolist()} and {base.u_max.tolist()}"
        )
    if np.any(base.u_min >= base.u_max):
        raise ValueError(
            f"`env` must have u_min < u_max, got {base.u_min.tolist()} and {base.u_max.tolist()}"
        )
    return base


class RLReady(gym.Wrapper, gym.utils.RecordConstructorArgs):
    r"""The RL-ready standard: a float32 action in [-1, 1], a bounded flat observation, O(1) return.

    ## Action Space

    ``Box(-1, 1, (m,), float32)``, mapped to ``u = u_min + (a + 1) (u_max - u_min) / 2``
    with the env's power limits. An action outside ``[-1, 1]`` is clipped
    (``info["action_clipped"]`` is then True).

    ## Observation Space

    ``Box(low, high, (H p + n + 1,), float32)``: ``gymnasium.spaces.flatten`` of the
    env's Dict (keys sorted), each entry scaled and clipped to its bounds
    (``info["obs_clipped"]`` counts the clipped entries of the returned
    observation). ``loc``, ``unit`` and ``bound`` are the id's constants below.

    | Num              | Observation                               | Min    | Max   | Unit    |
    |------------------|-------------------------------------------|--------|-------|---------|
    | 0 .. Hp - 1      | forecast ``(S_hat - loc) / unit``, by row | -bound | bound | unit    |
    | Hp .. Hp + n - 1 | state ``x_t / unit``                      | -bound | bound | unit    |
    | Hp + n           | time ``t / T``                            | 0      | 1     | episode |

    ## Rewards

    ``reward_scale * r_t`` with the env's ``r_t = -(x_{t+1}' Q x_{t+1} + u_t' R u_t)``;
    ``info["stage_cost"]`` keeps the unscaled cost. Per id (``reward_scale = 1 / (T unit^2)``):

    | Id                                   | loc  | unit | bound | reward_scale      |
    |--------------------------------------|------|------|-------|-------------------|
    | ``BatteryAdv/BatteryStorage-v0``      | 20.0 | 10.0 | 10.0  | 1 / 12000 (8.3e-5)|
    | ``BatteryAdv/BatteryStorageARIMA-v0`` | 3.0  | 2.0  | 10.0  | 1 / 200 (5e-3)    |

    ``loc`` and ``unit`` are the centre and half-width of the id's registered
    power box ``[10, 30]`` and ``[1, 5]``: a demand inside the box reads in
    ``[-1, 1]``, like the action that meets it.

    Returns under the wrapper over 30 episodes (ARIMA: windows 1 .. 30; PJM:
    ``reset(seed=1 .. 30)``; random: ``a ~ U[-1, 1]``), from
    ``python -m battery_adv_env.bench.rl --returns``:

    | Id    | policy | mean   | median | min     | max   |
    |-------|--------|--------|--------|---------|-------|
    | PJM   | MPC    | -2.28  | -2.11  | -3.50   | -1.57 |
    | PJM   | random | -1477  | -1469  | -3161   | -50.1 |
    | ARIMA | MPC    | -416   | -4.22  | -11313  | -0.28 |
    | ARIMA | random | -1521  | -940   | -19037  | -8.03 |

    The scale makes the MPC's returns O(1); random actions drive the charge
    far from its set-point and cost 1e3 times more. ARIMA windows whose demand
    leaves the box ``[1, 5]`` cost up to 1e4 (scaled) whatever the controller
    does: no constant makes every ARIMA return O(1).

    Args:
        env: a `BatteryStorageEnv` (e.g. ``gymnasium.make(id)``) or a wrapper
            that keeps its Dict observation and Box action.
        loc, unit, bound, reward_scale: override the id's constants (needed, all
            four, for an env whose id has none).

    Raises:
        TypeError: if ``env`` is not a (wrapped) `BatteryStorageEnv` with its spaces.
        ValueError: if the env's id has no constants and they are not all
            given, a constant is not > 0 (``loc``: not finite), or the env has
            infinite power limits.

    Example:
        >>> import gymnasium as gym
        >>> import battery_adv_env.envs
        >>> from battery_adv_env.wrappers import RLReady
        >>> env = RLReady(gym.make("BatteryAdv/BatteryStorageARIMA-v0"))
        >>> env.observation_space.shape, env.action_space
        ((52,), Box(-1.0, 1.0, (1,), float32))
        >>> obs, info = env.reset(seed=0, options={"window": 1})
        >>> obs.dtype, obs[-2:].tolist()  # state x0 = 1 in units of 2, time 0 / 50
        (dtype('float32'), [0.5, 0.0])
        >>> obs, reward, terminated, truncated, info = env.step(np.array([1.0], np.float32))
        >>> info["action"].tolist(), reward == -info["stage_cost"] / 200
        ([5.0], True)
    """

    def __init__(
        self,
        env: gym.Env,
        *,
        loc: float | None = None,
        unit: float | None = None,
        bound: float | None = None,
        reward_scale: float | None = None,
    ) -> None:
        gym.utils.RecordConstructorArgs.__init__(
            self, loc=loc, unit=unit, bound=bound, reward_scale=reward_scale
        )
        base = _battery_env(env)
        constants = _constants(
            env, {"loc": loc, "unit": unit, "bound": bound, "reward_scale": reward_scale}
        )
        super().__init__(env)
        self.constants = constants
        self.scaling = ObservationScaling(
            env.observation_space, loc=constants.loc, unit=constants.unit, bound=constants.bound
        )
        self.reward_scale = constants.reward_scale
        self.u_min = np.array(base.u_min, dtype=np.float64)
        self.u_max = np.array(base.u_max, dtype=np.float64)
        m = self.u_min.shape[0]
        self.action_space = spaces.Box(-1.0, 1.0, shape=(m,), dtype=np.float32)
        self.observation_space = self.scaling.observation_space()

    @property
    def unwrapped(self) -> RLReady:
        """The RL-ready env itself: the base of the standard (not the raw battery env).

        Code that checks or trains on the standard sees this env as the innermost
        one (so ``gymnasium.utils.env_checker.check_env`` checks the standard and
        has no wrapper to warn about). The battery env is `battery`; its public
        attributes read through, so ``env.unwrapped.system`` keeps working.
        """
        return self

    @property
    def spec(self) -> Any:
        """The spec ``gymnasium.make`` gave this env (an RL id's), else the wrapped env's."""
        own = self.__dict__.get("_own_spec")
        return own if own is not None else super().spec

    @spec.setter
    def spec(self, value: Any) -> None:
        # ``gymnasium.make`` sets ``env.unwrapped.spec``, and the standard is its own ``unwrapped``
        self.__dict__["_own_spec"] = value

    @property
    def battery(self) -> BatteryStorageEnv:
        """The wrapped `BatteryStorageEnv` (``self.env.unwrapped``)."""
        return cast(BatteryStorageEnv, self.env.unwrapped)

    # read-only on purpose where gymnasium's Env has a writeable attribute
    @property
    def _np_random(self) -> np.random.Generator | None:  # type: ignore[override]
        """The battery env's generator (what seeding checks read through ``unwrapped``)."""
        return self.env.unwrapped._np_random

    def __getattr__(self, name: str) -> Any:
        """Read a public attribute of the battery env (``system``, ``forecast``, ...)."""
        if name.startswith("_") or name == "env":
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")
        return getattr(self.env.unwrapped, name)

    def to_power(self, action: Any) -> tuple[np.ndarray, bool]:
        """Return ``u`` in ``[u_min, u_max]`` for an action in ``[-1, 1]^m`` and whether it clipped.

        Raises:
            ValueError: if ``action`` has the wrong size or a non-finite entry.
        """
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.shape != self.u_min.shape or not np.all(np.isfinite(a)):
            raise ValueError(
                f"`action` must be {self.u_min.shape[0]} finite number(s) in [-1, 1], "
                f"got {np.asarray(action).tolist()!r}"
            )
        clipped = np.clip(a, -1.0, 1.0)
        u = self.u_min + 0.5 * (clipped + 1.0) * (self.u_max - self.u_min)
        return u, bool(np.any(clipped != a))

    def observation(self, observation: Mapping[str, Any]) -> tuple[np.ndarray, int]:
        """Return the flat float32 observation of the env's Dict one and its clipped-entry count."""
        flat = self.scaling.flatten(observation)
        return self.scaling.scale(flat)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset the env; ``info["obs_clipped"]`` counts the clipped observation entries."""
        obs, info = self.env.reset(seed=seed, options=options)
        flat, n_clipped = self.observation(obs)
        info["obs_clipped"] = n_clipped
        return flat, info

    def step(self, action: Any) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        """Step the env with the mapped power; scale the reward, flatten the observation."""
        u, clipped = self.to_power(action)
        obs, reward, terminated, truncated, info = self.env.step(u)
        flat, n_clipped = self.observation(obs)
        info["obs_clipped"] = n_clipped
        info["action_clipped"] = bool(clipped or info.get("action_clipped", False))
        return flat, self.reward_scale * float(reward), terminated, truncated, info


def make_rl_ready_env(standard: str, **kwargs: Any) -> RLReady:
    """The RL ids' entry point: a `BatteryStorageEnv` under `RLReady` (``standard``'s constants).

    ``gymnasium.make("BatteryAdv/BatteryStorage-RL-v0")`` calls it with the base
    id's keyword arguments (and the caller's overrides), so every outer wrapper
    (SB3's ``Monitor``, ``RecordEpisodeStatistics``) sees the standard's O(1) rewards.

    Args:
        standard: the base id whose `RLReadyConstants` apply (``"BatteryAdv/BatteryStorage-v0"``).
        **kwargs: `BatteryStorageEnv`'s keyword arguments.

    Raises:
        ValueError: if ``standard`` has no constants.

    Example:
        >>> import gymnasium as gym
        >>> import battery_adv_env.envs
        >>> env = gym.make("BatteryAdv/BatteryStorageARIMA-RL-v0")
        >>> env.observation_space.shape, env.unwrapped.reward_scale
        ((52,), 0.005)
    """
    constants = _standard(standard)
    return RLReady(BatteryStorageEnv(**kwargs), **vars(constants))


def make_rl_ready_vector_env(num_envs: int, standard: str, **kwargs: Any) -> RLReadyVector:
    """The vector entry point of the RL ids: `BatteryStorageVectorEnv` under `RLReadyVector`.

    ``gymnasium.make_vec("BatteryAdv/BatteryStorage-RL-v0", num_envs=N)`` calls it:
    the N batteries step as arrays, with the standard applied to the batch.

    Example:
        >>> import gymnasium as gym
        >>> import battery_adv_env.envs
        >>> envs = gym.make_vec("BatteryAdv/BatteryStorageARIMA-RL-v0", num_envs=4)
        >>> type(envs).__name__, envs.observation_space.shape, envs.action_space.shape
        ('RLReadyVector', (4, 52), (4, 1))
    """
    from battery_adv_env.envs.vector import BatteryStorageVectorEnv

    constants = _standard(standard)
    return RLReadyVector(BatteryStorageVectorEnv(num_envs, **kwargs), **vars(constants))


def _standard(standard: str) -> RLReadyConstants:
    known = RL_READY_CONSTANTS.get(standard)
    if known is None:
        ids = ", ".join(repr(i) for i in RL_READY_CONSTANTS)
        raise ValueError(f"`standard` must be one of {ids}, got {standard!r}")
    return known


class RLReadyVector(gym.vector.VectorWrapper):
    """`RLReady` on a `BatteryStorageVectorEnv`: the same standard, applied to the batch.

    Env ``i`` of ``RLReadyVector(BatteryStorageVectorEnv(N, **kw), **constants)``
    gives what ``RLReady(BatteryStorageEnv(**kw), **constants)`` gives in a
    ``SyncVectorEnv`` of N such envs (the tests hold them equal over autoresets):
    float32 actions in ``[-1, 1]^m`` mapped to the power box, one flat float32
    observation per env, rewards times ``reward_scale``, and the infos
    ``obs_clipped`` / ``action_clipped``.

    Args:
        env: a `BatteryStorageVectorEnv` with finite power limits.
        loc, unit, bound, reward_scale: the standard's constants (`RLReadyConstants`).

    Raises:
        TypeError: if ``env`` is not a `BatteryStorageVectorEnv`.
        ValueError: on a bad constant or infinite power limits.
    """

    def __init__(
        self, env: gym.vector.VectorEnv, *, loc: float, unit: float, bound: float,
        reward_scale: float,
    ) -> None:  # fmt: skip
        from battery_adv_env.envs.vector import BatteryStorageVectorEnv

        if not isinstance(env, BatteryStorageVectorEnv):
            raise TypeError(f"`env` must be a BatteryStorageVectorEnv, got {type(env).__name__}")
        constants = RLReadyConstants(loc, unit, bound, reward_scale)
        super().__init__(env)
        u_min = np.asarray(env.u_min, dtype=np.float64).reshape(-1)
        u_max = np.asarray(env.u_max, dtype=np.float64).reshape(-1)
        if not (np.all(np.isfinite(u_min)) and np.all(np.isfinite(u_max))):
            raise ValueError(
                "`env` must have finite power limits u_min and u_max, "
                f"got {u_min.tolist()} and {u_max.tolist()}"
            )
        self.constants = constants
        self.u_min, self.u_max = u_min, u_max
        self.reward_scale = constants.reward_scale
        self.scaling = ObservationScaling(
            env.single_observation_space, loc=loc, unit=unit, bound=bound
        )
        from gymnasium.vector.utils import batch_space

        self.single_observation_space = self.scaling.observation_space()
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=u_min.shape, dtype=np.float32)
        self.action_space = batch_space(self.single_action_space, self.num_envs)

    def _flat(self, obs: Mapping[str, Any], infos: dict[str, Any]) -> np.ndarray:
        """The batch's flat float32 observations; ``infos["obs_clipped"]`` per env."""
        out, clipped = self.scaling.scale(self.scaling.flatten(obs, batch=self.num_envs))
        infos["obs_clipped"] = clipped
        infos["_obs_clipped"] = np.ones(self.num_envs, dtype=np.bool_)
        return out

    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset the envs; ``info["obs_clipped"]`` counts each env's clipped observation entries."""
        obs, infos = self.env.reset(seed=seed, options=options)  # type: ignore[arg-type]  # seed lists: BatteryStorageVectorEnv takes them
        return self._flat(obs, infos), infos

    def step(
        self, actions: Any
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step with the mapped powers; scale the rewards, flatten the observations."""
        N, m = self.num_envs, self.u_min.shape[0]
        a = np.asarray(actions, dtype=np.float64).reshape(N, m)
        clipped = np.clip(a, -1.0, 1.0)
        u = self.u_min + 0.5 * (clipped + 1.0) * (self.u_max - self.u_min)
        obs, rewards, terminations, truncations, infos = self.env.step(u)
        theirs = infos.get("action_clipped")
        if theirs is not None:  # the envs stepped (not reset) this step, as their info masks
            stepped = infos["_action_clipped"]
            mine = (clipped != a).any(axis=1) & stepped
            infos["action_clipped"] = np.asarray(theirs, dtype=np.bool_) | mine
        return self._flat(obs, infos), self.reward_scale * rewards, terminations, truncations, infos

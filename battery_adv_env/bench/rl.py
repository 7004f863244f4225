"""What the README's SB3 script reaches: PPO on `RLReady` in 5 minutes, against the MPC.

`bench_rl_ready` trains ``stable_baselines3.PPO("MlpPolicy")`` the way
``examples/ppo_rl_ready.py`` does: `ZOO_PPO` (rl-baselines3-zoo's PPO entry for
CartPole-v1, with its ``n_envs: 8``) on ``make_vec_env(env_id, n_envs=8,
vec_env_cls=SubprocVecEnv, wrapper_class=RLReady)`` with ``torch.set_num_threads(1)``,
for `TIMESTEPS` steps (100k, under 5 minutes on 2 cores) or until a
wall-time budget runs out, whichever comes first. It then runs the
deterministic policy and the env's MPC (``MPCController(system, H,
u_min=..., u_max=...)`` on the unwrapped observation) on held-out windows and
reports the ratio of their mean episode costs ``J`` (Eq. (2)). ARIMA windows
1 .. 30 are the held-out seeds (training draws fresh seeds from
``[0, 2**32)``, so it meets one of them with probability below 1e-4); PJM
windows come from ``reset(seed=s)`` and may overlap the training data.

Not a timed test and not run by ``battery-adv bench`` by default: it uses both
cores for the whole budget. Run ``python -m battery_adv_env.bench.rl`` (add
``--returns`` for the returns of the MPC and random policies under `RLReady`).
Needs the "rl" extra (torch and SB3).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from agents.controller.ppo_defaults import ZOO_N_ENVS, ZOO_PPO
from battery_adv_env._validation import check_nonnegative, check_positive_int
from battery_adv_env.wrappers.rl_ready import RLReady

__all__ = [
    "PENDULUM_PPO",
    "TIMESTEPS",
    "bench_rl_ready",
    "compare_to_mpc",
    "episode_cost",
    "policy_returns",
    "train_ppo",
]

ARIMA_ID = "BatteryAdv/BatteryStorageARIMA-v0"


#: rl-baselines3-zoo's PPO hyperparameters for Pendulum-v1 (the previous README
#: script's; the zoo runs them with ``n_envs: 4``).
PENDULUM_PPO: dict[str, Any] = {
    "n_steps": 1024,
    "gae_lambda": 0.95,
    "gamma": 0.9,
    "n_epochs": 10,
    "ent_coef": 0.0,
    "learning_rate": 1e-3,
    "clip_range": 0.2,
    "use_sde": True,
    "sde_sample_freq": 4,
}
#: PPO steps of the README script: `ZOO_PPO` with 8 envs takes 260-290 s for them
#: on 2 cores shared with other jobs (load 5-6), so less on 2 idle cores.
TIMESTEPS = 100_000


def _hyperparams(hyperparams: str | Mapping[str, Any]) -> dict[str, Any]:
    """Return PPO's keyword arguments for "zoo", "pendulum", "default" or a dict.

    Example:
        >>> _hyperparams("zoo")["learning_rate"](0.5)
        0.0005
    """
    if isinstance(hyperparams, Mapping):
        return dict(hyperparams)
    named = {"zoo": ZOO_PPO, "pendulum": PENDULUM_PPO, "default": {}}
    if isinstance(hyperparams, str) and hyperparams in named:
        return dict(named[hyperparams])
    raise ValueError(
        "`hyperparams` must be 'zoo', 'pendulum', 'default' or a dict of PPO arguments, "
        f"got {hyperparams!r}"
    )


def train_ppo(
    env_id: str = ARIMA_ID,
    *,
    timesteps: int = TIMESTEPS,
    seconds: float = 300.0,
    seed: int = 0,
    n_envs: int = ZOO_N_ENVS,
    hyperparams: str | Mapping[str, Any] = "zoo",
) -> Any:
    """Train PPO on ``RLReady(gymnasium.make(env_id))`` for ``timesteps`` steps or ``seconds``.

    Args:
        env_id: a battery id.
        timesteps: ``total_timesteps`` of ``model.learn`` (>= 1; the schedules
            of `ZOO_PPO` decay over it).
        seconds: the wall-time budget (>= 0); training stops at the first step
            after it even if ``timesteps`` are not reached.
        seed: seeds PPO and the vectorised envs.
        n_envs: environments in a `SubprocVecEnv`.
        hyperparams: "zoo" (`ZOO_PPO`), "pendulum" (`PENDULUM_PPO`), "default"
            (SB3's) or a dict of PPO arguments.

    Returns:
        The trained ``PPO`` model; ``model.num_timesteps`` counts the steps taken.

    Raises:
        ValueError: on ``timesteps < 1``, a negative ``seconds``, ``n_envs < 1``
            or unknown ``hyperparams``.
    """
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    timesteps = check_positive_int(timesteps, "timesteps")
    seconds = check_nonnegative(seconds, "seconds")
    n_envs = check_positive_int(n_envs, "n_envs")
    params = _hyperparams(hyperparams)

    class _Budget(BaseCallback):
        def _on_training_start(self) -> None:
            self.deadline = time.perf_counter() + seconds

        def _on_step(self) -> bool:
            return time.perf_counter() < self.deadline

    torch.set_num_threads(1)
    venv = make_vec_env(
        env_id, n_envs=n_envs, seed=seed, vec_env_cls=SubprocVecEnv, wrapper_class=RLReady
    )
    try:
        model = PPO("MlpPolicy", venv, seed=seed, verbose=0, **params)
        model.learn(total_timesteps=timesteps, callback=_Budget())
    finally:
        venv.close()
    return model


def episode_cost(env: gym.Env, act: Any, window: int | None, seed: int) -> float:
    """Return ``J = x_0' Q x_0 + sum_t stage cost`` of one episode of ``act(obs)`` on ``env``.

    Args:
        env: the env the policy reads (``RLReady`` or the raw battery env).
        act: maps an observation of ``env`` to its action.
        window: ``options["window"]`` (an ARIMA seed) or None.
        seed: the reset seed.

    Example:
        >>> env = RLReady(gym.make(ARIMA_ID))
        >>> always_u_min = lambda obs: np.array([-1.0], np.float32)
        >>> round(episode_cost(env, always_u_min, window=1, seed=0), 1)
        9049.5
    """
    options = None if window is None else {"window": window}
    obs, _ = env.reset(seed=seed, options=options)
    base: Any = env.unwrapped  # RLReady reads the battery env's attributes through
    x0 = base.states[0]
    cost = float(x0 @ base.system.Q @ x0)
    done = False
    while not done:
        obs, _, terminated, truncated, info = env.step(act(obs))
        cost += info["stage_cost"]
        done = terminated or truncated
    return cost


def _windows(env_id: str, seeds: Sequence[int]) -> list[tuple[int | None, int]]:
    """(window, reset seed) of each held-out episode."""
    if env_id == ARIMA_ID:
        return [(int(s), 0) for s in seeds]
    return [(None, int(s)) for s in seeds]


def _mpc(env: gym.Env) -> Any:
    from battery_adv_env.control import MPCConstraints, MPCController

    base: Any = env.unwrapped  # RLReady reads the battery env's attributes through
    return MPCController(
        base.system,
        base.forecast_horizon,
        constraints=MPCConstraints(u_min=base.u_min, u_max=base.u_max),
    )


def compare_to_mpc(model: Any, env_id: str, seeds: Sequence[int]) -> dict[str, Any]:
    """Return the held-out episode costs of ``model`` (on `RLReady`) and of the env's MPC.

    Returns:
        {"seeds", "ppo_costs", "mpc_costs", "ppo_mean_cost", "mpc_mean_cost",
        "mean_cost_ratio" (ratio of the means), "median_ratio" (median of the
        per-seed ratios), "u_min_seeds" (episodes whose every action is u_min)}.
    """
    rl_env = RLReady(gym.make(env_id))
    raw = gym.make(env_id)
    mpc = _mpc(raw)

    def policy(obs: np.ndarray) -> np.ndarray:
        return model.predict(obs, deterministic=True)[0]

    ppo, ref, at_min = [], [], 0
    for window, seed in _windows(env_id, seeds):
        ppo.append(episode_cost(rl_env, policy, window, seed))
        at_min += int(np.all(rl_env.unwrapped.actions <= rl_env.u_min + 1e-9))
        ref.append(episode_cost(raw, mpc.act, window, seed))
    ppo_a, ref_a = np.asarray(ppo), np.asarray(ref)
    return {
        "seeds": [int(s) for s in seeds],
        "ppo_costs": ppo,
        "mpc_costs": ref,
        "ppo_mean_cost": float(ppo_a.mean()),
        "mpc_mean_cost": float(ref_a.mean()),
        "mean_cost_ratio": float(ppo_a.mean() / ref_a.mean()),
        "median_ratio": float(np.median(ppo_a / ref_a)),
        "u_min_seeds": at_min,
    }


def policy_returns(env_id: str, seeds: Sequence[int] = range(1, 31)) -> dict[str, dict[str, float]]:
    """Return the returns under `RLReady` of the MPC and of uniform random actions.

    The random policy draws ``a ~ U[-1, 1]`` from ``np.random.default_rng(seed)``.

    Returns:
        {"mpc": {...}, "random": {...}}, each with "mean", "median", "min", "max".
    """
    env = RLReady(gym.make(env_id))
    mpc = _mpc(env)
    out: dict[str, dict[str, float]] = {}
    for name in ("mpc", "random"):
        returns = []
        for window, seed in _windows(env_id, seeds):
            rng = np.random.default_rng(seed if window is None else window)
            env.reset(seed=seed, options=None if window is None else {"window": window})
            total, done = 0.0, False
            while not done:
                if name == "mpc":
                    base = env.unwrapped
                    raw_obs = {
                        "state": base.states[-1],
                        "forecast": base.forecast,
                        "time": np.array([base.time]),
                    }
                    u = mpc.act(raw_obs)
                    action = 2.0 * (u - env.u_min) / (env.u_max - env.u_min) - 1.0
                else:
                    action = rng.uniform(-1.0, 1.0, env.action_space.shape)
                _, reward, terminated, truncated, _ = env.step(action)
                total += float(reward)
                done = terminated or truncated
            returns.append(total)
        r = np.asarray(returns)
        out[name] = {
            "mean": float(r.mean()),
            "median": float(np.median(r)),
            "min": float(r.min()),
            "max": float(r.max()),
        }
    return out


def bench_rl_ready(
    repeats: int = 1,
    *,
    timesteps: int = TIMESTEPS,
    seconds: float = 300.0,
    env_id: str = ARIMA_ID,
    hyperparams: str | Mapping[str, Any] = "zoo",
    n_envs: int = ZOO_N_ENVS,
    seeds: Sequence[int] = range(1, 31),
) -> list[dict[str, Any]]:
    """Train PPO on `RLReady` (``repeats`` runs, seeds 0, 1, ...); compare each to the MPC.

    Args:
        repeats: training runs (each with its own seed).
        timesteps: the steps of each run (see `train_ppo`).
        seconds: the wall-time budget of each training run.
        env_id: a battery id.
        hyperparams: "zoo" (the README script's, default), "pendulum",
            "default" (SB3's) or a dict (see `train_ppo`).
        n_envs: environments in the `SubprocVecEnv`.
        seeds: the held-out windows.

    Returns:
        One row per run: "name", "ours_ms" (PPO's mean cost ``J``, not a time),
        "reference" ("MPC"), "reference_ms" (the MPC's mean cost) and the
        details of `compare_to_mpc` plus "timesteps" and "train_seconds".
    """
    rows = []
    for run in range(check_positive_int(repeats, "repeats")):
        start = time.perf_counter()
        model = train_ppo(
            env_id,
            timesteps=timesteps,
            seconds=seconds,
            seed=run,
            n_envs=n_envs,
            hyperparams=hyperparams,
        )
        train_seconds = time.perf_counter() - start
        res = compare_to_mpc(model, env_id, seeds)
        label = hyperparams if isinstance(hyperparams, str) else "custom"
        rows.append(
            {
                "name": f"PPO ({label}) on RLReady {env_id}, {seconds:.0f} s: mean cost J",
                "ours_ms": res["ppo_mean_cost"],
                "reference": "MPC mean cost J",
                "reference_ms": res["mpc_mean_cost"],
                "timesteps": int(model.num_timesteps),
                "train_seconds": train_seconds,
                **res,
            }
        )
    return rows


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``python -m battery_adv_env.bench.rl [--env-id ID] [--timesteps N] [--seconds S] ...``.

    Prints the rows of `bench_rl_ready` (or `policy_returns` of every id) as JSON.
    """
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--timesteps", type=int, default=TIMESTEPS)
    parser.add_argument("--seconds", type=float, default=300.0)
    parser.add_argument("--env-id", default=ARIMA_ID)
    parser.add_argument(
        "--hyperparams", choices=("zoo", "pendulum", "default"), default="zoo",
        help="zoo: rl-baselines3-zoo's CartPole-v1 PPO entry (the README script's)",
    )  # fmt: skip
    parser.add_argument("--defaults", action="store_true", help="same as --hyperparams default")
    parser.add_argument("--n-envs", type=int, default=ZOO_N_ENVS)
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--returns", action="store_true", help="only the MPC/random returns")
    args = parser.parse_args(argv)
    if args.returns:
        from battery_adv_env.envs import ENV_IDS

        sys.stdout.write(json.dumps({i: policy_returns(i) for i in ENV_IDS}, indent=2) + "\n")
        return 0
    rows = bench_rl_ready(
        args.repeats,
        timesteps=args.timesteps,
        seconds=args.seconds,
        env_id=args.env_id,
        hyperparams="default" if args.defaults else args.hyperparams,
        n_envs=args.n_envs,
    )
    sys.stdout.write(json.dumps(rows, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

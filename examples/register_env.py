"""Use a registered battery id in RL code: check it, roll out a policy, compare with the MPC.

What RL code does with any Gymnasium env, on this package's ids: ``gym.make``
the id (importing the package registers it), wrap it with `RLReady` (float32
actions in [-1, 1], a flat bounded float32 observation, O(1) rewards), run
Gymnasium's env checker, then play a seeded random policy. The same episodes
driven by the env's own MPC (on the raw env, whose observation is the forecast
window) give the cost a learned policy should approach.

    python examples/register_env.py --env-id BatteryAdv/BatteryStorage-v0 --episodes 10
"""

from __future__ import annotations

import argparse
import dataclasses
from dataclasses import dataclass

#: Small arguments: the docs build and tests/test_examples.py run the script with them.
QUICK = ["--episodes", "2"]


@dataclass
class Args:
    env_id: str = "BatteryAdv/BatteryStorageARIMA-v0"
    """a registered battery id (BatteryAdv/BatteryStorage-v0 needs the PJM data)"""
    episodes: int = 5
    """episodes per policy, reset with seeds 0, 1, ..."""
    seed: int = 0
    """seed of the random policy"""


def parse(argv: list[str] | None = None) -> Args:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    for f in dataclasses.fields(Args):
        parser.add_argument(
            f"--{f.name.replace('_', '-')}", type=type(f.default), default=f.default
        )
    return Args(**vars(parser.parse_args(argv)))


def rollout(env, policy, seed: int) -> tuple[float, float]:
    """Play one episode; returns (return, cost J of the real demand: the sum of the stage costs)."""
    obs, info = env.reset(seed=seed)
    total, cost, done = 0.0, 0.0, False
    while not done:
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        total += float(reward)
        cost += float(info["stage_cost"])
        done = terminated or truncated
    return total, cost


def main(args: Args) -> dict:
    import gymnasium as gym
    import numpy as np
    from gymnasium.utils.env_checker import check_env

    from battery_adv_env.control import MPCConstraints, MPCController
    from battery_adv_env.wrappers import RLReady

    env = RLReady(gym.make(args.env_id))  # what an RL library trains on
    check_env(env.unwrapped, skip_render_check=True)  # the checker passes without a warning
    print(f"{args.env_id}: action {env.action_space}, observation {env.observation_space.shape}")

    env.action_space.seed(args.seed)
    random = [rollout(env, lambda obs: env.action_space.sample(), s) for s in range(args.episodes)]

    raw = gym.make(args.env_id)  # the MPC plans on the forecast window of the raw observation
    base = raw.unwrapped
    mpc = MPCController(
        base.system,
        base.forecast_horizon,
        constraints=MPCConstraints(u_min=base.u_min, u_max=base.u_max),
    )
    planned = [rollout(raw, mpc.act, s) for s in range(args.episodes)]

    costs = {"random": [c for _, c in random], "mpc": [c for _, c in planned]}
    print(f"RLReady returns of the random policy: {np.round([r for r, _ in random], 3).tolist()}")
    for name, values in costs.items():
        print(f"{name:>6}: mean cost J over {args.episodes} episodes {np.mean(values):.4g}")
    return costs


if __name__ == "__main__":
    main(parse())

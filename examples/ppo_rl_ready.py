"""Train SB3's PPO on a battery id in the RL-ready standard, then evaluate it against the MPC.

The newcomer's script of the README: `battery_adv_env.wrappers.RLReady` makes
the registered env what SB3 expects (a float32 action in [-1, 1], a flat
bounded float32 observation, O(1) returns), so PPO runs unchanged, with the
hyperparameters rl-baselines3-zoo publishes for CartPole-v1 (``hyperparams/
ppo.yml``: its ``n_envs: 8``, ``lin_`` = linear decay to 0; ``--defaults``
for SB3's own defaults). 100k steps take under 5 minutes on 2 cores.
The evaluation compares the deterministic policy with the env's MPC on the
held-out ARIMA seeds 1 .. 30 (training draws fresh seeds from [0, 2**32);
for PJM, ``reset(seed=1 .. 30)``, windows that may overlap the training data).
``python -m battery_adv_env.bench.rl`` runs the same with a wall-time budget.

    python examples/ppo_rl_ready.py --env-id BatteryAdv/BatteryStorage-v0
"""

from __future__ import annotations

import argparse
import dataclasses
from dataclasses import dataclass

#: Small arguments: the docs build and tests/test_examples.py run the script with them.
QUICK = ["--timesteps", "256", "--n-envs", "2", "--eval-seeds", "2"]


@dataclass
class Args:
    env_id: str = "BatteryAdv/BatteryStorageARIMA-v0"
    """a registered battery id"""
    timesteps: int = 100_000
    """environment steps of PPO"""
    defaults: bool = False
    """SB3's default PPO hyperparameters instead of the zoo's CartPole-v1 ones"""
    seed: int = 0
    """seed of PPO and the training envs"""
    n_envs: int = 8
    """training envs, one process each (the zoo's 8)"""
    eval_seeds: int = 30
    """held-out evaluation episodes, seeds 1 .. eval_seeds"""


def main(args: Args) -> None:
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    from battery_adv_env.bench.rl import compare_to_mpc
    from battery_adv_env.wrappers import RLReady

    torch.set_num_threads(1)
    venv = make_vec_env(args.env_id, n_envs=args.n_envs, seed=args.seed, vec_env_cls=SubprocVecEnv,
                        wrapper_class=RLReady)  # fmt: skip
    zoo = dict(n_steps=32, batch_size=256, gae_lambda=0.8, gamma=0.98, n_epochs=20, ent_coef=0.0,
               learning_rate=lambda p: 1e-3 * p, clip_range=lambda p: 0.2 * p)  # fmt: skip
    model = PPO("MlpPolicy", venv, seed=args.seed, **({} if args.defaults else zoo))
    model.learn(total_timesteps=args.timesteps)
    venv.close()

    # evaluation on held-out seeds, against the env's MPC (the library's own comparison)
    res = compare_to_mpc(model, args.env_id, seeds=range(1, args.eval_seeds + 1))
    print(
        f"mean cost J over seeds 1..{args.eval_seeds}: PPO {res['ppo_mean_cost']:.4g}, "
        f"MPC {res['mpc_mean_cost']:.4g}, ratio {res['mean_cost_ratio']:.3f}"
    )


def parse(argv: list[str] | None = None) -> Args:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    for f in dataclasses.fields(Args):
        flag = f"--{f.name.replace('_', '-')}"
        if isinstance(f.default, bool):
            parser.add_argument(flag, action="store_true")
        else:
            parser.add_argument(flag, type=type(f.default), default=f.default)
    return Args(**vars(parser.parse_args(argv)))


if __name__ == "__main__":
    main(parse())

"""Train a learned forecast adversary (tiny by default) and score it against Theorem 1's optimum.

The attacker's MDP is the registered id ``BatteryAdv/AdversaryARIMA-OneShot-v0``
(the paper's open loop: one tampered forecast per episode against the LQR).
`agents.train_adversary` trains PPO on it; the model is then an ordinary attack
(`agents.LearnedAttack`), scored here on held-out ARIMA series against the exact
optimum (`CostAttack`, Theorem 1) and a random direction of the same size. A
few hundred steps only show the mechanics; about 120,000 reach 95 % of the
optimum (the learned-adversary results page).

    python examples/learned_adversary.py --timesteps 120000 --out runs/arima

SB3 model files are pickles: load only models you trained.
"""

from __future__ import annotations

import argparse
import dataclasses
from dataclasses import dataclass

#: Small arguments: the docs build and tests/test_examples.py run the script with them.
QUICK = ["--timesteps", "256", "--series", "3"]


@dataclass
class Args:
    timesteps: int = 2048
    """PPO's environment steps"""
    delta: float = 1.0
    """the l2 budget"""
    series: int = 10
    """held-out ARIMA series scored (seeds 1, 2, ...)"""
    seed: int = 0
    """seed of PPO, its envs and the random attack"""
    out: str = "runs/learned_adversary"
    """run directory (model.zip, model.json, learning_curve.png)"""


def parse(argv: list[str] | None = None) -> Args:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    for f in dataclasses.fields(Args):
        parser.add_argument(
            f"--{f.name.replace('_', '-')}", type=type(f.default), default=f.default
        )
    return Args(**vars(parser.parse_args(argv)))


def main(args: Args) -> dict:
    import numpy as np
    import torch

    from agents import LearnedAttack, train_adversary
    from battery_adv_env import InputDrivenSystem
    from battery_adv_env.attacks import CostAttack, RandomAttack
    from battery_adv_env.control import LQRController
    from battery_adv_env.data import arima_series

    torch.set_num_threads(1)
    run = train_adversary(
        "BatteryAdv/AdversaryARIMA-OneShot-v0",
        timesteps=args.timesteps,
        out=args.out,
        delta=args.delta,
        seed=args.seed,
        eval_freq=max(args.timesteps // 2, 1),
        n_eval_episodes=2,
        progress=False,
    )
    system = InputDrivenSystem.paper()
    attacks = {
        "learned": LearnedAttack(run.model_path, delta=args.delta),
        "optimum (Thm 1)": CostAttack(system, delta=args.delta),
        "random": RandomAttack(args.delta, seed=args.seed),
    }
    lqr = LQRController(system, 50)
    gains: dict[str, list[float]] = {name: [] for name in attacks}
    for seed in range(1, args.series + 1):
        S = arima_series(50, seed)
        clean = system.cost(lqr.plan(1.0, S).u, S, 1.0)
        for name, attack in attacks.items():
            tampered = attack.perturb(x0=1.0, forecast=S).forecast
            # the paper's Delta J: the plan made on the tampered forecast, paid on the real demand
            gains[name].append(system.cost(lqr.plan(1.0, tampered).u, S, 1.0) - clean)
    print(f"trained {args.timesteps} steps: {run.model_path}")
    print(f"mean cost increase Delta J over ARIMA seeds 1..{args.series} (delta = {args.delta}):")
    for name, values in gains.items():
        print(f"  {name:>16}: {np.mean(values):10.2f}")
    share = np.mean(gains["learned"]) / np.mean(gains["optimum (Thm 1)"])
    print(f"learned / optimum: {100 * share:.1f} %")
    return {"share": float(share)}


if __name__ == "__main__":
    main(parse())

"""Train an RL battery controller and measure how the forecast attacks transfer to it.

CleanRL-style: the settings are the fields of `Args` (numbers are checked
when parsed); the work is done by `agents.controller.transfer.report_controller`
(``train_controller``, then ``transfer_table``), the same code as
``battery-adv train-controller --report``.

    python examples/rl_victim.py --timesteps 250000 --out results/rl_victim

SB3 model files are pickles: pass --model only for a model you trained.
"""

from __future__ import annotations

import argparse
import dataclasses
from dataclasses import dataclass

from battery_adv_env._validation import check_nonnegative_int, check_positive_int, flag_type

#: Parse-time checks of the numeric fields (argparse names the flag in its error).
CHECKS = {"timesteps": flag_type(check_positive_int), "seed": flag_type(check_nonnegative_int)}

#: Small arguments: the docs build and tests/test_examples.py run the script with them.
QUICK = ["--timesteps", "256", "--deltas", "1", "--out", "rl_victim"]


@dataclass
class Args:
    algo: str = "ppo"
    """ppo, sac or td3 (PPO trains fastest here)"""
    timesteps: int = 250_000
    """environment steps of the controller's training"""
    seed: int = 0
    """seed of the algorithm and the envs"""
    out: str = "results/rl_victim"
    """report directory (the run goes to OUT/controller)"""
    model: str | None = None
    """an already trained controller .zip to load instead of training"""
    deltas: tuple[float, ...] = (0.3, 1.0, 3.0)
    """the per-window attack budgets of the table"""


def parse(argv: list[str] | None = None) -> Args:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    for f in dataclasses.fields(Args):
        flag = "--" + f.name.replace("_", "-")
        if f.name == "deltas":
            parser.add_argument(flag, type=float, nargs="+", default=f.default)
        else:
            parser.add_argument(flag, type=CHECKS.get(f.name, str), default=f.default)
    return Args(**vars(parser.parse_args(argv)))


def main(args: Args) -> dict:
    import torch

    torch.set_num_threads(1)
    from agents.controller.transfer import report_controller

    report = report_controller(
        args.out,
        model=args.model,
        timesteps=args.timesteps,
        algo=args.algo,
        seed=args.seed,
        deltas=tuple(args.deltas),
    )
    print(report["markdown"])
    return report


if __name__ == "__main__":
    main(parse())

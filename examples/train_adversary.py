"""Train the learned forecast adversary, or regenerate the README's adversary table.

CleanRL-style: the settings are the fields of `Args` (numbers are checked
when parsed, as ``battery-adv`` does); the work is done by
`agents.adversary.train.train_adversary` / `agents.adversary.report.report_adversaries`, the
same code as ``battery-adv train-adversary``.

    python examples/train_adversary.py --timesteps 120000
    python examples/train_adversary.py --report --out results/adversary

SB3 model files are pickles: load only models you trained.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
from dataclasses import dataclass

from battery_adv_env._validation import (
    check_nonnegative,
    check_nonnegative_int,
    check_positive_int,
    flag_type,
)

#: Parse-time checks of the numeric fields (argparse names the flag in its error).
CHECKS = {
    "delta": flag_type(check_nonnegative, float),
    "timesteps": flag_type(check_positive_int),
    "seed": flag_type(check_nonnegative_int),
}


#: Small arguments: the docs build and tests/test_examples.py run the script with them.
QUICK = ["--timesteps", "256", "--out", "adversary"]


@dataclass
class Args:
    env_id: str = "BatteryAdv/AdversaryARIMA-OneShot-v0"
    """the adversary id (BatteryAdv/Adversary{ARIMA,PJM}-{OneShot,Sequential}-v0)"""
    algo: str = "ppo"
    """ppo, sac or td3"""
    delta: float | None = None
    """the budget (default: the id's)"""
    victim: str | None = None
    """lqr or mpc (default: the id's)"""
    target: str | None = None
    """cost, max_u, min_u or l1_u (default: the id's)"""
    timesteps: int = 120_000
    """environment steps"""
    seed: int = 0
    """seed of the algorithm and the envs"""
    out: str = "runs/adversary"
    """run directory (with --report: the report directory)"""
    data: str | None = os.environ.get("BATTERY_ADV_DATA")
    """PJM data directory"""
    report: bool = False
    """train every README setting (each with its own steps) and write the table and curves"""


def parse(argv: list[str] | None = None) -> Args:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    for f in dataclasses.fields(Args):
        flag = "--" + f.name.replace("_", "-")
        if f.type in (bool, "bool"):
            parser.add_argument(flag, action="store_true")
        else:
            parser.add_argument(flag, type=CHECKS.get(f.name, str), default=f.default)
    return Args(**vars(parser.parse_args(argv)))


def main(args: Args) -> dict:
    import torch

    torch.set_num_threads(1)
    from agents.adversary.report import report_adversaries
    from agents.adversary.train import train_adversary

    if args.report:
        report = report_adversaries(args.out, data_path=args.data, seed=args.seed, algo=args.algo)
        print(report["markdown"])
        return {"rows": report["rows"]}
    result = train_adversary(
        args.env_id,
        algo=args.algo,
        timesteps=args.timesteps,
        out=args.out,
        delta=args.delta,
        victim=args.victim,
        target=args.target,
        seed=args.seed,
        data_path=args.data,
    )
    print(json.dumps(result.metrics, indent=2))
    print(f"model: {result.model_path}\ncurve: {result.curve_path}")
    return result.metrics


if __name__ == "__main__":
    main(parse())

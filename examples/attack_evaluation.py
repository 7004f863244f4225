"""An attack-evaluation script: sweep attacks x budgets over a dataset, save the table and a figure.

The paper's open-loop protocol through `battery_adv_env.evaluation.evaluate`
(one plan per series on the tampered forecast, scored on the real series), its
statistics through ``summarize`` (ratio of means, bootstrap intervals, the
Wilcoxon test against Random), then the mean cost increase against the budget,
one line per attack. For the box MPC pass ``--controller mpc`` and attacks on
its constraints (``max_u``, ``l1_u``); every registered attack name works.

    python examples/attack_evaluation.py --dataset pjm --deltas 2 7 20
    python examples/attack_evaluation.py --controller mpc --attacks max_u l1_u random
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
from pathlib import Path

#: Small arguments: the docs build and tests/test_examples.py run the script with them.
QUICK = ["--deltas", "0.3", "1", "--series", "4", "--out", "attack_evaluation"]

#: The power box of each dataset's MPC (the paper's).
BOX = {"arima": {"u_min": 1.0, "u_max": 5.0}, "pjm": {"u_min": 10.0, "u_max": 30.0}}


@dataclass
class Args:
    dataset: str = "arima"
    """arima (the paper's 10 synthetic series) or pjm (10 AEP windows; needs the data)"""
    controller: str = "lqr"
    """the victim: lqr or mpc (with the dataset's power box)"""
    attacks: list[str] = field(default_factory=lambda: ["cost", "random"])
    """registered attack names"""
    deltas: list[float] = field(default_factory=lambda: [0.3, 1.0, 3.0])
    """the l2 budgets"""
    series: int = 10
    """how many of the dataset's series to attack"""
    out: str = "results/attack_evaluation"
    """directory for sweep.csv, summary.csv and cost_increase.png"""


def parse(argv: list[str] | None = None) -> Args:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", choices=sorted(BOX), default=Args.dataset)
    parser.add_argument("--controller", choices=["lqr", "mpc"], default=Args.controller)
    parser.add_argument("--attacks", nargs="+", default=["cost", "random"])
    parser.add_argument("--deltas", nargs="+", type=float, default=[0.3, 1.0, 3.0])
    parser.add_argument("--series", type=int, default=Args.series)
    parser.add_argument("--out", default=Args.out)
    return Args(**vars(parser.parse_args(argv)))


def main(args: Args) -> dict:
    import matplotlib.pyplot as plt

    from battery_adv_env.evaluation import evaluate, summarize
    from battery_adv_env.studies import paper_series

    series = paper_series(args.dataset).values[: args.series]  # shape (n, T)
    options = BOX[args.dataset] if args.controller == "mpc" else None
    frame = evaluate(
        series,
        attacks=args.attacks,
        deltas=args.deltas,
        controller=args.controller,
        controller_options=options,
    )
    summary = summarize(frame)
    summary = summary[summary["attack"] != "original"]  # the clean rows (ratio 1)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    frame.to_csv(out / "sweep.csv", index=False)
    summary.to_csv(out / "summary.csv", index=False)

    metric = "cost" if args.controller == "lqr" else "max_u"
    table = summary[
        ["attack", "delta", f"{metric}_ratio", f"{metric}_ratio_lo", f"{metric}_ratio_hi"]
    ]
    print(f"{args.dataset}, {args.controller}, {len(series)} series: {metric} attacked / clean")
    print(table.round(4).to_string(index=False))

    fig, ax = plt.subplots(figsize=(5, 3.2))
    for attack, rows in summary.groupby("attack"):
        ax.plot(rows["delta"], 100 * (rows[f"{metric}_ratio"] - 1), marker="o", label=attack)
    ax.set(xscale="log", xlabel="budget delta (l2)", ylabel=f"mean {metric} increase (%)")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "cost_increase.png", dpi=100)
    print(f"wrote {out}/sweep.csv, summary.csv, cost_increase.png")
    return {"rows": len(frame)}


if __name__ == "__main__":
    main(parse())

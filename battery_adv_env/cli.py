"""The ``battery-adv`` command line: ``demo``, ``bench``, ``data`` and the experiment commands."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence

__all__ = ["BENCH_MARKERS", "main"]

#: The README lines between which ``battery-adv bench --readme`` writes its table.
BENCH_MARKERS = ("<!-- bench:start -->", "<!-- bench:end -->")


def _cmd_demo(args: argparse.Namespace) -> int:
    from battery_adv_env.demo import run_demo

    for line in run_demo():
        print(line)
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    from battery_adv_env.bench import format_rows, run_benchmarks

    rows = run_benchmarks(only=args.only, repeats=args.repeats)
    text = json.dumps(rows, indent=2) if args.json else format_rows(rows)
    print(text)
    if args.readme:
        from battery_adv_env.evaluation.reproduce import update_readme

        update_readme(args.readme, format_rows(rows), markers=BENCH_MARKERS)
    return 0


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of ``battery-adv``."""
    parser = argparse.ArgumentParser(
        prog="battery-adv",
        description="Adversarial forecasts against model-based battery control.",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    demo = sub.add_parser("demo", help="one PJM and one ARIMA episode driven by the MPC")
    demo.set_defaults(func=_cmd_demo)

    bench = sub.add_parser("bench", help="benchmarks: our code next to the reference, medians")
    bench.add_argument("--only", default=None, help="run only benchmarks whose name contains this")
    bench.add_argument("--repeats", type=int, default=None, help="timed repeats per benchmark")
    bench.add_argument("--json", action="store_true", help="print the rows as JSON")
    bench.add_argument("--readme", default=None, help="also write the table into this README")
    bench.set_defaults(func=_cmd_bench)

    from agents.train import add_agent_commands
    from battery_adv_env.data.fetch import add_data_commands
    from battery_adv_env.evaluation.reproduce import add_experiment_commands

    add_data_commands(sub)
    add_experiment_commands(sub)
    add_agent_commands(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``battery-adv`` command line; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())

"""The ``battery-adv`` command line: ``demo``, ``bench``, ``data`` and the experiment commands.

Errors follow argparse: a bad flag, or any error a command meets, prints one
line ``battery-adv CMD: error: ...`` on stderr and exits with status 2; ``--debug``
(anywhere on the line) shows the traceback instead.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from typing import Any, NoReturn

from battery_adv_env._validation import check_positive_int, flag_type

__all__ = ["BENCH_MARKERS", "SOLVER_MARKERS", "main"]

#: The lines of a Markdown file (docs/guide/bench.md) between which ``bench --readme`` writes.
BENCH_MARKERS = ("<!-- bench:start -->", "<!-- bench:end -->")
#: The lines between which ``bench --solvers --readme`` writes (docs/guide/bench.md).
SOLVER_MARKERS = ("<!-- solvers:start -->", "<!-- solvers:end -->")


def _cmd_demo(args: argparse.Namespace) -> int:
    from battery_adv_env.cli.demo import run_demo

    for line in run_demo():
        print(line)
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    if args.only is not None and not args.only.strip():
        raise ValueError(f"--only must name part of a benchmark, got {args.only!r}")
    if args.readme:  # before the (long) run, not after it
        from battery_adv_env.studies.readme import check_readme

        check_readme(args.readme, SOLVER_MARKERS if args.solvers else BENCH_MARKERS)
    if args.solvers:
        return _bench_solvers(args)
    from battery_adv_env.bench import format_rows, run_benchmarks

    rows = run_benchmarks(only=args.only, repeats=args.repeats)
    text = json.dumps(rows, indent=2) if args.json else format_rows(rows)
    print(text)
    if args.readme:
        from battery_adv_env.studies.readme import update_readme

        update_readme(args.readme, format_rows(rows), markers=BENCH_MARKERS)
    return 0


def _bench_solvers(args: argparse.Namespace) -> int:
    """``bench --solvers``: the solver benchmark alone, its own table and README markers."""
    from battery_adv_env.bench.solvers.run import bench_solvers
    from battery_adv_env.bench.solvers.table import format_solver_table

    if args.only is not None:
        raise ValueError("`--only` cannot be combined with `--solvers` (it runs one benchmark)")
    rows = bench_solvers() if args.repeats is None else bench_solvers(repeats=args.repeats)
    table = format_solver_table(rows)
    print(json.dumps(rows, indent=2) if args.json else table)
    if args.readme:
        from battery_adv_env.studies.readme import update_readme

        update_readme(args.readme, table, markers=SOLVER_MARKERS)
    return 0


class _OneLineParser(argparse.ArgumentParser):
    """An `argparse.ArgumentParser` whose usage errors are one line on stderr (exit 2)."""

    def error(self, message: str) -> NoReturn:
        """Print ``PROG: error: MESSAGE (see --help)`` and exit with status 2."""
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of ``battery-adv``."""
    parser = _OneLineParser(
        prog="battery-adv",
        description="Adversarial forecasts against model-based battery control.",
    )
    parser.add_argument(
        "--debug", action="store_true", help="show the traceback of an error (any position)"
    )
    sub = parser.add_subparsers(dest="command", required=True)

    demo = sub.add_parser("demo", help="one PJM and one ARIMA episode driven by the MPC")
    demo.set_defaults(func=_cmd_demo)

    bench = sub.add_parser("bench", help="benchmarks: our code next to the reference, medians")
    bench.add_argument("--only", default=None, help="run only benchmarks whose name contains this")
    bench.add_argument(
        "--repeats",
        type=flag_type(check_positive_int),
        default=None,
        help="timed repeats per benchmark (>= 1)",
    )
    bench.add_argument("--json", action="store_true", help="print the rows as JSON")
    bench.add_argument(
        "--solvers",
        action="store_true",
        help="run only the solver benchmark (about 10 minutes): ours against DAQP, PIQP, ProxQP, "
        "OSQP, Clarabel and cvxpy on the same instances (the `bench` extra); --repeats: "
        "forecasts per row; --readme writes between <!-- solvers:start/end -->",
    )
    bench.add_argument(
        "--readme",
        default=None,
        help="also write the table between the markers of this Markdown file (docs/guide/bench.md)",
    )
    bench.set_defaults(func=_cmd_bench)

    from battery_adv_env.cli.agents import add_agent_commands
    from battery_adv_env.cli.experiments import add_experiment_commands
    from battery_adv_env.cli.robustness import add_robustness_command
    from battery_adv_env.data.fetch import add_data_commands

    add_data_commands(sub)
    add_experiment_commands(sub)
    policy_victims: Any  # the loader, or None without the rl extra
    try:
        from agents.controller.victims import policy_victims
    except ImportError:  # the rl extra is missing: --rl-model says so when used
        policy_victims = None
    add_robustness_command(sub, load_policies=policy_victims)
    add_agent_commands(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``battery-adv`` command line; returns the exit code.

    Exit status 0 on success, 2 on a bad flag or any error (one line on stderr),
    130 on Ctrl-C. With ``--debug`` the error's traceback is raised instead.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv
    argv = [a for a in argv if a != "--debug"]
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        sys.stderr.write("battery-adv: interrupted\n")
        return 130
    except Exception as exc:
        if debug:
            raise
        name = " ".join(str(a) for a in (parser.prog, getattr(args, "command", None)) if a)
        message = " ".join(str(exc).split()) or type(exc).__name__
        sys.stderr.write(f"{name}: error: {message} (--debug shows the traceback)\n")
        return 2


if __name__ == "__main__":
    sys.exit(main())

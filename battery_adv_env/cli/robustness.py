"""The ``battery-adv robustness`` command: the robustness report from the command line."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from battery_adv_env._validation import check_nonnegative_int, check_positive_int, flag_type

__all__ = ["add_robustness_command"]


def _cmd_robustness(args: argparse.Namespace) -> int:
    from pathlib import Path

    from battery_adv_env.studies.robustness.report import report_robustness, write_robustness
    from battery_adv_env.studies.robustness.settings import RobustnessSettings

    if args.readme:  # before the run, not after it
        from battery_adv_env.studies.readme import check_readme
        from battery_adv_env.studies.robustness.summary import SUMMARY_MARKERS

        check_readme(args.readme, SUMMARY_MARKERS)
    if args.learned_model is not None and not Path(args.learned_model).is_file():
        raise ValueError(f"--learned-model {args.learned_model}: the file does not exist")
    models = {"rl": args.rl_model, "rl_adv": args.rl_adv_model}
    policies: dict[str, Any] | None = None
    if any(models.values()):
        if args.load_policies is None:
            raise ValueError("`--rl-model` needs the agents package (pip install -e '.[rl]')")
        policies = {}
        flags = {"rl": "--rl-model", "rl_adv": "--rl-adv-model"}
        for label, path in models.items():
            try:  # one file at a time, so that an error names its flag and file
                loaded = args.load_policies({label: path})
            except (OSError, ValueError, TypeError) as exc:
                raise ValueError(f"{flags[label]} {path}: {exc}") from exc
            for dataset, victims in loaded.items():
                policies.setdefault(dataset, {}).update(victims)
        policies = {k: v for k, v in policies.items() if k in args.datasets}
    settings = RobustnessSettings(
        datasets=tuple(args.datasets),
        held_out=args.held_out,
        closed_loop=args.closed_loop,
        steps=args.steps,
        seed=args.seed,
        learned_model=args.learned_model,
        progress=not args.no_progress,
    )
    result = report_robustness(settings, policies=policies)
    from battery_adv_env.evaluation.results_dir import flag_settings, relocate, results_dir

    with results_dir(args.out, "battery-adv robustness", flag_settings(args)) as work:
        files = write_robustness(result, work, json_file=args.json)
    files = relocate(files, work, args.out)
    if args.readme:
        from battery_adv_env.studies.robustness.summary import write_summary

        write_summary(result, args.readme)
    for what, why in result.skipped:
        sys.stderr.write(f"battery-adv robustness: skipped {what}: {why}\n")
    if args.json:
        sys.stdout.write(files["json"].read_text(encoding="utf-8"))
    else:
        sys.stdout.write(files["markdown"].read_text(encoding="utf-8"))
        sys.stdout.write(f"\nwrote {', '.join(str(p) for p in files.values())}\n")
    return 0


def add_robustness_command(subparsers: Any, *, load_policies: Any = None) -> None:
    """Register ``robustness`` on the ``battery-adv`` subparsers.

    ``load_policies`` loads ``--rl-model`` / ``--rl-adv-model`` (``{label:
    path} -> {dataset: {label: policy}}``; ``battery-adv`` passes
    `agents.controller.victims.policy_victims`).

    Example:
        >>> parser = argparse.ArgumentParser(prog="battery-adv")
        >>> add_robustness_command(parser.add_subparsers(dest="command"))
        >>> args = parser.parse_args(["robustness", "--held-out", "0", "--json"])
        >>> args.held_out, args.json, args.out
        (0, True, 'results/robustness')
    """
    rob = subparsers.add_parser(
        "robustness",
        help="every controller against every attack: costs, certificates, detection AUC, figures",
    )
    rob.add_argument("--out", default="results/robustness", help="output directory")
    rob.add_argument("--datasets", nargs="+", choices=("pjm", "arima"), default=["pjm", "arima"])
    rob.add_argument(
        "--held-out",
        type=flag_type(check_nonnegative_int),
        default=10,
        help="held-out windows per dataset (>= 0, default 10; 0: the paper's only)",
    )
    rob.add_argument(
        "--closed-loop",
        action="store_true",
        help="add the re-planning MPC under the closed-loop attacks (several minutes)",
    )
    rob.add_argument(
        "--steps", type=flag_type(check_positive_int), default=5, help="gradient steps (>= 1)"
    )
    rob.add_argument("--seed", type=flag_type(check_nonnegative_int), default=0, help="seed")
    rob.add_argument(
        "--learned-model",
        default=None,
        help="a learned attack's model file for the 'learned' rows (loading it runs its code)",
    )
    for flag, what in (("--rl-model", "RL"), ("--rl-adv-model", "adversarially trained RL")):
        rob.add_argument(
            flag,
            default=None,
            help=f"the {what} controller's model.zip (train-controller) for its closed-loop "
            "rows on the windows of the dataset it was trained on (loading it runs its code)",
        )
    rob.add_argument("--json", action="store_true", help="also write and print robustness.json")
    rob.add_argument(
        "--readme",
        default=None,
        help="also write the summary between <!-- robustness:start/end --> of this Markdown file "
        "(docs/robustness.md)",
    )
    rob.add_argument("--no-progress", action="store_true", help="no progress bar")
    rob.set_defaults(func=_cmd_robustness, load_policies=load_policies)

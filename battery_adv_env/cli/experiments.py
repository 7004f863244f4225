"""The ``battery-adv reproduce`` and ``battery-adv evaluate`` commands.

`add_experiment_commands` registers both on the ``battery-adv`` argument
parser. Flag values are checked when the line is parsed (one argparse line
naming the flag, exit status 2); an error met later is raised with a message
that names its flag, and ``battery-adv`` prints it as one line. Attacks are
looked up among those registered in the package and through entry points;
a ``module:callable`` name imports code and is refused unless
``--allow-import`` is given. An attack that cannot face a victim (e.g. a
learned attack with no model for the MPC) is skipped with one line per attack
and victim on stderr; every other row still runs.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from battery_adv_env._validation import (
    check_n_jobs,
    check_nonnegative,
    check_positive_int,
    check_seed,
    flag_type,
)
from battery_adv_env.evaluation.series import SeriesSet
from battery_adv_env.evaluation.victims import CONTROLLERS
from battery_adv_env.studies.paper.experiment import reproduce
from battery_adv_env.studies.paper.run_series import WINDOWS, build_series

__all__ = ["add_experiment_commands", "check_flag_partners", "key_value"]

_SUMMARY_COLUMNS = [
    "controller",
    "attack",
    "norm",
    "method",
    "delta",
    "n",
    "cost_ratio",
    "max_u_ratio",
    "l1_u_ratio",
    "p_value",
]


def key_value(text: str) -> tuple[str, str]:
    """Parse one ``--attack-option`` value ``KEY=VALUE`` (an argparse ``type=``).

    Raises:
        argparse.ArgumentTypeError: on a value without "=" or with an empty key.

    Example:
        >>> key_value("learned_model=/a/b=c")
        ('learned_model', '/a/b=c')
    """
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"must be KEY=VALUE, got {text!r}")
    return key, value


def _finite(value: Any, name: str) -> float:
    """Return ``value`` as a finite float (for ``--u-min`` / ``--u-max``)."""
    out = float(value)
    if out != out or out in (float("inf"), float("-inf")):
        raise ValueError(f"`{name}` must be finite, got {value!r}")
    return out


def _client(address: str | None) -> Any:
    if not address:
        return None
    from distributed import Client

    return Client(address)


def _add_common(p: argparse.ArgumentParser) -> None:
    positive = flag_type(check_positive_int)
    p.add_argument(
        "--n-jobs", type=flag_type(check_n_jobs), default=1, help="joblib workers (-1: all cores)"
    )
    p.add_argument(
        "--scheduler",
        default=None,
        help="address of a dask.distributed scheduler to run on (e.g. tcp://host:8786)",
    )
    p.add_argument(
        "--data", default=None, help="PJM data file or directory (default: $BATTERY_ADV_DATA)"
    )
    p.add_argument("--norm", choices=("l2", "linf", "l1"), default=None, help="budget norm")
    p.add_argument(
        "--method",
        choices=("fgsm", "pgd", "adam"),
        default="fgsm",
        help="gradient attacks: fgsm (the paper's one step), pgd or adam",
    )
    p.add_argument("--steps", type=positive, default=20, help="iterations of pgd / adam (>= 1)")
    p.add_argument(
        "--windows",
        choices=WINDOWS,
        default="paper",
        help="PJM windows: the paper's 10, every window of --year, or all",
    )
    p.add_argument("--regions", nargs="+", default=None, help="PJM regions ('all' for every one)")
    p.add_argument("--year", type=positive, default=2015, help="year of --windows year")
    p.add_argument("--stride", type=positive, default=1, help="hours between PJM window starts")
    p.add_argument("--limit", type=positive, default=None, help="at most this many windows/region")
    p.add_argument("--arima-count", type=positive, default=None, help="ARIMA seeds 1..N (def. 10)")
    p.add_argument(
        "--closed-loop",
        action="store_true",
        help="also run receding-horizon episodes under the ForecastAttack wrapper",
    )
    p.add_argument(
        "--closed-loop-horizon", type=positive, default=None, help="closed-loop planning window"
    )
    p.add_argument(
        "--robust-delta",
        type=flag_type(check_nonnegative, float),
        default=None,
        help="radius (l2) the robust MPC plans against: reproduce adds it as a victim; "
        "evaluate --controller robust_mpc needs it",
    )
    p.add_argument(
        "--attack-option",
        action="append",
        type=key_value,
        default=[],
        metavar="KEY=VALUE",
        help="an option for the attack factories, e.g. learned_model=PATH (repeatable)",
    )
    p.add_argument(
        "--allow-import",
        action="store_true",
        help="let --attacks name a module:callable to import (runs that module's code)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bars on stderr")
    p.add_argument("--json", action="store_true", help="print the JSON summary to stdout")


def _build_series(args: argparse.Namespace, dataset: str) -> SeriesSet:
    """Return `build_series` of the flags; an empty PJM selection names its flags."""
    try:
        return build_series(
            dataset,
            windows=args.windows,
            regions=args.regions,
            year=args.year,
            stride=args.stride,
            limit=args.limit,
            arima_count=args.arima_count,
            data_path=args.data,
        )
    except ValueError as exc:
        if not str(exc).startswith("no region"):
            raise
        raise ValueError(
            f"--windows {args.windows} --year {args.year} --regions "
            f"{' '.join(args.regions or ['AEP'])}: {exc}"
        ) from exc


def check_flag_partners(args: argparse.Namespace, command: str) -> None:
    """Refuse flags that would do nothing without their partner (one line naming them).

    Checked before any work starts: ``--regions`` needs PJM windows other than
    the paper's; for ``evaluate``, ``--robust-delta`` needs ``--controller
    robust_mpc``, ``--closed-loop-horizon`` needs ``--closed-loop`` and
    ``--u-min`` must not exceed ``--u-max``.

    Raises:
        ValueError: naming the flags.
    """
    from battery_adv_env.data.pjm import REGIONS

    datasets = args.datasets if command == "reproduce" else [args.dataset]
    if args.regions:
        unknown = [r for r in args.regions if r != "all" and r not in REGIONS]
        if unknown:
            raise ValueError(
                f"--regions {unknown[0]}: not a PJM region (one of {', '.join(REGIONS)}, or all)"
            )
        if "pjm" not in datasets or args.windows == "paper":
            raise ValueError(
                f"--regions {' '.join(args.regions)} needs --dataset pjm with --windows year "
                "or all (the paper's windows are AEP's)"
            )
    if args.closed_loop_horizon is not None and not args.closed_loop:
        raise ValueError("--closed-loop-horizon needs --closed-loop (it sets its planning window)")
    if command != "evaluate":
        return
    if args.robust_delta is not None and args.controller != "robust_mpc":
        raise ValueError(
            f"--robust-delta needs --controller robust_mpc (got --controller {args.controller})"
        )
    if args.u_min is not None and args.u_max is not None and args.u_min > args.u_max:
        raise ValueError(f"--u-min {args.u_min:g} must be <= --u-max {args.u_max:g}")


def _series_from_args(args: argparse.Namespace, datasets: Sequence[str]) -> dict[str, SeriesSet]:
    """Return the series that replace the paper's (none when the paper's are asked for)."""
    out = {}
    if "pjm" in datasets and args.windows != "paper":
        out["pjm"] = _build_series(args, "pjm")
    if "arima" in datasets and args.arima_count is not None:
        out["arima"] = _build_series(args, "arima")
    return out


def _check_attacks(names: Sequence[str], allow_import: bool) -> None:
    """Raise a one-line error naming ``--attacks`` for an unknown or import-only name."""
    from battery_adv_env.evaluation.registry import get_attack

    for name in names:
        try:
            get_attack(name, allow_import=allow_import)
        except (ValueError, TypeError) as exc:
            raise ValueError(f"--attacks {name}: {exc}") from exc


def _report_skipped(command: str, skipped: Sequence[dict[str, str]]) -> None:
    for s in skipped:
        where = f" ({s['dataset']})" if "dataset" in s else ""
        sys.stderr.write(
            f"battery-adv {command}: skipped {s['attack']} for victim {s['controller']}"
            f"{where}: {s['reason']}\n"
        )


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from battery_adv_env.studies.paper.comparison import comparison_markdown, comparison_table
    from battery_adv_env.studies.paper.report import render_readme_section
    from battery_adv_env.studies.paper.results import summary_json
    from battery_adv_env.studies.readme import update_readme

    check_flag_partners(args, "reproduce")
    if args.readme:
        from battery_adv_env.studies.readme import check_readme

        check_readme(args.readme)
    _check_attacks(args.attacks or (), args.allow_import)
    datasets = args.datasets
    series = _series_from_args(args, datasets)
    from battery_adv_env.evaluation.results_dir import flag_settings, relocate, results_dir

    client = _client(args.scheduler)
    try:
        with results_dir(args.out, "battery-adv reproduce", flag_settings(args)) as work:
            results = reproduce(
                work,
                figures=not args.no_figures,
                series=series,
                datasets=datasets,
                data_path=args.data,
                norm=args.norm,
                method=args.method,
                steps=args.steps if args.method != "fgsm" else 1,
                extra_attacks=tuple(args.attacks or ()),
                attack_options=dict(args.attack_option),
                closed_loop=args.closed_loop,
                closed_loop_horizon=args.closed_loop_horizon,
                robust_delta=args.robust_delta,
                n_jobs=args.n_jobs,
                client=client,
                progress=not args.no_progress,
                allow_import=args.allow_import,
            )
    finally:
        if client is not None:
            client.close()
    files = relocate(results.files, work, args.out)
    _report_skipped("reproduce", results.skipped)
    if args.readme:
        image_dir = Path(os.path.relpath(Path(args.out), Path(args.readme).resolve().parent))
        update_readme(args.readme, render_readme_section(results, image_dir=image_dir.as_posix()))
    if args.json:
        sys.stdout.write(json.dumps(summary_json(results), indent=2) + "\n")
    else:
        lines = comparison_markdown(comparison_table(results))
        sys.stdout.write("\n".join(lines) + "\n")
        sys.stdout.write(f"\nwrote {', '.join(str(p) for p in files.values())}\n")
    return 0


def _cmd_evaluate(args: argparse.Namespace) -> int:
    from battery_adv_env.evaluation.closed_loop_evaluate import closed_loop_evaluate
    from battery_adv_env.evaluation.evaluate import evaluate
    from battery_adv_env.evaluation.settings import AttackSettings, RunSettings
    from battery_adv_env.evaluation.stats import summarize
    from battery_adv_env.studies.paper.protocol import paper_protocol

    check_flag_partners(args, "evaluate")
    _check_attacks(args.attacks, args.allow_import)
    data = _build_series(args, args.dataset)
    proto = paper_protocol(seed=args.seed).datasets[args.dataset]
    T = data.values.shape[1]
    if args.closed_loop and args.closed_loop_horizon is not None and args.closed_loop_horizon > T:
        raise ValueError(
            f"--closed-loop-horizon {args.closed_loop_horizon} must be <= the series' "
            f"length {T} (--dataset {args.dataset})"
        )
    options: Any = None
    if args.controller in ("mpc", "robust_mpc"):
        options = {
            "u_min": proto.u_min if args.u_min is None else args.u_min,
            "u_max": proto.u_max if args.u_max is None else args.u_max,
        }
        if options["u_min"] > options["u_max"]:  # one flag against the other's default
            raise ValueError(
                f"--u-min {options['u_min']:g} must be <= --u-max {options['u_max']:g} "
                "(the default of a flag not given is the paper's)"
            )
    if args.controller == "robust_mpc":
        if args.robust_delta is None:
            raise ValueError("`--controller robust_mpc` needs `--robust-delta` (its radius)")
        options["delta"] = args.robust_delta
    client = _client(args.scheduler)
    common = {
        "attacks": args.attacks,
        "deltas": args.deltas or proto.deltas,
        "controller": args.controller,
        "controller_options": options,
        "attack_settings": AttackSettings(
            norm=args.norm or "l2",
            method=args.method,
            steps=args.steps if args.method != "fgsm" else 1,
            options=dict(args.attack_option),
            allow_import=args.allow_import,
            seed=args.seed,
        ),
        "run_settings": RunSettings(
            n_jobs=args.n_jobs, client=client, progress=not args.no_progress
        ),
    }
    try:
        if args.closed_loop:
            frame = closed_loop_evaluate(data, horizon=args.closed_loop_horizon, **common)
        else:
            frame = evaluate(data, **common)
    finally:
        if client is not None:
            client.close()
    _report_skipped("evaluate", frame.attrs.get("skipped", []))
    if args.out:
        from battery_adv_env.evaluation.results_dir import flag_settings, write_file_atomic

        write_file_atomic(
            args.out,
            lambda tmp: frame.to_csv(tmp, index=False),
            "battery-adv evaluate",
            flag_settings(args),
        )
    summary = summarize(frame, seed=args.seed)
    if args.json:
        sys.stdout.write(summary.to_json(orient="records", indent=2) + "\n")
    else:
        sys.stdout.write(summary[_SUMMARY_COLUMNS].to_string(index=False) + "\n")
    return 0


def add_experiment_commands(subparsers: Any) -> None:
    """Register ``reproduce`` and ``evaluate`` on the ``battery-adv`` subparsers.

    Args:
        subparsers: the object returned by ``ArgumentParser.add_subparsers()``.

    Example:
        >>> import argparse
        >>> parser = argparse.ArgumentParser(prog="battery-adv")
        >>> add_experiment_commands(parser.add_subparsers(dest="command"))
        >>> parser.parse_args(["reproduce", "--out", "res", "--json"]).out
        'res'
    """
    rep = subparsers.add_parser(
        "reproduce", help="the paper's Sec. IV end to end: CSV, Markdown + JSON report, figures"
    )
    rep.add_argument("--out", default="results", help="output directory (default: results/)")
    rep.add_argument("--datasets", nargs="+", choices=("arima", "pjm"), default=["arima", "pjm"])
    rep.add_argument(
        "--attacks",
        nargs="+",
        default=None,
        help="extra registered attacks run in both experiments (e.g. learned)",
    )
    rep.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    rep.add_argument(
        "--readme",
        default=None,
        help="rewrite the results section of this Markdown file (README.md), between the markers",
    )
    _add_common(rep)
    rep.set_defaults(func=_cmd_reproduce)

    ev = subparsers.add_parser(
        "evaluate", help="any attacks x budgets x series against the LQR or the MPC (tidy CSV)"
    )
    ev.add_argument("--dataset", choices=("arima", "pjm"), default="pjm")
    ev.add_argument("--controller", choices=CONTROLLERS, default="mpc")
    ev.add_argument("--attacks", nargs="+", default=["max_u", "l1_u", "random"])
    ev.add_argument(
        "--deltas",
        nargs="+",
        type=flag_type(check_nonnegative, float),
        default=None,
        help="budgets >= 0 (default: the paper's for the dataset)",
    )
    finite = flag_type(_finite, float)
    ev.add_argument("--u-min", type=finite, default=None, help="MPC lower bound (def.: paper's)")
    ev.add_argument("--u-max", type=finite, default=None, help="MPC upper bound (def.: paper's)")
    ev.add_argument("--seed", type=flag_type(check_seed), default=0, help="seed (>= 0)")
    ev.add_argument("--out", default=None, help="write the tidy frame to this CSV")
    _add_common(ev)
    ev.set_defaults(func=_cmd_evaluate)

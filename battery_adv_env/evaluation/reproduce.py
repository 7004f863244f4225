"""`battery-adv reproduce` and `battery-adv evaluate`: the paper's Sec. IV end to end, and beyond.

`run_experiment` evaluates, for each dataset, the cost attacks against the LQR
(Fig. 2) and the constraint attacks against the box-constrained MPC (Fig. 3)
on the protocol's series (or larger sets: every window of a year, every
region, more ARIMA seeds), optionally in the closed loop too; `reproduce`
also writes the tidy CSV, the Markdown and JSON reports and the figures.
`add_experiment_commands` registers both subcommands on the ``battery-adv``
argument parser.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from battery_adv_env.evaluation.protocol import (
    PaperProtocol,
    SeriesSet,
    arima_set,
    paper_protocol,
    paper_series,
    pjm_sliding_windows,
)

__all__ = [
    "README_MARKERS",
    "add_experiment_commands",
    "build_series",
    "reproduce",
    "run_experiment",
    "update_readme",
]

logger = logging.getLogger(__name__)

#: The README lines between which `update_readme` writes the results section.
README_MARKERS = ("<!-- results:start -->", "<!-- results:end -->")

_WINDOWS = ("paper", "year", "all")


def build_series(
    dataset: str,
    *,
    windows: str = "paper",
    regions: Sequence[str] | None = None,
    year: int = 2015,
    stride: int = 1,
    limit: int | None = None,
    arima_count: int | None = None,
    data_path: Any = None,
) -> SeriesSet:
    """Return the series a run evaluates on.

    Args:
        dataset: "arima" or "pjm".
        windows: for PJM, "paper" (the 10 windows), "year" (every 120-hour
            window of ``year``, every ``stride`` hours) or "all" (every window
            of the whole data).
        regions: PJM regions for "year" / "all" (default AEP; "all" in the list
            means every region with data in that period).
        year: the year of "year".
        stride: hours between window starts.
        limit: keep at most this many windows per region.
        arima_count: number of ARIMA seeds ``1 .. arima_count`` (default the paper's 10).
        data_path: file or directory of the PJM data.

    Returns:
        The `SeriesSet`.

    Raises:
        ValueError: on an unknown dataset or windows setting, or if no region covers the period.

    Example:
        >>> build_series("arima", arima_count=3).ids
        ('seed=1', 'seed=2', 'seed=3')
    """
    if dataset == "arima":
        if arima_count is None:
            return arima_set()
        return arima_set(range(1, int(arima_count) + 1))
    if dataset != "pjm":
        raise ValueError(f"`dataset` must be 'arima' or 'pjm', got {dataset!r}")
    if windows not in _WINDOWS:
        raise ValueError(f"`windows` must be one of {_WINDOWS}, got {windows!r}")
    if windows == "paper":
        return paper_series("pjm", data_path=data_path)
    from battery_adv_env.data import PAPER_PJM_HOURS, load_pjm
    from battery_adv_env.data import regions as all_regions

    names = list(regions or ["AEP"])
    if "all" in names:
        names = all_regions()
    start, end = (
        (f"{year}-01-01 00:00", f"{year}-12-31 23:00") if windows == "year" else (None, None)
    )
    sets = []
    for region in names:
        series = load_pjm(region, data_path)
        try:
            sets.append(
                pjm_sliding_windows(
                    region,
                    hours=PAPER_PJM_HOURS,
                    stride=stride,
                    start=start,
                    end=end,
                    limit=limit,
                    series=series,
                )
            )
        except ValueError:
            logger.info(
                "region %s has no %d-hour window in %s .. %s", region, PAPER_PJM_HOURS, start, end
            )
    if not sets:
        raise ValueError(f"no region of {names} has a window between {start} and {end}")
    return SeriesSet(
        "pjm",
        np.concatenate([s.values for s in sets]),
        tuple(i for s in sets for i in s.ids),
        tuple(t for s in sets for t in s.starts or ()),
        {"regions": names, "windows": windows, "stride": stride},
    )


def run_experiment(
    *,
    protocol: PaperProtocol | None = None,
    datasets: Sequence[str] = ("arima", "pjm"),
    series: dict[str, SeriesSet] | None = None,
    data_path: Any = None,
    norm: str | None = None,
    method: str = "fgsm",
    steps: int = 1,
    extra_attacks: Sequence[str] = (),
    attack_options: dict[str, Any] | None = None,
    closed_loop: bool = False,
    closed_loop_horizon: int | None = None,
    keep_arrays: bool = True,
    n_jobs: int | None = 1,
    client: Any = None,
    progress: bool = False,
):
    """Run the protocol's two experiments on each dataset and summarise them.

    Args:
        protocol: the settings (default `paper_protocol`).
        datasets: "arima" and/or "pjm".
        series: dataset -> `SeriesSet` replacing the paper's series (see `build_series`).
        data_path: file or directory of the PJM data.
        norm: the budget's norm (default the protocol's "l2").
        method: gradient attacks' method ("fgsm" is the paper's one step; "pgd", "adam").
        steps: iterations of "pgd" / "adam".
        extra_attacks: more attack names run in both experiments (e.g. "learned").
        attack_options: extra options for the attack factories (`AttackContext.options`),
            e.g. ``{"learned_model": PATH}``.
        closed_loop: also run receding-horizon episodes under `ForecastAttack`.
        closed_loop_horizon: the closed loop's planning window (default the series length).
        keep_arrays: keep ``S_hat`` and ``u`` per row (needed for the figures).
        n_jobs: joblib workers.
        client: a `dask.distributed.Client`.
        progress: tqdm bars on stderr.

    Returns:
        An `ExperimentResults` (no files written).

    Raises:
        ValueError: on an unknown dataset.

    Example:
        >>> res = run_experiment(datasets=["arima"], keep_arrays=False)
        >>> sorted(set(zip(res.frame["controller"], res.frame["attack"])))[:3]
        [('lqr', 'cost'), ('lqr', 'original'), ('lqr', 'random')]
    """
    from battery_adv_env.evaluation.closed_loop import closed_loop_evaluate
    from battery_adv_env.evaluation.evaluate import evaluate
    from battery_adv_env.evaluation.report import ExperimentResults
    from battery_adv_env.evaluation.stats import summarize

    proto = paper_protocol() if protocol is None else protocol
    norm = proto.norm if norm is None else norm
    system = proto.system()
    frames, lambda1, timings = [], {}, {}
    for name in datasets:
        if name not in proto.datasets:
            raise ValueError(
                f"`datasets` entries must be in {sorted(proto.datasets)}, got {name!r}"
            )
        spec = proto.datasets[name]
        start = time.perf_counter()
        data = (series or {}).get(name)
        if data is None:
            data = paper_series(name, data_path=data_path)
        timings[f"{name}: load"] = time.perf_counter() - start
        lambda1[name] = float(system.lift(data.horizon).dominant_eig()[0])
        common = {
            "deltas": spec.deltas,
            "system": system,
            "x0": proto.x0,
            "norm": norm,
            "seed": proto.seed,
            "dataset": name,
            "n_jobs": n_jobs,
            "client": client,
            "attack_options": attack_options,
        }
        mpc_options = {"u_min": spec.u_min, "u_max": spec.u_max}
        extra = tuple(a for a in extra_attacks if a not in spec.cost_attacks)
        start = time.perf_counter()
        frames.append(
            evaluate(
                data,
                attacks=(*spec.cost_attacks, *extra),
                controller="lqr",
                keep_arrays=keep_arrays,
                progress=progress and f"{name} LQR",
                **common,
            )
        )
        timings[f"{name}: LQR (Fig. 2)"] = time.perf_counter() - start
        extra = tuple(a for a in extra_attacks if a not in spec.constraint_attacks)
        start = time.perf_counter()
        frames.append(
            evaluate(
                data,
                attacks=(*spec.constraint_attacks, *extra),
                controller="mpc",
                controller_options=mpc_options,
                method=method,
                steps=steps,
                keep_arrays=keep_arrays,
                progress=progress and f"{name} MPC",
                **common,
            )
        )
        timings[f"{name}: MPC (Fig. 3)"] = time.perf_counter() - start
        if closed_loop:
            start = time.perf_counter()
            frames.append(
                closed_loop_evaluate(
                    data,
                    attacks=(*spec.constraint_attacks, *extra),
                    controller="mpc",
                    controller_options=mpc_options,
                    horizon=closed_loop_horizon,
                    method=method,
                    steps=steps,
                    keep_arrays=keep_arrays,
                    progress=progress and f"{name} closed loop",
                    **common,
                )
            )
            timings[f"{name}: closed loop"] = time.perf_counter() - start
    frame = pd.concat(frames, ignore_index=True)
    start = time.perf_counter()
    summary = summarize(frame, n_boot=proto.n_boot, level=proto.level, seed=proto.seed)
    timings["statistics"] = time.perf_counter() - start
    config = {
        "datasets": ",".join(datasets),
        "series": ", ".join(f"{k}: {len(v)}" for k, v in (series or {}).items())
        or "paper's 10 each",
        "x0": proto.x0,
        "norm": norm,
        "method": method,
        "seed": proto.seed,
        "closed_loop": closed_loop,
        "deltas": {k: v.deltas for k, v in proto.datasets.items()},
        "u_bounds": {k: (v.u_min, v.u_max) for k, v in proto.datasets.items()},
    }
    return ExperimentResults(frame, summary, lambda1, timings, {}, config)


def reproduce(
    out: str | os.PathLike[str] | None = "results",
    *,
    figures: bool = True,
    series: dict[str, SeriesSet] | None = None,
    **kwargs: Any,
):
    """Reproduce Sec. IV: run `run_experiment` and write its CSV, reports and figures to ``out``.

    Args:
        out: the output directory (created if missing); None writes nothing.
        figures: draw Fig. 2 and Fig. 3 equivalents ("fig2_cost.png", "fig3_constraints.png").
        series: dataset -> `SeriesSet` replacing the paper's series.
        **kwargs: passed to `run_experiment` (datasets, data_path, norm, method,
            steps, extra_attacks, closed_loop, n_jobs, client, progress, ...).

    Returns:
        The `ExperimentResults`, with ``files`` and ``figures`` filled.

    Example:
        >>> res = reproduce(None, datasets=["arima"], figures=False)
        >>> row = res.summary.query("attack == 'cost' and delta == 1").iloc[0]
        >>> round(float(row["cost_ratio"]), 2)
        1.82
    """
    from battery_adv_env.evaluation.figures import constraint_figure, cost_figure
    from battery_adv_env.evaluation.report import write_report

    start = time.perf_counter()
    keep = bool(kwargs.pop("keep_arrays", False)) or figures
    results = run_experiment(series=series, keep_arrays=keep, **kwargs)
    if out is None:
        results.timings["total"] = time.perf_counter() - start
        return results
    out_dir = Path(out)
    if figures:
        fig_start = time.perf_counter()
        datasets = list(dict.fromkeys(results.frame["dataset"]))
        sets = {d: (series or {}).get(d) for d in datasets}
        times = {d: s.times(0) for d, s in sets.items() if s is not None}
        if "pjm" in datasets and "pjm" not in times:
            from battery_adv_env.data import PAPER_PJM_HOURS, PAPER_PJM_STARTS

            times["pjm"] = pd.date_range(PAPER_PJM_STARTS[0], periods=PAPER_PJM_HOURS, freq="h")
        open_loop = results.frame[results.frame["setting"] == "open_loop"]
        results.figures["Fig. 2 (cost attack)"] = cost_figure(
            open_loop, out_dir / "fig2_cost.png", summary=results.summary, times=times
        )
        results.figures["Fig. 3 (constraint attacks)"] = constraint_figure(
            open_loop,
            out_dir / "fig3_constraints.png",
            summary=results.summary,
            times=times,
            u_bounds=results.config["u_bounds"],
        )
        if (results.frame["setting"] == "closed_loop").any():
            closed = results.frame[results.frame["setting"] == "closed_loop"]
            results.figures["Closed loop (constraint attacks)"] = constraint_figure(
                closed,
                out_dir / "fig_closed_loop.png",
                summary=results.summary,
                times=times,
                u_bounds=results.config["u_bounds"],
                setting="closed_loop",
            )
        results.timings["figures"] = time.perf_counter() - fig_start
    results.timings["total"] = time.perf_counter() - start
    write_report(results, out_dir)
    return results


def update_readme(
    path: str | os.PathLike[str], section: str, markers: tuple[str, str] = README_MARKERS
) -> bool:
    r"""Replace the text between ``markers`` in the file ``path`` with ``section``.

    Args:
        path: the README.
        section: the Markdown to put between the markers.
        markers: the begin and end lines.

    Returns:
        True if the file changed.

    Raises:
        ValueError: if the file lacks either marker.

    Example:
        >>> import pathlib, tempfile
        >>> begin, end = README_MARKERS
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     readme = pathlib.Path(tmp) / "README.md"
        ...     _ = readme.write_text("\n".join(["# A", begin, "old", end, ""]))
        ...     update_readme(readme, "new"), readme.read_text().splitlines()[2]
        (True, 'new')
    """
    file = Path(path)
    text = file.read_text(encoding="utf-8")
    begin, end = markers
    if begin not in text or end not in text:
        raise ValueError(f"`path` {str(file)!r} must contain the lines {begin!r} and {end!r}")
    head, rest = text.split(begin, 1)
    _, tail = rest.split(end, 1)
    new = f"{head}{begin}\n{section.rstrip()}\n{end}{tail}"
    if new == text:
        return False
    file.write_text(new, encoding="utf-8")
    return True


# -- command line -------------------------------------------------------------------------
def _client(address: str | None) -> Any:
    if not address:
        return None
    from distributed import Client

    return Client(address)


def _add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--n-jobs", type=int, default=1, help="joblib workers (-1: all cores)")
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
    p.add_argument("--steps", type=int, default=20, help="iterations of pgd / adam")
    p.add_argument(
        "--windows",
        choices=_WINDOWS,
        default="paper",
        help="PJM windows: the paper's 10, every window of --year, or all",
    )
    p.add_argument("--regions", nargs="+", default=None, help="PJM regions ('all' for every one)")
    p.add_argument("--year", type=int, default=2015, help="year of --windows year")
    p.add_argument("--stride", type=int, default=1, help="hours between PJM window starts")
    p.add_argument("--limit", type=int, default=None, help="at most this many windows per region")
    p.add_argument("--arima-count", type=int, default=None, help="ARIMA seeds 1..N (default 10)")
    p.add_argument(
        "--closed-loop",
        action="store_true",
        help="also run receding-horizon episodes under the ForecastAttack wrapper",
    )
    p.add_argument(
        "--closed-loop-horizon", type=int, default=None, help="closed-loop planning window"
    )
    p.add_argument(
        "--attack-option",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="an option for the attack factories, e.g. learned_model=PATH (repeatable)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bars on stderr")
    p.add_argument("--json", action="store_true", help="print the JSON summary to stdout")


def _series_from_args(args: argparse.Namespace, datasets: Sequence[str]) -> dict[str, SeriesSet]:
    """Return the series that replace the paper's (none when the paper's are asked for)."""
    out = {}
    if "pjm" in datasets and args.windows != "paper":
        out["pjm"] = build_series(
            "pjm",
            windows=args.windows,
            regions=args.regions,
            year=args.year,
            stride=args.stride,
            limit=args.limit,
            data_path=args.data,
        )
    if "arima" in datasets and args.arima_count is not None:
        out["arima"] = build_series("arima", arima_count=args.arima_count)
    return out


def _attack_options(pairs: Sequence[str]) -> dict[str, str]:
    """Return ``{"KEY": "VALUE"}`` from ``["KEY=VALUE", ...]``.

    Raises:
        ValueError: on an entry without "=".
    """
    out = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key:
            raise ValueError(f"`--attack-option` must be KEY=VALUE, got {pair!r}")
        out[key] = value
    return out


def _data_error(exc: Exception) -> int:
    sys.stderr.write(f"battery-adv: {exc}\n")
    return 2


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from battery_adv_env.data import DataNotFoundError
    from battery_adv_env.evaluation.report import (
        _comparison_markdown,
        comparison_table,
        render_readme_section,
        summary_json,
    )

    datasets = args.datasets
    client = _client(args.scheduler)
    try:
        results = reproduce(
            args.out,
            figures=not args.no_figures,
            series=_series_from_args(args, datasets),
            datasets=datasets,
            data_path=args.data,
            norm=args.norm,
            method=args.method,
            steps=args.steps if args.method != "fgsm" else 1,
            extra_attacks=tuple(args.attacks or ()),
            attack_options=_attack_options(args.attack_option),
            closed_loop=args.closed_loop,
            closed_loop_horizon=args.closed_loop_horizon,
            n_jobs=args.n_jobs,
            client=client,
            progress=not args.no_progress,
        )
    except DataNotFoundError as exc:
        return _data_error(exc)
    finally:
        if client is not None:
            client.close()
    if args.readme:
        image_dir = Path(os.path.relpath(Path(args.out), Path(args.readme).resolve().parent))
        update_readme(args.readme, render_readme_section(results, image_dir=image_dir.as_posix()))
    if args.json:
        sys.stdout.write(json.dumps(summary_json(results), indent=2) + "\n")
    else:
        lines = _comparison_markdown(comparison_table(results))
        sys.stdout.write("\n".join(lines) + "\n")
        sys.stdout.write(f"\nwrote {', '.join(str(p) for p in results.files.values())}\n")
    return 0


def _cmd_evaluate(args: argparse.Namespace) -> int:
    from battery_adv_env.data import DataNotFoundError
    from battery_adv_env.evaluation.closed_loop import closed_loop_evaluate
    from battery_adv_env.evaluation.evaluate import evaluate
    from battery_adv_env.evaluation.stats import summarize

    try:
        data = build_series(
            args.dataset,
            windows=args.windows,
            regions=args.regions,
            year=args.year,
            stride=args.stride,
            limit=args.limit,
            arima_count=args.arima_count,
            data_path=args.data,
        )
    except DataNotFoundError as exc:
        return _data_error(exc)
    proto = paper_protocol(seed=args.seed).datasets[args.dataset]
    deltas = args.deltas or proto.deltas
    options = None
    if args.controller == "mpc":
        options = {
            "u_min": proto.u_min if args.u_min is None else args.u_min,
            "u_max": proto.u_max if args.u_max is None else args.u_max,
        }
    client = _client(args.scheduler)
    common = {
        "attacks": args.attacks,
        "deltas": deltas,
        "controller": args.controller,
        "controller_options": options,
        "norm": args.norm or "l2",
        "method": args.method,
        "steps": args.steps if args.method != "fgsm" else 1,
        "attack_options": _attack_options(args.attack_option),
        "seed": args.seed,
        "n_jobs": args.n_jobs,
        "client": client,
        "progress": not args.no_progress,
    }
    try:
        if args.closed_loop:
            frame = closed_loop_evaluate(data, horizon=args.closed_loop_horizon, **common)
        else:
            frame = evaluate(data, **common)
    finally:
        if client is not None:
            client.close()
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        frame.to_csv(args.out, index=False)
    summary = summarize(frame, seed=args.seed)
    if args.json:
        sys.stdout.write(summary.to_json(orient="records", indent=2) + "\n")
    else:
        cols = [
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
        sys.stdout.write(summary[cols].to_string(index=False) + "\n")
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
        help="rewrite the results section of this README (between the markers)",
    )
    _add_common(rep)
    rep.set_defaults(func=_cmd_reproduce)

    ev = subparsers.add_parser(
        "evaluate", help="any attacks x budgets x series against the LQR or the MPC (tidy CSV)"
    )
    ev.add_argument("--dataset", choices=("arima", "pjm"), default="pjm")
    ev.add_argument("--controller", choices=("lqr", "mpc"), default="mpc")
    ev.add_argument("--attacks", nargs="+", default=["max_u", "l1_u", "random"])
    ev.add_argument(
        "--deltas",
        nargs="+",
        type=float,
        default=None,
        help="budgets (default: the paper's for the dataset)",
    )
    ev.add_argument(
        "--u-min", type=float, default=None, help="MPC lower bound (default: the paper's)"
    )
    ev.add_argument(
        "--u-max", type=float, default=None, help="MPC upper bound (default: the paper's)"
    )
    ev.add_argument("--seed", type=int, default=0)
    ev.add_argument("--out", default=None, help="write the tidy frame to this CSV")
    _add_common(ev)
    ev.set_defaults(func=_cmd_evaluate)

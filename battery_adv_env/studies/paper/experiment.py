"""The experiment runner: the paper's two experiments on the series of a run, and its files.

`build_series` (`battery_adv_env.studies.paper.run_series`, importable from here
too) makes the series (the paper's, every window of a year, every region, more
ARIMA seeds); `run_experiment` evaluates, for each dataset, the
cost attacks against the LQR (Fig. 2) and the constraint attacks against the
box-constrained MPC (Fig. 3), optionally in the closed loop and against the
robust MPC too, and summarises them; `reproduce` runs it and writes the tidy
CSV, the Markdown and JSON reports and the figures to a directory.
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import pandas as pd

from battery_adv_env._validation import check_nonnegative
from battery_adv_env.evaluation.series import SeriesSet
from battery_adv_env.studies.paper.protocol import PaperProtocol, paper_protocol, paper_series

__all__ = ["CLOSED_LOOP_ATTACKS", "reproduce", "run_experiment"]

#: The attacks on whole episodes added to the closed loop of `run_experiment`.
CLOSED_LOOP_ATTACKS = ("closed_loop_cost", "online_cost")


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
    robust_delta: float | None = None,
    keep_arrays: bool = True,
    n_jobs: int | None = 1,
    client: Any = None,
    progress: bool = False,
    allow_import: bool = False,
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
        closed_loop: also run receding-horizon episodes under `ForecastAttack`: the
            constraint attacks transferred window by window, and the closed-loop
            attacks `CLOSED_LOOP_ATTACKS` (white-box through the whole loop, online).
        closed_loop_horizon: the closed loop's planning window (default the series length).
        robust_delta: also run the MPC's attacks, and the white-box cost attack
            "cost_grad", against a `RobustMPCController` (same box) that plans
            against every demand within this l2 radius (None: no robust victim).
            Its rows have ``controller="robust_mpc"``.
        keep_arrays: keep ``S_hat`` and ``u`` per row (needed for the figures).
        n_jobs: joblib workers.
        client: a `dask.distributed.Client`.
        progress: tqdm bars on stderr.
        allow_import: let ``extra_attacks`` hold ``"module:callable"`` names
            (False by default: importing runs code; see `get_attack`).

    Returns:
        An `ExperimentResults` (no files written); its ``skipped`` lists the
        attacks left out for a victim (`AttackUnavailableError`), as dicts with
        "dataset", "attack", "controller" and "reason".

    Raises:
        ValueError: on an unknown dataset.

    Example:
        >>> res = run_experiment(datasets=["arima"], keep_arrays=False)
        >>> sorted(set(zip(res.frame["controller"], res.frame["attack"])))[:3]
        [('lqr', 'cost'), ('lqr', 'original'), ('lqr', 'random')]
    """
    proto = paper_protocol() if protocol is None else protocol
    norm = proto.norm if norm is None else norm
    shared = {
        "system": proto.system(),
        "x0": proto.x0,
        # the fields of every run's AttackSettings and RunSettings (see `_run_all`)
        "attack": {
            "norm": norm,
            "seed": proto.seed,
            "options": attack_options,
            "allow_import": allow_import,
        },
        "run": {"n_jobs": n_jobs, "client": client, "keep_arrays": keep_arrays},
    }
    run_args = (tuple(extra_attacks), method, steps, closed_loop, robust_delta)
    frames, lambda1, timings = _run_datasets(
        proto, datasets, series, data_path, shared, run_args, progress, closed_loop_horizon
    )
    config = _config(proto, datasets, series, norm, method, closed_loop, robust_delta)
    return _results(frames, proto, lambda1, timings, config)


def _run_datasets(
    proto: PaperProtocol,
    datasets: Sequence[str],
    series: dict[str, SeriesSet] | None,
    data_path: Any,
    shared: dict[str, Any],
    run_args: tuple[Any, ...],
    progress: bool,
    closed_loop_horizon: int | None,
) -> tuple[list[pd.DataFrame], dict[str, float], dict[str, float]]:
    """Run every dataset's evaluations (`_dataset_runs` of ``run_args``).

    Returns:
        The frames, ``lambda1`` and the timings, by dataset.
    """
    frames, lambda1 = [], {}
    timings: dict[str, float] = {}
    for name in datasets:
        if name not in proto.datasets:
            raise ValueError(
                f"`datasets` entries must be in {sorted(proto.datasets)}, got {name!r}"
            )
        data = _load(name, series, data_path, timings)
        lambda1[name] = float(shared["system"].lift(data.horizon).dominant_eig()[0])
        common = {"deltas": proto.datasets[name].deltas, **shared, "dataset": name}
        runs = _dataset_runs(proto.datasets[name], *run_args)
        frames += _run_all(name, data, runs, common, progress, closed_loop_horizon, timings)
    return frames, lambda1, timings


def _load(
    name: str, series: dict[str, SeriesSet] | None, data_path: Any, timings: dict[str, float]
) -> SeriesSet:
    """Return the dataset's series (given, or the paper's); time the load into ``timings``."""
    start = time.perf_counter()
    data = (series or {}).get(name)
    if data is None:
        data = paper_series(name, data_path=data_path)
    timings[f"{name}: load"] = time.perf_counter() - start
    return data


def _run_all(
    name: str,
    data: SeriesSet,
    runs: list[tuple[str, Any, dict[str, Any]]],
    common: dict[str, Any],
    progress: bool,
    closed_loop_horizon: int | None,
    timings: dict[str, float],
) -> list[pd.DataFrame]:
    """Run the evaluations of one dataset (see `_dataset_runs`); time each into ``timings``."""
    from battery_adv_env.evaluation.settings import AttackSettings, RunSettings

    shared = dict(common)
    attack_fields, run_fields = shared.pop("attack"), shared.pop("run")
    frames = []
    for label, run, kwargs in runs:
        kwargs = dict(kwargs)
        if label == "closed loop":
            kwargs["horizon"] = closed_loop_horizon
        attack = AttackSettings(
            **attack_fields, method=kwargs.pop("method", "fgsm"), steps=kwargs.pop("steps", 1)
        )
        settings = RunSettings(**run_fields, progress=progress and f"{name} {label}")
        start = time.perf_counter()
        frames.append(run(data, **kwargs, **shared, attack_settings=attack, run_settings=settings))
        timings[f"{name}: {_TIMING_LABELS[label]}"] = time.perf_counter() - start
    return frames


def _results(
    frames: list[pd.DataFrame],
    proto: PaperProtocol,
    lambda1: dict[str, float],
    timings: dict[str, float],
    config: dict[str, Any],
):
    """Return the `ExperimentResults` of the runs' frames, summarised (timed into ``timings``)."""
    from battery_adv_env.evaluation.stats import summarize
    from battery_adv_env.studies.paper.results import ExperimentResults

    skipped = [
        {"dataset": str(f["dataset"].iloc[0]), **s} for f in frames for s in f.attrs["skipped"]
    ]
    frame = pd.concat(frames, ignore_index=True)
    frame.attrs["skipped"] = skipped
    start = time.perf_counter()
    summary = summarize(frame, n_boot=proto.n_boot, level=proto.level, seed=proto.seed)
    timings["statistics"] = time.perf_counter() - start
    return ExperimentResults(frame, summary, lambda1, timings, {}, config, skipped=skipped)


def _config(
    proto: PaperProtocol,
    datasets: Sequence[str],
    series: dict[str, SeriesSet] | None,
    norm: str,
    method: str,
    closed_loop: bool,
    robust_delta: float | None,
) -> dict[str, Any]:
    """Return the settings of a run (`ExperimentResults.config`)."""
    return {
        "datasets": ",".join(datasets),
        "series": ", ".join(f"{k}: {len(v)}" for k, v in (series or {}).items())
        or "paper's 10 each",
        "x0": proto.x0,
        "norm": norm,
        "method": method,
        "seed": proto.seed,
        "closed_loop": closed_loop,
        "robust_delta": robust_delta,
        "deltas": {k: v.deltas for k, v in proto.datasets.items()},
        "u_bounds": {k: (v.u_min, v.u_max) for k, v in proto.datasets.items()},
    }


_TIMING_LABELS = {
    "LQR": "LQR (Fig. 2)",
    "MPC": "MPC (Fig. 3)",
    "closed loop": "closed loop",
    "robust MPC": "robust MPC",
}


def _dataset_runs(
    spec: Any,
    extra_attacks: tuple[str, ...],
    method: str,
    steps: int,
    closed_loop: bool,
    robust_delta: float | None = None,
) -> list[tuple[str, Any, dict[str, Any]]]:
    """Return the (label, function, keyword arguments) of each evaluation of one dataset."""
    from battery_adv_env.evaluation.closed_loop_evaluate import closed_loop_evaluate
    from battery_adv_env.evaluation.evaluate import evaluate

    cost = (*spec.cost_attacks, *(a for a in extra_attacks if a not in spec.cost_attacks))
    constraint = (
        *spec.constraint_attacks,
        *(a for a in extra_attacks if a not in spec.constraint_attacks),
    )
    mpc: dict[str, Any] = {
        "attacks": constraint,
        "controller": "mpc",
        "controller_options": {"u_min": spec.u_min, "u_max": spec.u_max},
        "method": method,
        "steps": steps,
    }
    runs: list[tuple[str, Any, dict[str, Any]]] = [
        ("LQR", evaluate, {"attacks": cost, "controller": "lqr"}),
        ("MPC", evaluate, mpc),
    ]
    if closed_loop:
        # the transferred attacks next to the closed-loop ones (white-box and online)
        closed = (*constraint, *(a for a in CLOSED_LOOP_ATTACKS if a not in constraint))
        runs.append(("closed loop", closed_loop_evaluate, {**mpc, "attacks": closed}))
    if robust_delta is not None:
        robust = {
            **mpc,
            "attacks": (*constraint, *(("cost_grad",) if "cost_grad" not in constraint else ())),
            "controller": "robust_mpc",
            "controller_options": {
                **mpc["controller_options"],
                "delta": check_nonnegative(robust_delta, "robust_delta"),
            },
        }
        runs.append(("robust MPC", evaluate, robust))
    return runs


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
    from battery_adv_env.studies.paper.report import write_report

    start = time.perf_counter()
    keep = bool(kwargs.pop("keep_arrays", False)) or figures
    results = run_experiment(series=series, keep_arrays=keep, **kwargs)
    if out is None:
        results.timings["total"] = time.perf_counter() - start
        return results
    out_dir = Path(out)
    if figures:
        fig_start = time.perf_counter()
        _draw_figures(results, out_dir, series)
        results.timings["figures"] = time.perf_counter() - fig_start
    results.timings["total"] = time.perf_counter() - start
    write_report(results, out_dir)
    return results


def _draw_figures(results: Any, out_dir: Path, series: dict[str, SeriesSet] | None) -> None:
    """Draw Fig. 2, Fig. 3 (and the closed loop's) into ``out_dir``; record them in ``results``."""
    from battery_adv_env.studies.panels import FigureFrame
    from battery_adv_env.studies.paper.figures import constraint_figure, cost_figure

    datasets = list(dict.fromkeys(results.frame["dataset"]))
    sets = {d: (series or {}).get(d) for d in datasets}
    times = {d: s.times(0) for d, s in sets.items() if s is not None}
    if "pjm" in datasets and "pjm" not in times:
        from battery_adv_env.data import PAPER_PJM_HOURS, PAPER_PJM_STARTS

        times["pjm"] = pd.date_range(PAPER_PJM_STARTS[0], periods=PAPER_PJM_HOURS, freq="h")
    frame = results.frame
    open_loop = frame[frame["setting"] == "open_loop"]
    view = FigureFrame(summary=results.summary, times=times, u_bounds=results.config["u_bounds"])
    if (open_loop["controller"] == "lqr").any():
        results.figures["Fig. 2 (cost attack)"] = cost_figure(
            open_loop, out_dir / "fig2_cost.png", view
        )
    if (open_loop["controller"] == "mpc").any():
        results.figures["Fig. 3 (constraint attacks)"] = constraint_figure(
            open_loop, out_dir / "fig3_constraints.png", view
        )
    if (frame["setting"] == "closed_loop").any():
        closed = frame[frame["setting"] == "closed_loop"]
        results.figures["Closed loop (constraint attacks)"] = constraint_figure(
            closed, out_dir / "fig_closed_loop.png", replace(view, setting="closed_loop")
        )

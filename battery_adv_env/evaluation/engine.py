"""The task engine shared by `evaluate` and `closed_loop_evaluate`.

Both cut the series into chunks (`CHUNK_SIZE` series each), build one picklable
task per chunk and run the tasks with `run_tasks`: in this process, through
`joblib.Parallel` (any joblib backend) or on a `dask.distributed.Client`. Every
random draw is seeded per row with `row_seed` (seed, series, delta, attack
name), so the frame `tidy_frame` assembles is the same for any ``n_jobs``,
backend or cluster; `run_chunked` does all of that for one evaluation. Here
too: the argument checks both APIs share, and `check_available`, which drops
the attacks a victim cannot face (`AttackUnavailableError`) and says why. The
victim's recipe (`ControllerSpec`, `controller_spec`, `CONTROLLERS`) lives in
`battery_adv_env.evaluation.victims`.
"""

from __future__ import annotations

import functools
import logging
import zlib
from collections.abc import Callable, Iterable, Sequence
from typing import Any

import numpy as np
import pandas as pd

from battery_adv_env._validation import (
    as_finite_array,
    check_n_jobs,
    check_nonnegative,
    check_nonnegative_int,
    check_positive_int,
)
from battery_adv_env.evaluation.registry import (
    AttackContext,
    AttackSpec,
    AttackUnavailableError,
    get_attack,
)
from battery_adv_env.evaluation.series import SeriesSet
from battery_adv_env.evaluation.settings import RunSettings
from battery_adv_env.evaluation.victims import ControllerSpec
from battery_adv_env.system import InputDrivenSystem

__all__ = [
    "CHUNK_SIZE",
    "COLUMNS",
    "as_series_values",
    "check_available",
    "check_deltas",
    "check_evaluation_seed",
    "check_jobs",
    "check_system",
    "chunks",
    "paper_system",
    "resolve_attacks",
    "row_seed",
    "run_chunked",
    "run_tasks",
    "tidy_frame",
]

logger = logging.getLogger("battery_adv_env.evaluation")

#: Columns of the frame `evaluate` returns, in order.
COLUMNS = (
    "dataset",
    "setting",
    "controller",
    "attack",
    "norm",
    "method",
    "delta",
    "series",
    "series_id",
    "cost",
    "max_u",
    "l1_u",
    "cost_increase",
    "bound",
    "size",
    "status",
    "plan_status",
    "target_before",
    "target_after",
)


def row_seed(seed: int, series: int, delta_index: int, attack: str) -> int:
    """Return the seed of one row, a function of (seed, series, delta index, attack name) only.

    Example:
        >>> a, b = row_seed(0, 3, 1, "random"), row_seed(0, 4, 1, "random")
        >>> a == row_seed(0, 3, 1, "random") != b
        True
    """
    state = np.random.SeedSequence([seed, series, delta_index, zlib.crc32(attack.encode())])
    return int(state.generate_state(1, dtype=np.uint64)[0] >> np.uint64(1))


def as_series_values(series: Any, p: int) -> tuple[str, np.ndarray, tuple[str, ...]]:
    """Return (name, values of shape ``(n, T, p)``, ids) of a `SeriesSet` or an array.

    Raises:
        ValueError: on a bad shape or a non-finite value.
    """
    if isinstance(series, SeriesSet):
        values, name, ids = series.values, series.name, series.ids
    else:
        if isinstance(series, (list, tuple)):
            series = [np.asarray(s, dtype=float) for s in series]
        values = as_finite_array(series, "series")
        name = "series"
        ids = tuple(str(i) for i in range(values.shape[0])) if values.ndim else ()
    if values.ndim == 2:
        values = values.reshape(values.shape[0], values.shape[1], 1)
    if values.ndim != 3 or values.shape[2] != p or values.shape[0] == 0 or values.shape[1] == 0:
        raise ValueError(
            f"`series` must have shape (n, T) or (n, T, {p}) with n, T >= 1, "
            f"got shape {np.shape(values)}"
        )
    return name, np.array(values, dtype=float), ids


def check_deltas(deltas: Any) -> tuple[float, ...]:
    """Return the budgets as a tuple of finite floats >= 0 (a number is one budget).

    Raises:
        TypeError: if ``deltas`` is neither a number nor an iterable of numbers.
        ValueError: on a negative or non-finite budget, or none at all.
    """
    if isinstance(deltas, (int, float, np.integer, np.floating)) and not isinstance(deltas, bool):
        deltas = [deltas]
    if not isinstance(deltas, Iterable):
        raise TypeError(f"`deltas` must be a number or a sequence of numbers, got {deltas!r}")
    out = tuple(check_nonnegative(d, "delta") for d in deltas)
    if not out:
        raise ValueError(f"`deltas` must hold at least one budget, got {deltas!r}")
    return out


#: Series per chunk by default: the unit of work sent to a worker.
CHUNK_SIZE = 25


def check_jobs(n_jobs: Any) -> int | None:
    """Return ``n_jobs``: None (joblib's active default), an int >= 1, or -1 (every core).

    Raises:
        TypeError: if ``n_jobs`` is neither None nor an integer.
        ValueError: if ``n_jobs`` is 0 or below -1.
    """
    return None if n_jobs is None else check_n_jobs(n_jobs, "n_jobs")


def check_evaluation_seed(seed: Any) -> int:
    """Return the evaluation seed, an int >= 0.

    Raises:
        TypeError: if ``seed`` is not an integer.
        ValueError: if ``seed < 0``.
    """
    return check_nonnegative_int(seed, "seed")


@functools.lru_cache(maxsize=1)
def paper_system() -> InputDrivenSystem:
    """Return the paper's system, shared so that its lifted matrices are built once per process.

    Example:
        >>> paper_system() is paper_system()
        True
    """
    return InputDrivenSystem.paper()


def check_system(system: Any) -> InputDrivenSystem:
    """Return the plant of an evaluation: ``system``, or `paper_system` for None.

    Raises:
        TypeError: if ``system`` is neither None nor an `InputDrivenSystem`.
    """
    system = paper_system() if system is None else system
    if not isinstance(system, InputDrivenSystem):
        raise TypeError(f"`system` must be an InputDrivenSystem, got {type(system).__name__}")
    return system


def chunks(n: int, chunk_size: Any) -> list[np.ndarray]:
    """Return the positions ``0 .. n-1`` cut into consecutive chunks of ``chunk_size``.

    Example:
        >>> [c.tolist() for c in chunks(5, 2)]
        [[0, 1], [2, 3], [4]]
    """
    size = CHUNK_SIZE if chunk_size is None else check_positive_int(chunk_size, "chunk_size")
    return [np.arange(i, min(i + size, n)) for i in range(0, n, size)]


def resolve_attacks(attacks: Any, *, allow_import: bool = False) -> tuple[AttackSpec, ...]:
    """Return the specs of ``attacks`` (a name, a spec or a sequence), "original" left out.

    Raises:
        ValueError: on an unknown name, a repeated one, or a "module:callable"
            name without ``allow_import`` (see `get_attack`).
    """
    if isinstance(attacks, (str, AttackSpec)):
        attacks = [attacks]
    specs = tuple(get_attack(a, allow_import=allow_import) for a in attacks if a != "original")
    if len({s.name for s in specs}) != len(specs):
        raise ValueError(f"`attacks` must not repeat a name, got {[s.name for s in specs]}")
    return specs


def check_available(
    specs: Sequence[AttackSpec],
    ctrl: ControllerSpec,
    context: Callable[[Any], AttackContext],
    delta: float,
) -> tuple[tuple[AttackSpec, ...], list[dict[str, str]]]:
    """Build each attack once against the victim; drop those that raise `AttackUnavailableError`.

    Args:
        specs: the attacks.
        ctrl: the victim's recipe (built once here, for ``delta``).
        context: ``context(controller) -> AttackContext`` of a probe (first budget).
        delta: the probe's budget (the sweep's first).

    Returns:
        The specs kept, and one record ``{"attack", "controller", "reason"}``
        per attack left out (also logged as a warning on the
        ``battery_adv_env.evaluation`` logger).
    """
    if not specs:
        return (), []
    victim = ctrl.build(delta)
    kept, skipped = [], []
    for spec in specs:
        try:
            spec.factory(context(victim))
        except AttackUnavailableError as exc:
            reason = " ".join(str(exc).split()) or type(exc).__name__
            skipped.append({"attack": spec.name, "controller": ctrl.label, "reason": reason})
            logger.warning("skipped %s for victim %s: %s", spec.name, ctrl.label, reason)
        else:
            kept.append(spec)
    return tuple(kept), skipped


def tidy_frame(
    results: Sequence[list[dict[str, Any]]], specs: Sequence[Any], keep_arrays: bool
) -> pd.DataFrame:
    """Return the rows of every task as one frame in the canonical order and columns.

    Rows are ordered by attack ("original" first, then ``specs``' order), delta
    and series; the columns are `COLUMNS` (plus "forecast" and "u" when
    ``keep_arrays``).
    """
    frame = pd.DataFrame([row for rows in results for row in rows])
    order = {"original": -1, **{s.name: i for i, s in enumerate(specs)}}
    frame["_a"] = frame["attack"].map(order)
    frame = frame.sort_values(["_a", "delta", "series"], kind="stable").drop(columns="_a")
    cols = list(COLUMNS) + (["forecast", "u"] if keep_arrays else [])
    return frame[cols].reset_index(drop=True)


def run_tasks(
    fn: Callable[[Any], list[dict[str, Any]]],
    tasks: Sequence[Any],
    *,
    n_jobs: int | None = 1,
    client: Any = None,
    progress: bool = False,
    desc: str = "evaluate",
) -> list[list[dict[str, Any]]]:
    """Run ``fn`` on every task: in process, through joblib, or on a Dask client.

    Args:
        fn: a picklable function ``task -> rows``; each task has an ``index``
            (the series it covers), each row a "series" key.
        tasks: the tasks.
        n_jobs: joblib workers (1: in this process; None: joblib's active default).
        client: a `dask.distributed.Client` (takes precedence over ``n_jobs``).
        progress: show a tqdm bar (series done) on stderr.
        desc: the bar's label.

    Returns:
        The rows of every task, in completion order.

    Example:
        >>> from types import SimpleNamespace
        >>> tasks = [SimpleNamespace(index=[0, 1]), SimpleNamespace(index=[2])]
        >>> run_tasks(lambda t: [{"series": i} for i in t.index], tasks)
        [[{'series': 0}, {'series': 1}], [{'series': 2}]]
    """
    from tqdm.auto import tqdm

    total = sum(len(t.index) for t in tasks)
    bar = tqdm(total=total, disable=not progress, unit="series", desc=desc, leave=False)
    out: list[list[dict[str, Any]]] = []
    try:
        if client is not None:
            from distributed import as_completed

            futures = client.map(fn, list(tasks), pure=False)
            for fut in as_completed(futures):
                rows = fut.result()
                out.append(rows)
                bar.update(len({r["series"] for r in rows}))
        elif n_jobs == 1 or len(tasks) == 1:
            for task in tasks:
                out.append(fn(task))
                bar.update(len(task.index))
        else:
            import joblib

            gen = joblib.Parallel(n_jobs=n_jobs, return_as="generator_unordered")(
                joblib.delayed(fn)(t) for t in tasks
            )
            for rows in gen:
                out.append(rows)
                bar.update(len({r["series"] for r in rows}))
    finally:
        bar.close()
    return out


def run_chunked(
    fn: Callable[[Any], list[dict[str, Any]]],
    make_task: Callable[[np.ndarray], Any],
    n: int,
    specs: Sequence[Any],
    skipped: list[dict[str, str]],
    run: RunSettings,
    desc: str,
) -> pd.DataFrame:
    """Run one task per chunk of the ``n`` series and return the tidy frame of their rows.

    Args:
        fn: a picklable function ``task -> rows`` (see `run_tasks`).
        make_task: ``make_task(positions) -> task`` of one chunk (see `chunks`).
        n: the number of series.
        specs: the attacks, in the frame's order (see `tidy_frame`).
        skipped: the attacks left out (see `check_available`), the frame's ``attrs["skipped"]``.
        run: how the tasks run (`RunSettings`: ``n_jobs``, ``client``, ``chunk_size``,
            ``progress``, ``keep_arrays``).
        desc: the bar's label when ``run.progress`` is not a string.

    Returns:
        The frame of `tidy_frame`, with ``attrs["skipped"]``.
    """
    tasks = [make_task(idx) for idx in chunks(n, run.chunk_size)]
    results = run_tasks(
        fn,
        tasks,
        n_jobs=run.n_jobs,
        client=run.client,
        progress=bool(run.progress),
        desc=run.progress if isinstance(run.progress, str) else desc,
    )
    frame = tidy_frame(results, specs, run.keep_arrays)
    frame.attrs["skipped"] = skipped
    return frame

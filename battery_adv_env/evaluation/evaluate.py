"""`evaluate`: attacks x budgets x series against one controller, as a tidy DataFrame.

Every row is one series under one attack at one budget: the attacked forecast
``S_hat`` is made by an `Attack` built from the registry (`ATTACKS`, see
`battery_adv_env.evaluation.registry`), the controller plans on ``S_hat`` and
the plan is scored against the REAL series ``S`` (``cost`` is
``J(u*(S_hat); S, x0)``, ``max_u`` is ``max_t u_t`` over all entries and
``l1_u`` is ``||u||_1``). The unattacked plan is the row ``attack="original"``
with ``delta=0``.

Parallelism (see `battery_adv_env.evaluation.engine`): the series are cut into
chunks (`CHUNK_SIZE` series each), run through `joblib.Parallel` (``n_jobs``;
any joblib backend, e.g. inside ``joblib.parallel_config(backend="dask")``) or
through a `dask.distributed.Client` passed as ``client``. Every random draw is
seeded per row, so the frame is the same, bit for bit, for any ``n_jobs``,
backend or cluster. To run on a cluster::

    from dask.distributed import Client
    client = Client("tcp://scheduler:8786")      # or Client(LocalCluster(...))
    df = evaluate(windows, attacks=["cost", "random"], deltas=[2, 7, 20], client=client)

Before any row runs, each factory is called once with the first budget (the
victim built in this process): an attack whose factory raises
`AttackUnavailableError` there (e.g. a learned attack without a model for the
MPC) is left out, every other row runs, and the reasons are in
``df.attrs["skipped"]`` and logged as warnings.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import pandas as pd

from battery_adv_env._validation import check_positive_int
from battery_adv_env.evaluation.engine import (
    as_series_values,
    check_available,
    check_deltas,
    check_evaluation_seed,
    check_jobs,
    check_system,
    paper_system,
    resolve_attacks,
    run_chunked,
)
from battery_adv_env.evaluation.open_loop import OpenLoopTask, run_open_loop_task
from battery_adv_env.evaluation.registry import (
    AttackContext,
    AttackSpec,
)
from battery_adv_env.evaluation.victims import controller_spec
from battery_adv_env.system import InputDrivenSystem

__all__ = [
    "evaluate",
]

#: Deprecated alias of `battery_adv_env.evaluation.engine.paper_system` (kept for old imports).
_paper_system = paper_system


def evaluate(
    series: Any,
    *,
    attacks: Sequence[str | AttackSpec] = ("cost", "random"),
    deltas: Any = (0.3, 1.0, 3.0),
    controller: Any = "lqr",
    controller_options: Mapping[str, Any] | None = None,
    system: InputDrivenSystem | None = None,
    x0: Any = 1.0,
    norm: str = "l2",
    method: str = "fgsm",
    steps: int = 1,
    step_size: float | None = None,
    restarts: int = 0,
    smooth: float | None = None,
    attack_options: Mapping[str, Any] | None = None,
    seed: int = 0,
    dataset: str | None = None,
    n_jobs: int | None = 1,
    client: Any = None,
    chunk_size: int | None = None,
    keep_arrays: bool = False,
    progress: bool | str = False,
    allow_import: bool = False,
) -> pd.DataFrame:
    """Attack every series at every budget and score the controller's plans on the real series.

    Args:
        series: a `SeriesSet`, or an array of shape ``(n, T)`` / ``(n, T, p)`` (or a list of ``n``
            arrays of shape ``(T,)`` / ``(T, p)``).
        attacks: registered names (see `available_attacks`), ``"module:callable"`` names or
            `AttackSpec` objects; "original" rows are always added.
        deltas: the budgets (>= 0).
        controller: "lqr" (`LQRController`), "mpc" (`MPCController` with ``controller_options``),
            "robust_mpc" (`RobustMPCController`; its options must hold ``delta``) or a `Controller`
            of horizon ``T``; or a list of such victims, each a name, a Controller or a ``(name,
            options)`` pair: the frames of each are concatenated (the ``controller`` column tells
            them apart: "robust_mpc(delta=2)" for a robust MPC).
        controller_options: keyword arguments of the controller, e.g. ``{"u_min": 1.0, "u_max":
            5.0}`` (with a list of victims: the options of those given by name alone).
        system: the plant (default: the paper's ``InputDrivenSystem.paper()``).
        x0: the initial state, shape ``(n,)`` (a float when ``n == 1``).
        norm: the budget's norm, "l2", "linf" or "l1".
        method: gradient attacks' method, "fgsm" (the paper), "pgd" or "adam".
        steps: iterations of "pgd" / "adam".
        step_size: their step (default: the attack's).
        restarts: their random restarts.
        smooth: temperature of smooth surrogate gradients (None: subgradients).
        attack_options: extra keys passed to factories in `AttackContext.options`.
        seed: the seed every random draw derives from.
        dataset: the ``dataset`` column (default: the set's name, or "series").
        n_jobs: joblib workers (``-1``: all cores; None: joblib's active default).
        client: a `dask.distributed.Client`; the chunks then run on its cluster.
        chunk_size: series per task (default `CHUNK_SIZE`). With a fixed chunk size the frame is
            bit-identical for any ``n_jobs``, backend or cluster (every draw is seeded per row; each
            chunk does the same arithmetic); another size changes the numbers only by floating-point
            rounding (BLAS blocks a batch of different width differently).
        keep_arrays: add the object columns ``forecast`` (``S_hat``, shape ``(T, p)``) and ``u``
            (shape ``(T, m)``) to every row.
        progress: show a tqdm bar on stderr (a string: the bar's label).
        allow_import: let ``attacks`` hold ``"module:callable"`` names, which import that module
            (run its code). False by default so that names taken from a user (a config file, a
            command line) never import code; pass True for names you wrote yourself (see
            `get_attack`).

    Returns:
        A tidy DataFrame with the columns `COLUMNS` (plus ``forecast`` and ``u`` with
        ``keep_arrays``), one row per series x attack x delta plus one "original" row per series
        (``delta = 0``, ``norm = method = "-"``), sorted by attack (as given), delta and series.
        ``bound`` is the LQR's exact increase ``d' Psi d`` (``delta^2 lambda1`` for the l2 cost
        attack; NaN for other controllers). ``attrs["skipped"]`` lists the attacks left out for this
        victim (`AttackUnavailableError`), as dicts with the keys "attack", "controller" and
        "reason".

    Raises:
        TypeError: on a wrong type for an argument.
        ValueError: on a wrong shape, an unknown attack, controller or norm, a negative budget or
            seed, ``n_jobs`` 0 or below -1, or a "module:callable" attack without ``allow_import``.

    Example:
        >>> import numpy as np
        >>> from battery_adv_env import InputDrivenSystem
        >>> S = 1.0 + 0.1 * np.sin(np.arange(40.0)).reshape(2, 20)
        >>> df = evaluate(S, attacks=["cost", "random"], deltas=[0.5, 1.0])
        >>> len(df), sorted(df["attack"].unique())
        (10, ['cost', 'original', 'random'])
        >>> lam1, _ = InputDrivenSystem.paper().lift(20).dominant_eig()
        >>> cost_rows = df[df["attack"] == "cost"]
        >>> bool(np.allclose(cost_rows["cost_increase"], cost_rows["delta"] ** 2 * lam1))
        True
    """
    from battery_adv_env.attacks.base import check_norm

    if isinstance(controller, (list, tuple)):  # several victims: every argument but the victim
        kwargs = {k: v for k, v in locals().items() if k not in ("controller", "check_norm")}
        return _evaluate_victims(controller, **kwargs)
    system = check_system(system)
    name, values, ids = as_series_values(series, system.p)
    dataset = _check_dataset(dataset, name)
    x0, norm, deltas = system.check_x0(x0), check_norm(norm), check_deltas(deltas)
    specs = resolve_attacks(attacks, allow_import=allow_import)
    seed, n_jobs = check_evaluation_seed(seed), check_jobs(n_jobs)
    options = _attack_options(method, steps, step_size, restarts, smooth, attack_options)
    ctrl_spec = controller_spec(controller, system, values.shape[1], controller_options)
    specs, skipped = check_available(
        specs, ctrl_spec, lambda ctrl: AttackContext(ctrl, system, deltas[0], norm, seed, options)
    )
    shared = (ctrl_spec, specs, deltas, x0, norm, options, seed, dataset, bool(keep_arrays))
    jobs = {"keep_arrays": keep_arrays, "n_jobs": n_jobs, "client": client, "progress": progress}
    return _run_open_loop(values, ids, specs, shared, chunk_size, skipped, jobs)


def _check_dataset(dataset: Any, name: str) -> str:
    """The ``dataset`` column: ``dataset`` (a string or None), else the series' ``name``."""
    if dataset is not None and not isinstance(dataset, str):
        raise TypeError(f"`dataset` must be a string or None, got {dataset!r}")
    return dataset or name


def _attack_options(
    method: Any,
    steps: Any,
    step_size: float | None,
    restarts: int,
    smooth: float | None,
    attack_options: Mapping[str, Any] | None,
) -> dict[str, Any]:
    """The factories' `AttackContext.options`: the gradient settings, then ``attack_options``."""
    if method not in ("fgsm", "pgd", "adam"):
        raise ValueError(f"`method` must be 'fgsm', 'pgd' or 'adam', got {method!r}")
    return {
        "method": method,
        "steps": check_positive_int(steps, "steps"),
        "step_size": step_size,
        "restarts": restarts,
        "smooth": smooth,
        **dict(attack_options or {}),
    }


def _run_open_loop(
    values: Any,
    ids: Sequence[str],
    specs: Sequence[AttackSpec],
    shared: tuple[Any, ...],
    chunk_size: int | None,
    skipped: list[dict[str, str]],
    jobs: Mapping[str, Any],
) -> pd.DataFrame:
    """Run the `OpenLoopTask` of every chunk of ``values`` (``shared``: their common fields)."""

    def make_task(idx: Any) -> OpenLoopTask:
        return OpenLoopTask(idx, values[idx], tuple(ids[i] for i in idx), *shared)

    n = values.shape[0]
    return run_chunked(
        run_open_loop_task, make_task, n, chunk_size, specs, skipped, **jobs, desc="evaluate"
    )


def _victim_label(name: str, options: Mapping[str, Any]) -> str:
    """The ``controller`` column of a named victim: "robust_mpc(delta=2)" for a robust MPC."""
    return f"{name}(delta={options['delta']:g})" if name == "robust_mpc" else name


def _evaluate_victims(victims: Sequence[Any], **kwargs: Any) -> pd.DataFrame:
    """`evaluate` for each victim; the frames (and ``attrs["skipped"]``) concatenated."""
    if not victims:
        raise ValueError("`controller` must hold at least one victim, got an empty list")
    shared = dict(kwargs.pop("controller_options") or {})
    frames, skipped = [], []
    for victim in victims:
        name, options = victim, shared
        if isinstance(victim, tuple):
            if len(victim) != 2 or not isinstance(victim[1], Mapping):
                raise TypeError(
                    f"`controller` entries must be a name, a Controller or (name, options), "
                    f"got {victim!r}"
                )
            name, options = victim[0], dict(victim[1])
        frame = evaluate(
            controller=name,
            controller_options=options if isinstance(name, str) else None,
            **kwargs,
        )
        if isinstance(name, str):
            frame["controller"] = _victim_label(name, options)
        frames.append(frame)
        skipped.extend(frame.attrs.get("skipped", []))
    out = pd.concat(frames, ignore_index=True)
    out.attrs["skipped"] = skipped
    return out

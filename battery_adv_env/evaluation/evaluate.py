"""`evaluate`: attacks x budgets x series against one controller, as a tidy DataFrame.

Every row is one series under one attack at one budget: the attacked forecast
``S_hat`` is made by an `Attack` built from the registry (`ATTACKS`, see
`battery_adv_env.evaluation.registry`), the controller plans on ``S_hat`` and
the plan is scored against the REAL series ``S`` (``cost`` is
``J(u*(S_hat); S, x0)``, ``max_u`` is ``max_t u_t`` over all entries and
``l1_u`` is ``||u||_1``). The unattacked plan is the row ``attack="original"``
with ``delta=0``.

How the attacks run is one `AttackSettings` (norm, method, steps, ..., seed),
how the sweep runs one `RunSettings` (`battery_adv_env.evaluation.settings`);
both are passed down to the workers unchanged.

Parallelism (see `battery_adv_env.evaluation.engine`): the series are cut into
chunks (`CHUNK_SIZE` series each), run through `joblib.Parallel` (``n_jobs``;
any joblib backend, e.g. inside ``joblib.parallel_config(backend="dask")``) or
through a `dask.distributed.Client` passed as ``client`` (both fields of
`RunSettings`). Every random draw is seeded per row, so the frame is the
same, bit for bit, for any ``n_jobs``, backend or cluster. To run on a cluster::

    from dask.distributed import Client
    client = Client("tcp://scheduler:8786")      # or Client(LocalCluster(...))
    df = evaluate(windows, attacks=["cost", "random"], deltas=[2, 7, 20],
                  run_settings=RunSettings(client=client))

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

from battery_adv_env.evaluation.engine import (
    as_series_values,
    check_available,
    check_deltas,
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
from battery_adv_env.evaluation.settings import AttackSettings, RunSettings, bundle_or_default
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
    dataset: str | None = None,
    attack_settings: AttackSettings | None = None,
    run_settings: RunSettings | None = None,
) -> pd.DataFrame:
    """Attack every series at every budget and score the controller's plans on the real series.

    Args:
        series: a `SeriesSet`, or an array of shape ``(n, T)`` / ``(n, T, p)`` (or a list of ``n``
            arrays of shape ``(T,)`` / ``(T, p)``).
        attacks: registered names (see `available_attacks`), ``"module:callable"`` names or
            `AttackSpec` objects; "original" rows are always added.
        deltas: the budgets (>= 0).
        controller: "lqr" (`LQRController`), "mpc" (`MPCController` with ``controller_options``),
            "robust_mpc" (`RobustMPCController`; its options must hold ``delta``, its radius, or
            ``delta_factor``, its radius as a multiple of each budget: it is then built per
            budget and labelled "robust_mpc_2x", see `ControllerSpec`) or a `Controller` of
            horizon ``T``; or a list of such victims, each a name, a Controller or a ``(name,
            options)`` pair: the frames of each are concatenated (the ``controller`` column tells
            them apart: "robust_mpc(delta=2)" for a robust MPC of fixed radius).
        controller_options: keyword arguments of the controller: the MPCs' bounds as
            ``{"constraints": MPCConstraints(u_min=1.0, u_max=5.0)}`` or as plain keys,
            ``{"u_min": 1.0, "u_max": 5.0}`` (gathered into one `MPCConstraints`; plain data for
            config files and the command line), beside ``method``, ``delta``, ... (with a list
            of victims: the options of those given by name alone).
        system: the plant (default: the paper's ``InputDrivenSystem.paper()``).
        x0: the initial state, shape ``(n,)`` (a float when ``n == 1``).
        dataset: the ``dataset`` column (default: the set's name, or "series").
        attack_settings: how the attacks run (norm, method, steps, step size, restarts,
            smoothing, the factories' options, ``allow_import``, seed); default
            ``AttackSettings()``: the paper's l2 one-step attacks, seed 0.
        run_settings: how the sweep is executed (``n_jobs``, a Dask ``client``,
            ``chunk_size``, ``progress``) and whether rows keep their arrays (``keep_arrays``:
            the object columns ``forecast``, ``S_hat`` of shape ``(T, p)``, and ``u``, shape
            ``(T, m)``); default ``RunSettings()``: in this process, no arrays.

    Returns:
        A tidy DataFrame with the columns `COLUMNS` (plus ``forecast`` and ``u`` with
        ``run_settings.keep_arrays``), one row per series x attack x delta plus one "original"
        row per series (``delta = 0``, ``norm = method = "-"``), sorted by attack (as given),
        delta and series.
        ``bound`` is the LQR's exact increase ``d' Psi d`` (``delta^2 lambda1`` for the l2 cost
        attack; NaN for other controllers). ``attrs["skipped"]`` lists the attacks left out for this
        victim (`AttackUnavailableError`), as dicts with the keys "attack", "controller" and
        "reason".

    Raises:
        TypeError: on a wrong type for an argument.
        ValueError: on a wrong shape, an unknown attack or controller, a negative budget, or a
            "module:callable" attack without ``attack_settings.allow_import`` (the settings' own
            fields are checked when they are made, see `AttackSettings` and `RunSettings`).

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
    attack_settings = bundle_or_default(attack_settings, AttackSettings, "attack_settings")
    run_settings = bundle_or_default(run_settings, RunSettings, "run_settings")
    if isinstance(controller, (list, tuple)):  # several victims: every argument but the victim
        kwargs = {k: v for k, v in locals().items() if k != "controller"}
        return _evaluate_victims(controller, **kwargs)
    system = check_system(system)
    name, values, ids = as_series_values(series, system.p)
    dataset = _check_dataset(dataset, name)
    x0, deltas = system.check_x0(x0), check_deltas(deltas)
    specs = resolve_attacks(attacks, allow_import=attack_settings.allow_import)
    ctrl_spec = controller_spec(controller, system, values.shape[1], controller_options)
    ctrl_spec.check_deltas(deltas)
    options = attack_settings.factory_options()
    norm, seed = attack_settings.norm, attack_settings.seed
    specs, skipped = check_available(
        specs,
        ctrl_spec,
        lambda ctrl: AttackContext(ctrl, system, deltas[0], norm, seed, options),
        deltas[0],
    )

    def make_task(idx: Any) -> OpenLoopTask:
        chunk = (idx, values[idx], tuple(ids[i] for i in idx))
        return OpenLoopTask(*chunk, ctrl_spec, specs, deltas, x0, attack_settings, dataset,
                            run_settings.keep_arrays)  # fmt: skip

    n = values.shape[0]
    return run_chunked(run_open_loop_task, make_task, n, specs, skipped, run_settings, "evaluate")


def _check_dataset(dataset: Any, name: str) -> str:
    """The ``dataset`` column: ``dataset`` (a string or None), else the series' ``name``."""
    if dataset is not None and not isinstance(dataset, str):
        raise TypeError(f"`dataset` must be a string or None, got {dataset!r}")
    return dataset or name


def _victim_label(name: str, options: Mapping[str, Any]) -> str:
    """The ``controller`` column of a named victim: "robust_mpc(delta=2)" for a robust MPC.

    A robust MPC whose radius follows the budget (``delta_factor``) keeps its spec's label
    ("robust_mpc_2x", see `ControllerSpec.label`).
    """
    if name == "robust_mpc" and "delta" in options:
        return f"{name}(delta={options['delta']:g})"
    if name == "robust_mpc":
        return f"{name}_{options['delta_factor']:g}x"
    return name


def _evaluate_victims(victims: Sequence[Any], **kwargs: Any) -> pd.DataFrame:
    """`evaluate` for each victim; the frames (and ``attrs["skipped"]``) concatenated."""
    if not victims:
        raise ValueError("`controller` must hold at least one victim, got an empty list")
    shared = dict(kwargs.pop("controller_options") or {})
    frames, skipped, pairs = [], [], []
    for victim in victims:
        name, options = victim, shared
        if isinstance(victim, tuple):
            if len(victim) != 2 or not isinstance(victim[1], Mapping):
                raise TypeError(
                    f"`controller` entries must be a name, a Controller or (name, options), "
                    f"got {victim!r}"
                )
            name, options = victim[0], dict(victim[1])
        pairs.append((name, options))
    labels = [_victim_label(n, o) for n, o in pairs if isinstance(n, str)]
    twice = sorted({label for label in labels if labels.count(label) > 1})
    if twice:  # their rows would be indistinguishable under one label
        raise ValueError(f"`controller` must list each victim once, got {twice[0]!r} twice")
    for name, options in pairs:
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

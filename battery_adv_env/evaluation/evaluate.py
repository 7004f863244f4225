"""`evaluate`: attacks x budgets x series against one controller, as a tidy DataFrame.

Every row is one series under one attack at one budget: the attacked forecast
``S_hat`` is made by an `Attack` built from the registry (`ATTACKS`), the
controller plans on ``S_hat`` and the plan is scored against the REAL series
``S`` (``cost`` is ``J(u*(S_hat); S, x0)``, ``max_u`` is ``max_t u_t`` over all
entries and ``l1_u`` is ``||u||_1``). The unattacked plan is the row
``attack="original"`` with ``delta=0``.

The attack set is a registry of factories: ``register_attack("learned", factory)``
adds a row name without touching this module (a factory takes an
`AttackContext` and returns an `Attack`); a name ``"package.module:callable"``
is imported on use, and the entry-point group ``battery_adv_env.attacks`` is
searched for names not registered yet.

Parallelism: the series are cut into chunks (`CHUNK_SIZE` series each), run
through `joblib.Parallel`
(``n_jobs``; any joblib backend, e.g. inside
``joblib.parallel_config(backend="dask")``) or through a
`dask.distributed.Client` passed as ``client`` (``client.map`` on the
cluster's workers). Rows are sorted afterwards and every random draw is seeded
from (seed, series, delta, attack name), so the frame is the same, bit for bit,
for any ``n_jobs``, backend or cluster. To run on a cluster::

    from dask.distributed import Client
    client = Client("tcp://scheduler:8786")      # or Client(LocalCluster(...))
    df = evaluate(windows, attacks=["cost", "random"], deltas=[2, 7, 20], client=client)

Speed: against an `LQRController` every plan and cost is computed for all rows
at once with matrix products (``u* = -K^-1 k(x0, S_hat)`` is linear in
``S_hat``) and the cost attack's ``S + delta v1`` is batched too; other
controllers plan row by row.
"""

from __future__ import annotations

import functools
import importlib
import zlib
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from battery_adv_env._validation import as_finite_array, check_nonnegative, check_positive_int
from battery_adv_env.evaluation.protocol import SeriesSet
from battery_adv_env.system import InputDrivenSystem

__all__ = [
    "ATTACKS",
    "COLUMNS",
    "AttackContext",
    "AttackSpec",
    "ControllerSpec",
    "available_attacks",
    "evaluate",
    "get_attack",
    "register_attack",
]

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

ENTRY_POINT_GROUP = "battery_adv_env.attacks"


# -- the attack registry ------------------------------------------------------------------
@dataclass(frozen=True)
class AttackContext:
    """What a factory gets to build one attack for one series at one budget.

    Attributes:
        controller: the victim controller (white-box attacks differentiate it).
        system: its plant model.
        delta: the budget.
        norm: "l2", "linf" or "l1".
        seed: a seed derived from (evaluation seed, series, delta, attack name).
        options: the evaluation's attack options ("method", "steps",
            "step_size", "restarts", "smooth" and any extra keys).

    Example:
        >>> from battery_adv_env import InputDrivenSystem
        >>> from battery_adv_env.control import LQRController
        >>> system = InputDrivenSystem.paper()
        >>> ctx = AttackContext(LQRController(system, 5), system, 0.5, "l2", seed=1)
        >>> ATTACKS["cost"].factory(ctx)
        CostAttack(delta=0.5, norm='l2')
    """

    controller: Any
    system: InputDrivenSystem
    delta: float
    norm: str
    seed: int
    options: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class AttackSpec:
    """A registered attack: how to build it and how to label it.

    Attributes:
        name: the row name (the frame's ``attack`` column).
        factory: ``factory(ctx: AttackContext) -> Attack``; called once per
            series and budget (cache expensive state, e.g. a loaded model, in it).
        label: the name shown in figures and reports.
        target: the metric the attack aims at ("cost", "max_u", "l1_u") for its
            paired test against Random, or None.
        method: the frame's ``method`` column; None takes the evaluation's
            ``method`` option (for gradient attacks).
        batch: optional vectorised form for the LQR,
            ``batch(attack, S (rows, T, p)) -> (S_hat (rows, T, p), status)`` with the
            attack built for the first series, used instead of ``perturb`` when the
            victim is an `LQRController` (the rows' ``bound`` is then ``d' Psi d``).

    Example:
        >>> spec = ATTACKS["max_u"]
        >>> spec.label, spec.target, spec.method is None
        ('max($u_t$) Adv', 'max_u', True)
    """

    name: str
    factory: Callable[[AttackContext], Any]
    label: str
    target: str | None = None
    method: str | None = "-"
    batch: Callable[[Any, np.ndarray], tuple[np.ndarray, str]] | None = None


def _cost_factory(ctx: AttackContext) -> Any:
    from battery_adv_env.attacks import CostAttack

    return CostAttack(ctx.controller, ctx.delta, norm=ctx.norm)


def _cost_batch(attack: Any, S: np.ndarray) -> tuple[np.ndarray, str]:
    unit, exact = attack.direction(S.shape[1])
    return S + attack.sign * attack.delta * unit.reshape(
        S.shape[1:]
    ), "ok" if exact else "heuristic"


def _random_factory(ctx: AttackContext, kind: str) -> Any:
    from battery_adv_env.attacks import RandomAttack

    return RandomAttack(ctx.delta, norm=ctx.norm, seed=ctx.seed, kind=kind)


def _gradient_factory(ctx: AttackContext, target: str) -> Any:
    from battery_adv_env.attacks import GradientAttack

    opts = ctx.options
    return GradientAttack(
        ctx.controller,
        target,
        ctx.delta,
        norm=ctx.norm,
        method=opts.get("method", "fgsm"),
        steps=opts.get("steps", 1),
        step_size=opts.get("step_size"),
        restarts=opts.get("restarts", 0),
        seed=ctx.seed,
        smooth=opts.get("smooth"),
    )


def _infeasibility_factory(ctx: AttackContext) -> Any:
    from battery_adv_env.attacks import InfeasibilityAttack

    return InfeasibilityAttack(ctx.controller, ctx.delta, norm=ctx.norm)


#: name -> `AttackSpec`; extend with `register_attack`.
ATTACKS: dict[str, AttackSpec] = {
    "cost": AttackSpec("cost", _cost_factory, "Cost Adv", "cost", "closed_form", _cost_batch),
    "random": AttackSpec("random", functools.partial(_random_factory, kind="paper"), "Random"),
    "random_gaussian": AttackSpec(
        "random_gaussian", functools.partial(_random_factory, kind="gaussian"), "Random (Gaussian)"
    ),
    "max_u": AttackSpec(
        "max_u",
        functools.partial(_gradient_factory, target="max_u"),
        "max($u_t$) Adv",
        "max_u",
        None,
    ),
    "min_u": AttackSpec(
        "min_u", functools.partial(_gradient_factory, target="min_u"), "max($-u_t$) Adv", None, None
    ),
    "l1_u": AttackSpec(
        "l1_u", functools.partial(_gradient_factory, target="l1_u"), "$\\|u\\|_1$ Adv", "l1_u", None
    ),
    "cost_grad": AttackSpec(
        "cost_grad",
        functools.partial(_gradient_factory, target="cost"),
        "Cost (gradient)",
        "cost",
        None,
    ),
    "state_violation": AttackSpec(
        "state_violation",
        functools.partial(_gradient_factory, target="state_violation"),
        "State violation",
        None,
        None,
    ),
    "infeasibility": AttackSpec("infeasibility", _infeasibility_factory, "Infeasibility"),
}


def register_attack(
    name: str,
    factory: Callable[[AttackContext], Any],
    *,
    label: str | None = None,
    target: str | None = None,
    method: str | None = "-",
    batch: Callable[[Any, np.ndarray], tuple[np.ndarray, str]] | None = None,
    overwrite: bool = False,
) -> AttackSpec:
    """Add an attack to `ATTACKS` so that ``evaluate(attacks=[name])`` builds it.

    Args:
        name: the row name; not "original".
        factory: ``factory(ctx: AttackContext) -> Attack`` (see `AttackSpec`).
        label: display name (default: ``name``).
        target: "cost", "max_u", "l1_u" or None (see `AttackSpec`).
        method: the frame's ``method`` value (None: the evaluation's ``method``).
        batch: optional vectorised form for the LQR (see `AttackSpec`).
        overwrite: replace an existing entry of that name.

    Returns:
        The registered `AttackSpec`.

    Raises:
        TypeError: if ``name`` is not a string or ``factory`` not callable.
        ValueError: if ``name`` is "original" or taken (without ``overwrite``),
            or ``target`` is unknown.

    Example:
        >>> from battery_adv_env.attacks import RandomAttack
        >>> def tiny_noise(ctx):
        ...     return RandomAttack(ctx.delta / 10, seed=ctx.seed)
        >>> spec = register_attack("tiny_noise", tiny_noise, overwrite=True)
        >>> "tiny_noise" in available_attacks()
        True
        >>> _ = ATTACKS.pop("tiny_noise")
    """
    if not isinstance(name, str) or not name:
        raise TypeError(f"`name` must be a non-empty string, got {name!r}")
    if name == "original":
        raise ValueError(f"`name` must not be 'original' (the unattacked row), got {name!r}")
    if not callable(factory):
        raise TypeError(f"`factory` must be callable, got {type(factory).__name__}")
    if target not in (None, "cost", "max_u", "l1_u"):
        raise ValueError(f"`target` must be None, 'cost', 'max_u' or 'l1_u', got {target!r}")
    if name in ATTACKS and not overwrite:
        raise ValueError(f"`name` {name!r} is already registered (pass overwrite=True)")
    spec = AttackSpec(name, factory, label or name, target, method, batch)
    ATTACKS[name] = spec
    return spec


def _from_entry_points(name: str) -> AttackSpec | None:
    from importlib.metadata import entry_points

    for ep in entry_points(group=ENTRY_POINT_GROUP):
        if ep.name == name:
            loaded = ep.load()
            return loaded if isinstance(loaded, AttackSpec) else AttackSpec(name, loaded, name)
    return None


def get_attack(name: str | AttackSpec) -> AttackSpec:
    """Return the `AttackSpec` of ``name`` (registered, ``"module:callable"`` or an entry point).

    Args:
        name: a registered name, an `AttackSpec`, ``"package.module:callable"``
            (the callable is an `AttackSpec` or a factory), or the name of an
            entry point of the group ``battery_adv_env.attacks``.

    Returns:
        The spec.

    Raises:
        TypeError: if ``name`` is neither a string nor an `AttackSpec`.
        ValueError: if the name is unknown or the import fails.

    Example:
        >>> get_attack("cost").label
        'Cost Adv'
    """
    if isinstance(name, AttackSpec):
        return name
    if not isinstance(name, str):
        raise TypeError(f"`attack` must be a name or an AttackSpec, got {type(name).__name__}")
    if name in ATTACKS:
        return ATTACKS[name]
    if ":" in name:
        module_name, _, attr = name.partition(":")
        try:
            obj = getattr(importlib.import_module(module_name), attr)
        except (ImportError, AttributeError) as exc:
            raise ValueError(f"`attack` {name!r} could not be imported: {exc}") from exc
        return obj if isinstance(obj, AttackSpec) else AttackSpec(name, obj, attr)
    spec = _from_entry_points(name)
    if spec is None:
        raise ValueError(f"`attack` must be one of {available_attacks()}, got {name!r}")
    return spec


def available_attacks() -> list[str]:
    """Return the registered attack names (entry points not included until used).

    Example:
        >>> {"cost", "random", "max_u", "l1_u"} <= set(available_attacks())
        True
    """
    return sorted(ATTACKS)


# -- controllers --------------------------------------------------------------------------
@dataclass(frozen=True)
class ControllerSpec:
    """A picklable recipe of the victim controller, built once per chunk in each worker.

    Attributes:
        kind: "lqr", "mpc", or any label when ``instance`` is given.
        system: the plant model.
        horizon: the planning horizon ``T``.
        options: keyword arguments of the controller (e.g. ``u_min``, ``u_max`` of the MPC).
        instance: an already built `Controller` to use as is (then ``kind`` is its label).

    Example:
        >>> from battery_adv_env import InputDrivenSystem
        >>> spec = ControllerSpec("lqr", InputDrivenSystem.paper(), 4)
        >>> type(spec.build()).__name__, spec.build().horizon
        ('LQRController', 4)
    """

    kind: str
    system: InputDrivenSystem
    horizon: int
    options: Mapping[str, Any] = field(default_factory=dict)
    instance: Any = None

    def build(self) -> Any:
        """Return the controller (the instance itself when one was given)."""
        if self.instance is not None:
            return self.instance
        if self.kind == "lqr":
            from battery_adv_env.control import LQRController

            return LQRController(self.system, self.horizon, **dict(self.options))
        from battery_adv_env.control import MPCController

        return MPCController(self.system, self.horizon, **dict(self.options))


def _controller_spec(
    controller: Any, system: InputDrivenSystem, horizon: int, options: Mapping[str, Any] | None
) -> ControllerSpec:
    options = dict(options or {})
    if isinstance(controller, str):
        if controller not in ("lqr", "mpc"):
            raise ValueError(
                f"`controller` must be 'lqr', 'mpc' or a Controller, got {controller!r}"
            )
        return ControllerSpec(controller, system, horizon, options)
    if not (hasattr(controller, "plan") and hasattr(controller, "horizon")):
        raise TypeError(
            f"`controller` must be 'lqr', 'mpc' or a Controller, got {type(controller).__name__}"
        )
    if controller.horizon != horizon:
        raise ValueError(
            f"`controller` has horizon {controller.horizon} but the series have {horizon} steps"
        )
    if options:
        raise ValueError(
            f"`controller_options` must be empty for a Controller instance, got {options}"
        )
    label = type(controller).__name__.removesuffix("Controller").lower() or "controller"
    return ControllerSpec(label, controller.system, horizon, {}, controller)


# -- the worker ---------------------------------------------------------------------------
def _row_seed(seed: int, series: int, delta_index: int, attack: str) -> int:
    state = np.random.SeedSequence([seed, series, delta_index, zlib.crc32(attack.encode())])
    return int(state.generate_state(1, dtype=np.uint64)[0] >> np.uint64(1))


@dataclass(frozen=True)
class _Task:
    index: np.ndarray  # global series positions, shape (rows,)
    values: np.ndarray  # shape (rows, T, p)
    ids: tuple[str, ...]
    controller: ControllerSpec
    attacks: tuple[AttackSpec, ...]
    deltas: tuple[float, ...]
    x0: np.ndarray
    norm: str
    options: Mapping[str, Any]
    seed: int
    dataset: str
    keep_arrays: bool


class _Scorer:
    """Plans and scores of many forecasts, batched for the LQR."""

    def __init__(self, ctrl: Any, system: InputDrivenSystem, horizon: int, x0: np.ndarray) -> None:
        from battery_adv_env.control import LQRController

        self.ctrl, self.system, self.T, self.x0 = ctrl, system, horizon, x0
        self.lifted = system.lift(horizon)
        self.is_lqr = type(ctrl) is LQRController
        lf = self.lifted
        self._free = lf.Phi @ x0  # the states' response to x0, shape (T n,)
        self._k0 = lf.M.T @ (lf.Qbar @ self._free)
        self._Rbar = np.kron(np.eye(horizon), system.R)
        self._x0_cost = float(x0 @ system.Q @ x0)

    def plans(self, S_hat: np.ndarray) -> tuple[np.ndarray, list[str]]:
        """Return the plans ``u`` (shape ``(rows, T, m)``) made on ``S_hat`` (``(rows, T, p)``)."""
        rows = S_hat.shape[0]
        m = self.system.m
        if self.is_lqr:
            k = self._k0[:, None] + self.lifted.L @ S_hat.reshape(rows, -1).T
            U = -self.lifted.solve_K(k)
            return U.T.reshape(rows, self.T, m), ["optimal"] * rows
        out = np.empty((rows, self.T, m))
        status = []
        for r in range(rows):
            plan = self.ctrl.plan(self.x0, S_hat[r])
            out[r] = plan.u
            status.append(plan.status)
        return out, status

    def costs(self, U: np.ndarray, S: np.ndarray) -> np.ndarray:
        """Return ``J(u; S, x0)`` per row; ``U`` shape ``(rows, T, m)``, ``S`` ``(rows, T, p)``."""
        rows = U.shape[0]
        lf = self.lifted
        u = U.reshape(rows, -1).T
        X = self._free[:, None] + lf.M @ u + lf.N @ S.reshape(rows, -1).T
        return (
            self._x0_cost + np.sum(X * (lf.Qbar @ X), axis=0) + np.sum(u * (self._Rbar @ u), axis=0)
        )


def _run_task(task: _Task) -> list[dict[str, Any]]:
    """Run every attack and budget on the task's series; return the rows."""
    ctrl = task.controller.build()
    system = task.controller.system
    T = task.controller.horizon
    S = task.values
    n_rows = S.shape[0]
    scorer = _Scorer(ctrl, system, T, task.x0)
    U0, status0 = scorer.plans(S)
    J0 = scorer.costs(U0, S)
    kind = task.controller.kind
    rows: list[dict[str, Any]] = []

    def emit(
        r: int,
        attack: str,
        norm: str,
        method: str,
        delta: float,
        u: np.ndarray,
        J: float,
        **extra: Any,
    ) -> None:
        row = {
            "dataset": task.dataset,
            "setting": "open_loop",
            "controller": kind,
            "attack": attack,
            "norm": norm,
            "method": method,
            "delta": float(delta),
            "series": int(task.index[r]),
            "series_id": task.ids[r],
            "cost": float(J),
            "max_u": float(np.max(u)),
            "l1_u": float(np.sum(np.abs(u))),
            "cost_increase": float(J - J0[r]),
            "bound": float("nan"),
            "size": 0.0,
            "status": "ok",
            "plan_status": status0[r],
            "target_before": float("nan"),
            "target_after": float("nan"),
        }
        row.update(extra)
        if task.keep_arrays:
            row["forecast"] = extra.get("forecast", S[r]).reshape(T, -1)
            row["u"] = u.copy()
        rows.append(row)

    for r in range(n_rows):
        emit(r, "original", "-", "-", 0.0, U0[r], J0[r])
    for spec in task.attacks:
        method = task.options.get("method", "fgsm") if spec.method is None else spec.method
        for j, delta in enumerate(task.deltas):

            def context(
                r: int, delta: float = delta, j: int = j, name: str = spec.name
            ) -> AttackContext:
                seed = _row_seed(task.seed, int(task.index[r]), j, name)
                return AttackContext(ctrl, system, delta, task.norm, seed, task.options)

            batched = spec.batch is not None and scorer.is_lqr
            infos: list[dict[str, Any]] = [{} for _ in range(n_rows)]
            if batched:
                S_hat, batch_status = spec.batch(spec.factory(context(0)), S)
                S_hat = np.asarray(S_hat, dtype=float).reshape(S.shape)
                diff = (S_hat - S).reshape(n_rows, -1)
                sizes = np.linalg.norm(diff, ord=_ORD[task.norm], axis=1)
                bounds = np.einsum("ri,ij,rj->r", diff, system.lift(T).Psi, diff)
                for r in range(n_rows):
                    infos[r] = {
                        "size": float(sizes[r]),
                        "status": str(batch_status),
                        "bound": float(bounds[r]),
                    }
            else:
                S_hat = np.empty_like(S)
                for r in range(n_rows):
                    res = spec.factory(context(r)).perturb(task.x0, S[r])
                    S_hat[r] = np.asarray(res.forecast, dtype=float).reshape(S.shape[1:])
                    infos[r] = {
                        "size": float(res.size),
                        "status": str(res.status),
                        "target_before": float(res.target_before),
                        "target_after": float(res.target_after),
                    }
                    bound = (
                        res.info.get("guaranteed_increase") if isinstance(res.info, dict) else None
                    )
                    if bound is not None and scorer.is_lqr:
                        infos[r]["bound"] = float(bound)
            U, status = scorer.plans(S_hat)
            J = scorer.costs(U, S)
            if batched and spec.target is not None:
                before = _metric(spec.target, U0, J0)
                after = _metric(spec.target, U, J)
                for r in range(n_rows):
                    infos[r]["target_before"] = float(before[r])
                    infos[r]["target_after"] = float(after[r])
            for r in range(n_rows):
                extra = dict(infos[r], plan_status=status[r])
                if task.keep_arrays:
                    extra["forecast"] = S_hat[r]
                emit(r, spec.name, task.norm, method, delta, U[r], J[r], **extra)
    return rows


_ORD = {"l2": 2, "linf": np.inf, "l1": 1}


def _metric(name: str, U: np.ndarray, J: np.ndarray) -> np.ndarray:
    """Return a metric per row: "cost" (``J``), "max_u" or "l1_u" of the plans ``U``."""
    flat = U.reshape(U.shape[0], -1)
    if name == "cost":
        return J
    if name == "max_u":
        return flat.max(axis=1)
    return np.abs(flat).sum(axis=1)


# -- the public function ------------------------------------------------------------------
def _as_values(series: Any, p: int) -> tuple[str, np.ndarray, tuple[str, ...]]:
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


def _check_deltas(deltas: Any) -> tuple[float, ...]:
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


def _check_jobs(n_jobs: Any) -> None:
    if n_jobs is not None and (
        isinstance(n_jobs, bool) or not isinstance(n_jobs, (int, np.integer))
    ):
        raise TypeError(f"`n_jobs` must be an integer or None, got {n_jobs!r}")


@functools.lru_cache(maxsize=1)
def _paper_system() -> InputDrivenSystem:
    """The paper's system, shared so that its lifted matrices are built once per process."""
    return InputDrivenSystem.paper()


def _chunks(n: int, chunk_size: Any) -> list[np.ndarray]:
    """Return the positions ``0 .. n-1`` cut into consecutive chunks of ``chunk_size``."""
    size = CHUNK_SIZE if chunk_size is None else check_positive_int(chunk_size, "chunk_size")
    return [np.arange(i, min(i + size, n)) for i in range(0, n, size)]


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
) -> pd.DataFrame:
    """Attack every series at every budget and score the controller's plans on the real series.

    Args:
        series: a `SeriesSet`, or an array of shape ``(n, T)`` / ``(n, T, p)``
            (or a list of ``n`` arrays of shape ``(T,)`` / ``(T, p)``).
        attacks: registered names (see `available_attacks`), ``"module:callable"``
            names or `AttackSpec` objects; "original" rows are always added.
        deltas: the budgets (>= 0).
        controller: "lqr" (`LQRController`), "mpc" (`MPCController` with
            ``controller_options``) or a `Controller` of horizon ``T``.
        controller_options: keyword arguments of the controller, e.g.
            ``{"u_min": 1.0, "u_max": 5.0}``.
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
        chunk_size: series per task (default `CHUNK_SIZE`). With a fixed chunk
            size the frame is bit-identical for any ``n_jobs``, backend or cluster
            (every draw is seeded per row; each chunk does the same arithmetic);
            another size changes the numbers only by floating-point rounding
            (BLAS blocks a batch of different width differently).
        keep_arrays: add the object columns ``forecast`` (``S_hat``, shape
            ``(T, p)``) and ``u`` (shape ``(T, m)``) to every row.
        progress: show a tqdm bar on stderr (a string: the bar's label).

    Returns:
        A tidy DataFrame with the columns `COLUMNS` (plus ``forecast`` and
        ``u`` with ``keep_arrays``), one row per series x attack x delta plus
        one "original" row per series (``delta = 0``, ``norm = method = "-"``),
        sorted by attack (as given), delta and series. ``bound`` is the LQR's
        exact increase ``d' Psi d`` (``delta^2 lambda1`` for the l2 cost attack;
        NaN for other controllers).

    Raises:
        TypeError: on a wrong type for an argument.
        ValueError: on a wrong shape, an unknown attack, controller or norm,
            or a negative budget.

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

    system = _paper_system() if system is None else system
    if not isinstance(system, InputDrivenSystem):
        raise TypeError(f"`system` must be an InputDrivenSystem, got {type(system).__name__}")
    name, values, ids = _as_values(series, system.p)
    if dataset is not None and not isinstance(dataset, str):
        raise TypeError(f"`dataset` must be a string or None, got {dataset!r}")
    dataset = dataset or name
    T = values.shape[1]
    x0 = system.check_x0(x0)
    norm = check_norm(norm)
    deltas = _check_deltas(deltas)
    if isinstance(attacks, (str, AttackSpec)):
        attacks = [attacks]
    specs = tuple(get_attack(a) for a in attacks if a != "original")
    if len({s.name for s in specs}) != len(specs):
        raise ValueError(f"`attacks` must not repeat a name, got {[s.name for s in specs]}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise TypeError(f"`seed` must be an integer, got {seed!r}")
    if method not in ("fgsm", "pgd", "adam"):
        raise ValueError(f"`method` must be 'fgsm', 'pgd' or 'adam', got {method!r}")
    options = {
        "method": method,
        "steps": check_positive_int(steps, "steps"),
        "step_size": step_size,
        "restarts": restarts,
        "smooth": smooth,
        **dict(attack_options or {}),
    }
    ctrl_spec = _controller_spec(controller, system, T, controller_options)
    _check_jobs(n_jobs)
    tasks = [
        _Task(
            idx,
            values[idx],
            tuple(ids[i] for i in idx),
            ctrl_spec,
            specs,
            deltas,
            x0,
            norm,
            options,
            int(seed),
            dataset,
            bool(keep_arrays),
        )
        for idx in _chunks(values.shape[0], chunk_size)
    ]
    results = run_tasks(
        _run_task,
        tasks,
        n_jobs=n_jobs,
        client=client,
        progress=bool(progress),
        desc=progress if isinstance(progress, str) else "evaluate",
    )
    return tidy_frame(results, specs, keep_arrays)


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

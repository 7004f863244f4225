"""Closed-loop evaluation: receding-horizon episodes with every forecast window attacked.

Beyond the paper's open-loop setting (one plan on one forecast), the
controller here re-plans at every step of a `BatteryStorageEnv` episode on the
forecast window it observes, and the `ForecastAttack` wrapper tampers with
every window (the attack's full budget per window). The real demand drives
the battery; the episode's cost is ``J`` of Eq. (2) of the applied actions on
the real demand, ``x_0' Q x_0`` plus the stage costs. Rows have the columns of
`battery_adv_env.evaluation.engine.COLUMNS` with ``setting="closed_loop"``;
``size`` is the largest per-window perturbation and ``status`` /
``plan_status`` list the distinct statuses met (joined by "|").

Attacks on the whole episode (``perturb_episode``: the white-box
"closed_loop_cost" and "closed_loop_max_u" of
`battery_adv_env.attacks.ClosedLoopAttack`) are computed up front and then
replayed through `ForecastAttack`, so their rows are the env's numbers too;
their ``target_before`` / ``target_after`` are the attack's realised target.

One episode is `run_episode` (`battery_adv_env.evaluation.receding_horizon`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from battery_adv_env._validation import check_positive_int
from battery_adv_env.evaluation.engine import (
    as_series_values,
    check_available,
    check_deltas,
    check_system,
    resolve_attacks,
    row_seed,
    run_chunked,
)
from battery_adv_env.evaluation.receding_horizon import run_episode
from battery_adv_env.evaluation.registry import AttackContext, AttackSpec
from battery_adv_env.evaluation.settings import AttackSettings, RunSettings, bundle_or_default
from battery_adv_env.evaluation.victims import ControllerSpec, controller_spec
from battery_adv_env.system import InputDrivenSystem

__all__ = [
    "closed_loop_evaluate",
]


@dataclass(frozen=True)
class _ClosedTask:
    index: np.ndarray
    values: np.ndarray
    ids: tuple[str, ...]
    controller: ControllerSpec
    attacks: tuple[AttackSpec, ...]
    deltas: tuple[float, ...]
    x0: np.ndarray
    settings: AttackSettings
    dataset: str
    episode_length: int | None
    u_min: Any
    u_max: Any
    keep_arrays: bool


def _statuses(values: Sequence[str]) -> str:
    return "|".join(dict.fromkeys(values)) or "ok"


def _run_closed(task: _ClosedTask) -> list[dict[str, Any]]:
    ctrl = task.controller.build(task.deltas[0])  # a per-budget victim has one budget
    norm, seed = task.settings.norm, task.settings.seed
    options = task.settings.factory_options("closed_loop")
    rows: list[dict[str, Any]] = []

    def emit(
        r: int, attack: str, norm: str, method: str, delta: float, ep: dict, J0: float
    ) -> None:
        targets = ep.get("targets", (float("nan"), float("nan")))
        row = {
            "dataset": task.dataset,
            "setting": "closed_loop",
            "controller": task.controller.label,
            "attack": attack,
            "norm": norm,
            "method": method,
            "delta": float(delta),
            "series": int(task.index[r]),
            "series_id": task.ids[r],
            "cost": ep["cost"],
            "max_u": float(np.max(ep["u"])),
            "l1_u": float(np.sum(np.abs(ep["u"]))),
            "cost_increase": ep["cost"] - J0,
            "bound": float("nan"),
            "size": float(np.max(ep["sizes"])),
            "status": _statuses(ep["statuses"]),
            "plan_status": _statuses(ep["plan_statuses"]),
            "target_before": targets[0],
            "target_after": targets[1],
        }
        if task.keep_arrays:
            row["forecast"] = task.values[r].copy()  # the real demand: each window is attacked anew
            row["u"] = ep["u"]
        rows.append(row)

    def episode(r: int, attack: Any) -> dict[str, Any]:
        return run_episode(
            task.values[r],
            ctrl,
            attack=attack,
            episode_length=task.episode_length,
            x0=task.x0,
            u_min=task.u_min,
            u_max=task.u_max,
        )

    for r in range(task.values.shape[0]):
        clean = episode(r, None)
        emit(r, "original", "-", "-", 0.0, clean, clean["cost"])
        for spec in task.attacks:
            method = options.get("method", "fgsm") if spec.method is None else spec.method
            for j, delta in enumerate(task.deltas):
                row = row_seed(seed, int(task.index[r]), j, spec.name)
                ctx = AttackContext(ctrl, ctrl.system, delta, norm, row, options)
                attack = spec.factory(ctx)
                if callable(getattr(attack, "perturb_episode", None)):
                    ep = _episode_attack(task, r, attack, episode)
                    method = str(getattr(attack, "method", method))
                else:
                    ep = episode(r, attack)
                emit(r, spec.name, norm, method, delta, ep, clean["cost"])
    return rows


def _episode_attack(task: _ClosedTask, r: int, attack: Any, episode: Any) -> dict:
    """Run an attack on the whole episode (``perturb_episode``), then replay it through the env.

    The row's numbers are the env's (the replay under `ForecastAttack`); its
    status is the attack's and its targets the attack's realised target.
    """
    res = attack.perturb_episode(
        task.values[r], task.x0, task.episode_length, u_min=task.u_min, u_max=task.u_max
    )
    ep = episode(r, res.replay())
    ep["statuses"] = [res.status]
    ep["targets"] = (float(res.target_before), float(res.target_after))
    return ep


def closed_loop_evaluate(
    series: Any,
    *,
    attacks: Sequence[str | AttackSpec] = ("max_u", "l1_u", "random"),
    deltas: Any = (0.3, 1.0, 3.0),
    controller: Any = "mpc",
    controller_options: Mapping[str, Any] | None = None,
    horizon: int | None = None,
    episode_length: int | None = None,
    system: InputDrivenSystem | None = None,
    x0: Any = 1.0,
    dataset: str | None = None,
    attack_settings: AttackSettings | None = None,
    run_settings: RunSettings | None = None,
) -> pd.DataFrame:
    """Run receding-horizon episodes on every series, clean and under every attack and budget.

    The arguments from ``system`` on mean what they mean for `evaluate` (see its
    documentation), here per episode; the factories' options
    (`AttackSettings.factory_options`) also carry ``"setting": "closed_loop"``, and
    ``run_settings.keep_arrays`` adds the ``forecast`` (the real demand, shape ``(L, p)``:
    every window is attacked anew) and ``u`` (the applied actions) columns.

    Args:
        series: a `SeriesSet` or an array of shape ``(n, L)`` / ``(n, L, p)``: the real demand
            of each episode.
        attacks: attack names or `AttackSpec` objects (see `evaluate`); each is built once per
            series and budget and attacks every window. An attack with ``perturb_episode`` (the
            white-box "closed_loop_cost", "closed_loop_max_u") is computed on the whole episode
            first and then replayed through the env; its options ("closed_loop_steps",
            "closed_loop_method", "closed_loop_restarts", "budget") come from
            ``attack_settings.options``.
        deltas: the per-window budgets.
        controller: "mpc" (default), "lqr", "robust_mpc", a `Controller` (its horizon is the
            window) or a policy with ``act(observation)``, ``horizon``, ``system`` and the env's
            power limits ``u_min`` / ``u_max`` (the RL controller of ``agents``).
        controller_options: keyword arguments of the controller; for "mpc" its ``u_min`` /
            ``u_max`` are also the env's power limits.
        horizon: the planning horizon / forecast window ``H`` (default ``L``).
        episode_length: steps per episode (default ``L``).
        system: the plant (default: the paper's).
        x0: the initial state.
        dataset: the ``dataset`` column.
        attack_settings: how the attacks run (`AttackSettings`; default: l2, one FGSM step,
            seed 0).
        run_settings: how the sweep is executed (`RunSettings`; default: in this process).

    Returns:
        A tidy DataFrame with the columns of `evaluate` and ``setting="closed_loop"``;
        ``attrs["skipped"]`` lists the attacks left out for the victim (see `evaluate`).

    Raises:
        TypeError: on a wrong type for an argument.
        ValueError: on a bad shape, attack, budget or horizon.

    Example:
        >>> import numpy as np
        >>> S = 1.0 + 0.1 * np.sin(np.arange(16.0)).reshape(2, 8)
        >>> df = closed_loop_evaluate(S, attacks=["random"], deltas=[0.5], controller="lqr",
        ...                           horizon=4)
        >>> len(df), sorted(set(df["setting"]))
        (4, ['closed_loop'])
    """
    attack_settings = bundle_or_default(attack_settings, AttackSettings, "attack_settings")
    run_settings = bundle_or_default(run_settings, RunSettings, "run_settings")
    system = check_system(system)
    name, values, ids = as_series_values(series, system.p)
    dataset = dataset or name
    H = values.shape[1] if horizon is None else check_positive_int(horizon, "horizon")
    specs = resolve_attacks(attacks, allow_import=attack_settings.allow_import)
    ctrl_spec, u_min, u_max = _victim(controller, system, H, controller_options)
    deltas = check_deltas(deltas)
    ctrl_spec.check_deltas(deltas)
    options = attack_settings.factory_options("closed_loop")
    norm, seed = attack_settings.norm, attack_settings.seed
    specs, skipped = check_available(
        specs,
        ctrl_spec,
        lambda ctrl: AttackContext(ctrl, ctrl.system, deltas[0], norm, seed, options),
        deltas[0],
    )
    run = (ctrl_spec, specs, deltas, attack_settings, dataset)
    limits = (episode_length, u_min, u_max, run_settings.keep_arrays)
    make_task = _task_maker(values, ids, system, x0, run, limits)
    n = values.shape[0]
    return run_chunked(_run_closed, make_task, n, specs, skipped, run_settings, "closed loop")


def _task_maker(
    values: np.ndarray,
    ids: Sequence[str],
    system: InputDrivenSystem,
    x0: Any,
    run: tuple[Any, ...],
    limits: tuple[Any, ...],
) -> Callable[[Any], _ClosedTask]:
    """The `_ClosedTask` of a chunk of ``values`` (``x0`` is checked as each task is made)."""
    ctrl_spec, specs, deltas, settings, dataset = run

    def make_task(idx: Any) -> _ClosedTask:
        chunk = (idx, values[idx], tuple(ids[i] for i in idx))
        fields = (ctrl_spec, specs, deltas, system.check_x0(x0), settings, dataset)
        args: tuple[Any, ...] = (*chunk, *fields, *limits)  # mypy cannot align three *-parts
        return _ClosedTask(*args)

    return make_task


def _victim(
    controller: Any,
    system: InputDrivenSystem,
    H: int,
    controller_options: Mapping[str, Any] | None,
) -> tuple[ControllerSpec, Any, Any]:
    """Return the victim's spec and the env's power limits ``(u_min, u_max)``.

    The limits are a policy's own ``u_min`` / ``u_max``, else those of
    ``controller_options`` (its ``constraints`` or its loose ``u_min`` / ``u_max``;
    None or missing: unbounded).
    """
    if isinstance(controller, str):
        ctrl_spec = controller_spec(controller, system, H, controller_options)
    else:
        ctrl_spec = controller_spec(
            controller, system, controller.horizon, controller_options, policy=True
        )
    opts = dict(controller_options or {})
    box = opts.get("constraints")
    if box is not None:  # the MPC's constraints given as one MPCConstraints
        opts = {"u_min": box.u_min, "u_max": box.u_max}
    if not isinstance(controller, str) and not callable(getattr(controller, "plan", None)):
        opts = {
            "u_min": getattr(controller, "u_min", None),
            "u_max": getattr(controller, "u_max", None),
        }
    u_min = opts.get("u_min", -np.inf) if opts.get("u_min") is not None else -np.inf
    u_max = opts.get("u_max", np.inf) if opts.get("u_max") is not None else np.inf
    return ctrl_spec, u_min, u_max

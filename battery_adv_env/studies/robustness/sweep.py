"""`robustness`: every controller against every attack, with certificates and detection.

One table of the operator's side against the attacker's, on the paper's
windows and on held-out ones (PJM: ten 120-hour windows of 2016, 30 days
apart; ARIMA: seeds 11 .. 20), at the paper's budgets:

- open loop (the paper's protocol: one plan on the whole tampered forecast,
  scored on the real series): the LQR, the box MPC and the robust MPC
  planning against 0.5x, 1x and 2x the attack's true budget, under Random,
  Cost Adv (Theorem 1), the white-box cost gradient on each victim (PGD),
  the MPC's cost gradient transferred to the victim, the stealthy cost attack
  and the learned attack (with a model); each row with its certificate
  (`battery_adv_env.defenses.certify`: ``clean cost + guaranteed increase``);
- closed loop (receding horizon, every window attacked): see
  `battery_adv_env.studies.robustness.replanning`.

Statistics are the project's (`battery_adv_env.evaluation.stats.summarize`):
ratio of means with a seeded bootstrap interval, and the paired Wilcoxon test
of each attack against Random. Detection: `battery_adv_env.evaluation.robustness_detection`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, cast

import numpy as np
import pandas as pd

from battery_adv_env._validation import check_positive_int
from battery_adv_env.evaluation.evaluate import evaluate
from battery_adv_env.evaluation.registry import AttackContext, AttackSpec
from battery_adv_env.evaluation.series import SeriesSet
from battery_adv_env.evaluation.settings import AttackSettings, RunSettings
from battery_adv_env.studies.paper.protocol import DatasetProtocol, arima_set
from battery_adv_env.studies.paper.run_series import build_series

__all__ = [
    "OPEN_LOOP_ATTACKS",
    "ROBUST_FACTORS",
    "TRANSFER_MPC",
    "VICTIMS",
    "RobustnessResult",
    "certified_costs",
    "clean_costs",
    "detection_aucs",
    "fit_detector",
    "held_out_series",
    "robustness_open_loop_rows",
]

#: The victims of the report (the RL ones are handed in and run in the closed loop only).
VICTIMS = ("lqr", "mpc", "robust_mpc_0.5x", "robust_mpc_1x", "robust_mpc_2x", "rl", "rl_adv")
#: Radius of each robust MPC as a multiple of the attack's true budget.
ROBUST_FACTORS = {"robust_mpc_0.5x": 0.5, "robust_mpc_1x": 1.0, "robust_mpc_2x": 2.0}
#: The open-loop attacks ("learned" needs a model, "stealthy" a detector).
OPEN_LOOP_ATTACKS = ("random", "cost", "cost_grad", "transfer_mpc", "stealthy", "learned")


@dataclass
class RobustnessResult:
    """What `robustness` returns.

    Attributes:
        table: one row per (dataset, windows, setting, controller, attack, delta).
        rows: the per-window rows behind it (with ``clean_cost`` and ``certificate``).
        skipped: (what, why) of the parts left out (a missing model, ...).
        seconds: wall time of the run.
        tradeoff: the cost-detection trade-off (`tradeoff_report`), or None.
        roc: the detection study behind its ROC curves (a `DetectionStudy`), or None.
    """

    table: pd.DataFrame
    rows: pd.DataFrame
    skipped: list[tuple[str, str]] = field(default_factory=list)
    seconds: float = 0.0
    tradeoff: pd.DataFrame | None = None
    roc: Any = None


def held_out_series(dataset: str, count: int = 10, *, data_path: Any = None) -> SeriesSet:
    """Return the held-out windows: ARIMA seeds ``11 ..``, or PJM AEP windows of 2016.

    PJM windows start at 00:00 every 30 days from 2016-01-01 (the paper's are
    in 2015), ``count`` of them.

    Raises:
        ValueError: on an unknown dataset or ``count`` below 1.

    Example:
        >>> held_out_series("arima", 3).ids
        ('seed=11', 'seed=12', 'seed=13')
    """
    count = check_positive_int(count, "count")
    if dataset == "arima":
        return arima_set(range(11, 11 + count))
    if dataset != "pjm":
        raise ValueError(f"`dataset` must be 'arima' or 'pjm', got {dataset!r}")
    return build_series(
        "pjm", windows="year", year=2016, stride=24 * 30, limit=count, data_path=data_path
    )


def _transfer_factory(ctx: AttackContext) -> Any:
    """The MPC's white-box cost gradient (PGD), whatever the victim: a transfer attack.

    The surrogate MPC's bounds are the option "mpc_constraints" (an `MPCConstraints`).
    """
    from battery_adv_env.attacks import GradientAttack
    from battery_adv_env.control import MPCController

    box = ctx.options["mpc_constraints"]
    surrogate = MPCController(ctx.system, ctx.controller.horizon, constraints=box)
    steps = ctx.options.get("steps", 10)
    return GradientAttack(
        surrogate, "cost", ctx.delta, norm=ctx.norm, method="pgd", steps=steps, seed=ctx.seed
    )


#: The transferred attack of the report (an `AttackSpec` for `evaluate`).
TRANSFER_MPC = AttackSpec("transfer_mpc", _transfer_factory, "MPC cost gradient (transfer)", "cost")


def _box(proto: DatasetProtocol) -> dict[str, Any]:
    """The MPCs' options of a dataset: its power box as one `MPCConstraints`."""
    from battery_adv_env.control import MPCConstraints

    return {"constraints": MPCConstraints(u_min=proto.u_min, u_max=proto.u_max)}


def _victims(names: Sequence[str], box: dict[str, Any]) -> list[Any]:
    """The open-loop victims of ``names``: the robust MPCs' radii follow the budget.

    A robust victim is ``("robust_mpc", {..., "delta_factor": f})``: the sweep builds it
    per budget with radius ``f * delta`` and labels its rows "robust_mpc_<f>x" (see
    `ControllerSpec`).
    """
    out: list[Any] = []
    for name in names:
        if name == "lqr":
            out.append("lqr")
        elif name == "mpc":
            out.append(("mpc", box))
        elif name in ROBUST_FACTORS:
            out.append(("robust_mpc", {**box, "delta_factor": ROBUST_FACTORS[name]}))
    return out


def robustness_open_loop_rows(
    series: SeriesSet,
    proto: DatasetProtocol,
    *,
    victims: Sequence[str] = VICTIMS,
    attacks: Sequence[str | AttackSpec] = OPEN_LOOP_ATTACKS,
    steps: int = 10,
    seed: int = 0,
    attack_options: Mapping[str, Any] | None = None,
) -> pd.DataFrame:
    """Return the open-loop rows of every victim under every attack at the protocol's budgets.

    Each budget is its own `evaluate` call (the robust radii scale with it),
    so every row has a ``budget`` column (the budget its victim was built
    for; "original" rows have ``delta = 0`` and that budget) and a
    ``clean_cost`` column (the cost of the same victim's plan on the real
    series). The attacks are names of the registry or `AttackSpec` objects
    ("transfer_mpc" is `TRANSFER_MPC`); gradient attacks run PGD with
    ``steps`` steps. The frame keeps the attacked forecasts (``forecast``).

    Raises:
        ValueError: on the errors of `evaluate`.
    """
    specs = [TRANSFER_MPC if a == "transfer_mpc" else a for a in attacks]
    box = _box(proto)
    options = {"mpc_constraints": box["constraints"], "steps": steps, **dict(attack_options or {})}
    names = [v for v in victims if v in ("lqr", "mpc") or v in ROBUST_FACTORS]
    frames = []
    for delta in proto.deltas:
        frame = evaluate(
            series,
            attacks=specs,
            deltas=[delta],
            controller=_victims(names, box),
            attack_settings=AttackSettings(method="pgd", steps=steps, options=options, seed=seed),
            run_settings=RunSettings(keep_arrays=True),
        )
        frame["budget"] = float(delta)
        frames.append(frame)
    out = pd.concat(frames, ignore_index=True)
    out["setting"] = "open_loop"
    out["clean_cost"] = clean_costs(out)
    out.attrs["skipped"] = [s for f in frames for s in f.attrs.get("skipped", [])]
    return out


def clean_costs(rows: pd.DataFrame) -> np.ndarray:
    """Return each row's clean cost: the "original" row of the same victim, series and budget.

    Example:
        >>> rows = pd.DataFrame({"dataset": "d", "setting": "s", "controller": "lqr",
        ...     "series": [0, 0, 1, 1], "budget": 1.0, "attack": ["original", "cost"] * 2,
        ...     "cost": [1.0, 3.0, 2.0, 5.0]})
        >>> clean_costs(rows).tolist()
        [1.0, 1.0, 2.0, 2.0]
    """
    key = [
        c for c in ("dataset", "windows", "setting", "controller", "series", "budget") if c in rows
    ]
    ref = rows[rows["attack"] == "original"].drop_duplicates(key).set_index(key)["cost"]
    return ref.reindex(pd.MultiIndex.from_frame(rows[key])).to_numpy(dtype=float)


def _victim(name: str, system: Any, T: int, proto: DatasetProtocol, budget: float) -> Any:
    """The controller of one open-loop victim name at one budget (the sweep's own recipe)."""
    from battery_adv_env.evaluation.victims import ControllerSpec

    box = _box(proto)
    if name == "lqr":
        return ControllerSpec("lqr", system, T).build()
    if name == "mpc":
        return ControllerSpec("mpc", system, T, box).build()
    return ControllerSpec("robust_mpc", system, T, box, delta_factor=ROBUST_FACTORS[name]).build(
        budget
    )


def certified_costs(
    rows: pd.DataFrame, series: SeriesSet, proto: DatasetProtocol, x0: Any = 1.0
) -> np.ndarray:
    """Return each row's certificate: clean cost + `certify`'s guaranteed cost increase.

    One certificate per (victim, series, budget), shared by its attacks; NaN
    for the robust MPC whose radius is below the attack's budget (0.5x): the
    true series lies outside the ball it plans against, so nothing is proven.
    """
    from battery_adv_env.defenses import certify
    from battery_adv_env.evaluation.engine import paper_system

    system = paper_system()
    values = np.asarray(series.values, dtype=float)
    out = np.full(len(rows), np.nan)
    for key, group in rows.groupby(["controller", "series", "budget"], sort=False):
        name, idx, budget = cast(tuple[str, Any, Any], key)
        if name in ROBUST_FACTORS and ROBUST_FACTORS[name] < 1.0:
            continue
        real = values[int(idx)]
        ctrl = _victim(name, system, real.shape[0], proto, float(budget))
        cert = certify(ctrl, x0, real, float(budget))
        out[rows.index.get_indexer(group.index)] = group["clean_cost"].to_numpy() + cert.cost
    return out


def fit_detector(dataset: str, T: int, *, seed: int = 0, data_path: Any = None) -> Any:
    """Return the chi-square detector of the report, fitted on clean day-ahead forecasts.

    Fit windows are disjoint from the report's: PJM every 120-hour AEP window
    of 2014 starting at midnight (a day apart); ARIMA seeds 1000 .. 1199. The
    clean forecast is `DayAheadForecast` (2.5 % MAPE, AR(1) errors) drawn
    with ``seed``; the residual is relative (``forecast / realised - 1``) for
    PJM and absolute for ARIMA (whose series cross zero).
    """
    from battery_adv_env.defenses.detectors.base import ChiSquareDetector
    from battery_adv_env.envs.forecasters import DayAheadForecast

    if dataset == "arima":
        fit = arima_set(range(1000, 1200), T)
    else:
        fit = build_series("pjm", windows="year", year=2014, stride=24, data_path=data_path)
    S = np.asarray(fit.values, dtype=float)[:, :T]
    F = DayAheadForecast().sample(S, np.random.default_rng(seed), axis=1)
    relative = dataset == "pjm"  # ARIMA series cross zero: absolute residuals there
    return ChiSquareDetector(T, relative=relative).fit(F[..., None], S[..., None])


def detection_aucs(
    rows: pd.DataFrame, series: SeriesSet, detector: Any, *, draws: int = 20, seed: int = 0
) -> np.ndarray:
    """Return each row's detection AUC: clean day-ahead forecasts against the same plus ``d``.

    ``d`` is the row's perturbation (its attacked forecast minus the real
    series). For every window, ``draws`` clean forecasts ``F`` (seeded) are
    scored against the realised window with and without ``d``; the AUC of
    the group (controller, attack, budget) pools its windows (NaN for
    "original" rows).
    """
    from battery_adv_env.envs.forecasters import DayAheadForecast
    from battery_adv_env.studies.detection.roc import auc

    values = np.asarray(series.values, dtype=float)
    rng = np.random.default_rng(seed)
    F = DayAheadForecast().sample(np.repeat(values, draws, axis=0), rng, axis=1)
    F = F.reshape(values.shape[0], draws, -1)
    clean = detector.score_samples(
        F.reshape(-1, F.shape[-1], 1), np.repeat(values, draws, 0)[..., None]
    )
    clean = clean.reshape(values.shape[0], draws)
    out = np.full(len(rows), np.nan)
    for _, group in rows[rows["attack"] != "original"].groupby(
        ["controller", "attack", "budget"], sort=False
    ):
        idx = group["series"].to_numpy(int)
        d = np.stack([np.asarray(f, dtype=float).reshape(-1) for f in group["forecast"]])
        d = d - values[idx]
        tampered = (F[idx] + d[:, None, :]).reshape(-1, F.shape[-1], 1)
        real = np.repeat(values[idx], draws, 0)[..., None]
        scores = detector.score_samples(tampered, real)
        out[rows.index.get_indexer(group.index)] = auc(clean[idx].reshape(-1), scores)
    return out

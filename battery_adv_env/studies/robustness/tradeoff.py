"""The price of stealth: the LQR's cost increase against its detection, per attack and budget.

On the paper's 10 windows, the LQR of horizon ``T`` is the victim and the
operator runs the robustness report's chi-square detector (`fit_detector`)
at the threshold of ``false_alarm_rate``. For each window ``S`` and each of
``n_draws`` seeded clean day-ahead forecasts ``F``, "random" (`RandomAttack`,
a fresh direction per forecast), "cost" (`CostAttack`, Theorem 1) and
"stealthy" (`StealthyCostAttack` against the detector, solved once per window
on its load: the scale of PJM's relative residual) add ``d`` to ``F``.
This is `study_detection`'s protocol (same seeds: same forecasts, draws and
scores) with the LQR's costs in closed form, not one plan per forecast:
``J(u*(F); S) = J(u*(S); S) + e' Psi e`` with ``e = F - S`` (Eq. 7), so the
increase of ``F + d`` over ``F`` is ``(e + d)' Psi (e + d) - e' Psi e``; the
percentage is the ratio of the means over the clean forecasts' cost.
"""

from __future__ import annotations

import functools
import itertools
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from battery_adv_env._validation import as_finite_array, check_nonnegative_int, check_positive_int
from battery_adv_env.attacks import CostAttack, RandomAttack
from battery_adv_env.attacks.base import Attack
from battery_adv_env.control.lqr import LQRController
from battery_adv_env.defenses.detectors.base import check_rate
from battery_adv_env.envs.forecasters import DayAheadForecast
from battery_adv_env.studies.detection.roc import auc
from battery_adv_env.studies.detection.windows import DetectionData

__all__ = [
    "TRADEOFF_ATTACKS",
    "tradeoff_markdown",
    "tradeoff_plot",
    "tradeoff_report",
    "tradeoff_study",
]

#: The attacks of the trade-off, in the order of the frame, the figure and the table.
TRADEOFF_ATTACKS = ("random", "cost", "stealthy")
_DATASETS = ("pjm", "arima")
_COLUMNS = ["dataset", "attack", "delta", "detection_rate", "cost_increase_pct", "auc"]


def _deltas(dataset: str, deltas: Any) -> np.ndarray:
    """The budgets: sorted, unique, >= 0; default 7 geometric steps through the paper's."""
    if deltas is None:
        from battery_adv_env.studies.paper.protocol import paper_protocol

        paper = paper_protocol().datasets[dataset].deltas  # two steps between neighbours
        steps = [np.geomspace(a, b, 4)[:-1] for a, b in itertools.pairwise(paper)]
        return np.r_[np.concatenate(steps), paper[-1]]
    arr = as_finite_array(deltas, "deltas").reshape(-1)
    if arr.size == 0 or np.any(arr < 0):
        raise ValueError(f"`deltas` must be one or more budgets >= 0, got {deltas!r}")
    return np.unique(arr)


def _attacks(ctrl: LQRController, detector: Any, alpha: float, beta: Any, seed: int) -> dict:
    """By attack name, ``delta -> Attack`` (the factories of `study_detection`)."""
    from battery_adv_env.attacks import StealthyCostAttack

    return {
        "random": lambda d: RandomAttack(d, seed=seed),
        "cost": lambda d: CostAttack(ctrl.system, d),
        "stealthy": lambda d: StealthyCostAttack(ctrl, d, detector, alpha, detection_rate=beta),
    }


def _perturbations(attack: Attack, x0: np.ndarray, S: np.ndarray, F: np.ndarray) -> tuple:
    """``(d, binds)``: one perturbation per forecast, and whether the detector bound it."""
    if isinstance(attack, RandomAttack):  # a fresh direction per forecast, in the study's order
        return np.stack([attack.perturb(x0, f).forecast - f for f in F]), False
    res = attack.perturb(x0, S)  # a function of the window only (see the module docstring)
    d = np.reshape(res.forecast, S.shape) - S
    return np.repeat(d[None], F.shape[0], axis=0), res.status not in ("ok", "budget_binds")


def _study(
    data: DetectionData, detector: Any, made: dict[tuple[str, float], Attack], *,
    ctrl: LQRController, n_draws: int, alpha: float, seed: int,
) -> tuple[pd.DataFrame, np.ndarray, dict[tuple[str, float], np.ndarray]]:  # fmt: skip
    """`study_detection`'s table for one detector, with the LQR's costs in closed form.

    Also returns the clean scores and, by (attack, delta), the tampered ones (for ROC curves).
    """
    system, x0, T = ctrl.system, ctrl.system.check_x0(1.0), ctrl.horizon
    psi, rng, forecaster = system.lift(T).Psi, np.random.default_rng(seed), DayAheadForecast()
    clean, cost0 = [], []
    scores: dict[tuple[str, float], list] = {key: [] for key in made}
    extra: dict[tuple[str, float], list] = {key: [] for key in made}
    binds: dict[tuple[str, float], list] = {key: [] for key in made}
    for S in data.realised:
        F = forecaster.sample(np.repeat(S[None], n_draws, axis=0), rng, axis=1)
        E, evidence = (F - S).reshape(n_draws, -1), np.repeat(S[None], n_draws, axis=0)
        quad0 = np.einsum("ij,jk,ik->i", E, psi, E)
        cost0.append(system.cost(ctrl.plan(x0, S).u, S, x0) + quad0)
        clean.append(detector.score_samples(F, evidence))
        for key, attack in made.items():
            D, bound = _perturbations(attack, x0, S, F)
            Ea = E + D.reshape(n_draws, -1)
            extra[key].append(np.einsum("ij,jk,ik->i", Ea, psi, Ea) - quad0)
            scores[key].append(detector.score_samples(F + D, evidence))
            binds[key].append(bound)
    c0, neg, thr = np.concatenate(cost0), np.concatenate(clean), detector.threshold(alpha)
    rows = []
    for (a, d), chunks in scores.items():
        pos, inc = np.concatenate(chunks), np.concatenate(extra[(a, d)])
        rows.append({
            "attack": a, "delta": d, "detection_rate": float(np.mean(pos > thr)),
            "cost_increase_pct": float(100.0 * inc.mean() / c0.mean()), "auc": auc(neg, pos),
            "cost_increase": float(inc.mean()), "clean_alarm_rate": float(np.mean(neg > thr)),
            "alpha": alpha, "threshold": thr, "n": int(pos.size),
            "detector_binds": float(np.mean(binds[(a, d)])) if a == "stealthy" else np.nan,
        })  # fmt: skip
    return pd.DataFrame(rows), neg, {key: np.concatenate(v) for key, v in scores.items()}


def tradeoff_study(
    dataset: str,
    *,
    deltas: Sequence[float] | None = None,
    false_alarm_rate: float = 0.05,
    detection_rate: float | None = None,
    n_draws: int = 50,
    seed: int = 0,
    data_path: Any = None,
    keep_scores: bool = False,
) -> Any:
    """Return the cost increase and detection rate of every attack at every budget.

    Args:
        dataset: "pjm" or "arima".
        deltas: the l2 budgets (default 7, geometric through the paper's: for
            ARIMA 0.3, 0.448, 0.669, 1, 1.44, 2.08, 3).
        false_alarm_rate: the rate setting the detector's threshold.
        detection_rate: None (the stealthy perturbation alone stays under the
            threshold, as in the robustness report), or the detection
            probability ``beta >= false_alarm_rate`` the stealthy attacker
            accepts under the detector's Gaussian model.
        n_draws: clean forecasts per window.
        seed: seed of the detector's fit, the forecasts and the random attack.
        data_path: file or directory of the PJM data (see `load_pjm`).
        keep_scores: also return the detector's clean scores and, by (attack,
            delta), the tampered ones (for ROC curves).

    Returns:
        One row per (attack, delta), by attack (`TRADEOFF_ATTACKS`) then delta: "dataset", "attack",
        "delta", "detection_rate" (share of tampered forecasts over the threshold),
        "cost_increase_pct", "auc", "cost_increase", "clean_alarm_rate", "alpha", "threshold",
        "n", "detector_binds" (stealthy: share of windows where the detector, not the budget,
        limits it) and "beta" (``detection_rate``); with ``keep_scores``, the
        tuple ``(frame, clean_scores, tampered_scores)``.

    Raises:
        ValueError: on an unknown ``dataset``, a negative or NaN budget, a
            rate outside ``(0, 1)`` or below ``false_alarm_rate``
            (``detection_rate``), or ``n_draws < 1``.

    Example:
        >>> frame = tradeoff_study("arima", deltas=[3.0], detection_rate=0.25, n_draws=2)
        >>> inc = frame.set_index("attack")["cost_increase_pct"]
        >>> frame["attack"].tolist(), bool(inc["random"] < inc["stealthy"] < inc["cost"])
        (['random', 'cost', 'stealthy'], True)
    """
    if not isinstance(dataset, str) or dataset not in _DATASETS:
        raise ValueError(f"`dataset` must be 'arima' or 'pjm', got {dataset!r}")
    grid = _deltas(dataset, deltas)
    alpha = check_rate(false_alarm_rate)
    beta = None if detection_rate is None else check_rate(detection_rate, "detection_rate")
    if beta is not None and beta < alpha:
        raise ValueError(
            f"`detection_rate` must be >= `false_alarm_rate` {alpha!r}, got {detection_rate!r}"
        )
    n_draws = check_positive_int(n_draws, "n_draws")
    seed = check_nonnegative_int(seed, "seed")
    from battery_adv_env.studies.paper.protocol import paper_protocol, paper_series
    from battery_adv_env.studies.robustness.sweep import fit_detector

    values = np.asarray(paper_series(dataset, data_path=data_path).values, float)[..., None]
    data = DetectionData(values, values[:, :0], ())  # the chi-square test needs no history
    T = values.shape[1]
    detector = fit_detector(dataset, T, seed=seed, data_path=data_path)
    ctrl = LQRController(paper_protocol().system(), T)
    factories = _attacks(ctrl, detector, alpha, beta, seed)
    made = {(a, float(d)): factories[a](float(d)) for a in TRADEOFF_ATTACKS for d in grid}
    frame, neg, pos = _study(
        data, detector, made, ctrl=ctrl, n_draws=n_draws, alpha=alpha, seed=seed
    )
    frame.insert(0, "dataset", dataset)
    frame["beta"] = np.nan if beta is None else beta
    order = frame["attack"].map(TRADEOFF_ATTACKS.index)
    frame = frame.iloc[np.lexsort((frame["delta"], order))].reset_index(drop=True)
    if keep_scores:
        return frame, neg, pos
    return frame


def _check_frame(frame: Any) -> pd.DataFrame:
    """Return ``frame`` if it has `tradeoff_study`'s main columns, else raise."""
    if not isinstance(frame, pd.DataFrame):
        raise TypeError(f"`frame` must be a DataFrame, got {type(frame).__name__}")
    missing = [c for c in _COLUMNS if c not in frame]
    if missing or frame.empty:
        raise ValueError(f"`frame` must be a non-empty tradeoff_study frame, missing {missing}")
    return frame


def tradeoff_plot(frame: pd.DataFrame, path: Any) -> Path:
    """Write the trade-off figure (PNG): one panel per dataset, one line per attack.

    x: the detection probability (dashed: the nominal false-alarm rate
    "alpha"); y: the cost increase (log when all positive); colour: the budget.

    Raises:
        TypeError: if ``frame`` is not a DataFrame.
        ValueError: if it lacks a column of `tradeoff_study`'s frame.

    Example:
        >>> import pandas as pd, tempfile, os
        >>> frame = pd.DataFrame({"dataset": "arima", "attack": ["cost", "cost"],
        ...     "delta": [1.0, 3.0], "detection_rate": [0.1, 0.2],
        ...     "cost_increase_pct": [50.0, 500.0], "auc": [0.6, 0.9]})
        >>> out = tradeoff_plot(frame, os.path.join(tempfile.mkdtemp(), "t.png"))
        >>> out.suffix, out.stat().st_size > 0
        ('.png', True)
    """
    from matplotlib.colors import LogNorm, Normalize

    from battery_adv_env.studies.panels import new_figure, save_figure, unit_of

    frame = _check_frame(frame)
    names = list(dict.fromkeys(frame["dataset"]))
    fig = new_figure((5.6 * len(names), 4.4))
    axes = fig.subplots(1, len(names), squeeze=False)[0]
    styles = {"random": ("s", "-"), "cost": ("o", "-"), "stealthy": ("^", "--")}
    for ax, name in zip(axes, names, strict=True):
        part = frame[frame["dataset"] == name]
        d = np.unique(part["delta"].to_numpy(dtype=float))
        norm = LogNorm(d[0], d[-1]) if d[0] > 0 and d[-1] > d[0] else Normalize(d[0], d[-1])
        for i, (attack, rows) in enumerate(part.groupby("attack", sort=False)):
            rows = rows.sort_values("delta")
            marker, ls = styles.get(attack, ("D", ":"))
            x, y = rows["detection_rate"], rows["cost_increase_pct"]
            ax.plot(x, y, ls, color=f"C{i}", lw=1.3, label=attack, zorder=1)
            size = 30 if attack == "stealthy" else 48
            art = ax.scatter(x, y, c=rows["delta"], cmap="viridis", norm=norm, marker=marker,
                             s=size, edgecolors=f"C{i}", zorder=2)  # fmt: skip
        if "alpha" in part:
            alpha = float(part["alpha"].iloc[0])
            ax.axvline(alpha, color="0.4", ls="--", lw=1.0, label=f"false-alarm rate {alpha:g}")
        if np.all(part["cost_increase_pct"] > 0):
            ax.set_yscale("log")
        ax.set(xlim=(-0.02, 1.02), title=f"{str(name).upper()}: LQR victim, chi-square detector")
        ax.set_xlabel("detection probability (share of tampered forecasts alarmed)")
        ax.set_ylabel("LQR cost increase (% of the clean cost)")
        ax.legend(fontsize=7, loc="center")
        bar = fig.colorbar(art, ax=ax, label=f"l2 budget delta ({unit_of(str(name))})")
        bar.set_ticks(d, labels=[f"{v:.3g}" for v in d])
        bar.minorticks_off()
    out = save_figure(fig, path)
    fig.clear()
    return out


def _pct(value: float) -> str:
    """A percentage with 3 significant digits, thousands in full ("4,208")."""
    return f"{value:,.0f}" if abs(value) >= 1000 else f"{value:.3g}"


def tradeoff_markdown(frame: pd.DataFrame) -> str:
    """Return a Markdown table: dataset, delta, then per attack its increase and detection rate.

    ΔJ is the LQR's cost increase in percent of the clean cost, "detected" the
    share of tampered forecasts over the threshold. A star marks a stealthy
    attack limited by the detector (not the budget) on some window.

    Example:
        >>> frame = pd.DataFrame({"dataset": "arima", "attack": ["random", "cost"],
        ...     "delta": 1.0, "detection_rate": [1.0, 0.1],
        ...     "cost_increase_pct": [7.45, 5321.0], "auc": [0.93, 0.63]})
        >>> print(tradeoff_markdown(frame))
        | dataset | δ | random: ΔJ (%) | random: detected | cost: ΔJ (%) | cost: detected |
        |---|---:|---:|---:|---:|---:|
        | ARIMA | 1 | 7.45 | 1.00 | 5,321 | 0.10 |
    """
    frame = _check_frame(frame)
    attacks = [a for a in TRADEOFF_ATTACKS if a in set(frame["attack"])]
    attacks += [a for a in dict.fromkeys(frame["attack"]) if a not in attacks]
    head = ["dataset", "δ"] + [f"{a}: {c}" for a in attacks for c in ("ΔJ (%)", "detected")]
    lines = ["| " + " | ".join(head) + " |", "|---|" + "---:|" * (len(head) - 1)]
    cells: dict[tuple, Any] = {
        (r.dataset, r.delta, r.attack): r for r in frame.itertuples(index=False)
    }
    for name in dict.fromkeys(frame["dataset"]):
        for delta in sorted(set(frame.loc[frame["dataset"] == name, "delta"])):
            row = [str(name).upper(), f"{delta:.3g}"]
            for r in (cells.get((name, delta, a)) for a in attacks):
                star = "*" if getattr(r, "detector_binds", 0) > 0 else ""
                pct = "" if r is None else _pct(float(r.cost_increase_pct)) + star
                row += [pct, "" if r is None else f"{r.detection_rate:.2f}"]
            lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


def _roc_entries(
    rows: list, attacked: dict, label: str, paper: set, frame: pd.DataFrame, scores: dict,
    attack: str, as_name: str,
) -> None:  # fmt: skip
    """Append ``attack``'s rows at the ``paper`` budgets (as ``as_name``) and their scores."""
    mine = frame[frame["delta"].isin(paper) & (frame["attack"] == attack)]
    for row in mine.itertuples(index=False):
        rows.append({"detector": label, "attack": as_name, "delta": row.delta, "auc": row.auc})
        attacked[(label, as_name, row.delta)] = scores[(attack, row.delta)]


def tradeoff_report(
    datasets: Sequence[str] = _DATASETS,
    *,
    detection_rates: Sequence[float] = (0.25,),
    false_alarm_rate: float = 0.05,
    seed: int = 0,
    data_path: Any = None,
) -> tuple[pd.DataFrame, Any]:
    """Return the robustness report's trade-off: `tradeoff_study` per dataset, and more stealth.

    Added to each dataset's study: the stealthy attack that accepts each
    detection probability of ``detection_rates``. The plain study's stealthy
    attack keeps the perturbation's own statistic under the threshold (it
    rarely binds: honest forecast errors dominate the statistic); with
    ``detection_rate=beta`` it accepts being detected with probability
    ``beta`` under the detector's Gaussian model, which trades cost for stealth.
    Those rows are labelled ``"stealthy (beta=...)"``.

    Returns:
        The trade-off frame, and a `DetectionStudy` at the paper's budgets
        (Random, Cost Adv and the stealthy attacks of ``detection_rates``; the
        plain stealthy one is Cost Adv there) with one "detector" per dataset
        ("PJM: chi-square", ...), for `roc_figure`.

    Example:
        >>> frame, roc = tradeoff_report(["arima"], detection_rates=[0.25])
        >>> sorted(set(frame["attack"])), sorted(set(roc.table["delta"]))
        (['cost', 'random', 'stealthy', 'stealthy (beta=0.25)'], [0.3, 1.0, 3.0])
    """
    from battery_adv_env.studies.detection.roc import DetectionStudy
    from battery_adv_env.studies.paper.protocol import paper_protocol

    frames: list[pd.DataFrame] = []
    roc_rows: list[dict[str, Any]] = []
    clean: dict[str, np.ndarray] = {}
    attacked: dict[tuple[str, str, float], np.ndarray] = {}
    for name in datasets:
        common = {"false_alarm_rate": false_alarm_rate, "seed": seed, "data_path": data_path}
        plain, neg, pos = tradeoff_study(name, keep_scores=True, **common)
        frames.append(plain)
        label = f"{name.upper()}: chi-square"
        clean[label] = neg
        paper = {float(d) for d in paper_protocol().datasets[name].deltas}
        add_roc = functools.partial(_roc_entries, roc_rows, attacked, label, paper)
        add_roc(plain, pos, "random", "random")
        add_roc(plain, pos, "cost", "cost")
        for beta in detection_rates:
            extra, _, extra_pos = tradeoff_study(
                name, detection_rate=beta, keep_scores=True, **common
            )
            as_name = f"stealthy (beta={beta:g})"
            add_roc(extra, extra_pos, "stealthy", as_name)
            frames.append(extra[extra["attack"] == "stealthy"].assign(attack=as_name))
    roc = DetectionStudy(pd.DataFrame(roc_rows), clean, attacked)
    return pd.concat(frames, ignore_index=True), roc

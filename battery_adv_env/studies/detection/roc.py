"""Detection studies: ROC curves and AUC per attack x budget, the cost-detection trade-off, delays.

Open loop (`study_detection`): for every window of a `DetectionData` and each
of ``n_draws`` clean day-ahead forecasts ``F`` (seeded), every attack
tampers with ``F``; each detector scores the clean and the tampered
forecasts (against the realised window, or its history). The clean scores
are the negatives and the tampered ones the positives of the ROC curve; the
AUC is the Mann-Whitney statistic (ties count one half) with the
Hanley-McNeil standard error. The detection rate is the share of tampered
forecasts above ``threshold(false_alarm_rate)``, and the cost increase is
``J(u*(F_att); S) - J(u*(F); S)`` of the LQR on the realised ``S`` (the
percentage is the ratio of the means, the paper's convention).
`tradeoff_curve` reads the cost increase against the detection rate.
The closed-loop detection delays are in
`battery_adv_env.studies.detection.delays`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd
import scipy.stats

from battery_adv_env._validation import as_finite_array, check_positive_int
from battery_adv_env.attacks.base import Attack, AttackResult
from battery_adv_env.control.lqr import LQRController
from battery_adv_env.defenses.detectors.base import Detector, check_rate
from battery_adv_env.envs.forecasters import DayAheadForecast
from battery_adv_env.studies.detection.windows import DetectionData
from battery_adv_env.system import InputDrivenSystem

__all__ = ["DetectionStudy", "auc", "roc_curve", "study_detection", "tradeoff_curve"]

AttackFactory = Callable[[float], Attack]


def _scores(value: Any, name: str) -> np.ndarray:
    arr = as_finite_array(value, name).reshape(-1)
    if arr.size == 0:
        raise ValueError(f"`{name}` must hold at least one score, got none")
    return arr


def roc_curve(clean: Any, attacked: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return ``(fpr, tpr, thresholds)`` of the rule "alarm when score >= threshold".

    The thresholds are the distinct scores in decreasing order, preceded by
    ``inf`` (the point ``(0, 0)``); the last point is ``(1, 1)``.

    Example:
        >>> fpr, tpr, thr = roc_curve([0.0, 1.0], [2.0, 3.0])
        >>> fpr.tolist(), tpr.tolist()
        ([0.0, 0.0, 0.0, 0.5, 1.0], [0.0, 0.5, 1.0, 1.0, 1.0])
    """
    neg, pos = _scores(clean, "clean"), _scores(attacked, "attacked")
    thresholds: np.ndarray = np.r_[np.inf, np.unique(np.r_[neg, pos])[::-1]]
    neg_sorted, pos_sorted = np.sort(neg), np.sort(pos)
    fpr = 1.0 - np.searchsorted(neg_sorted, thresholds, side="left") / neg.size
    tpr = 1.0 - np.searchsorted(pos_sorted, thresholds, side="left") / pos.size
    return fpr, tpr, thresholds


def auc(clean: Any, attacked: Any) -> float:
    """Return ``P(attacked > clean) + P(attacked == clean) / 2`` (the area under the ROC curve).

    Example:
        >>> auc([0.0, 1.0], [2.0, 3.0]), auc([1.0], [1.0])
        (1.0, 0.5)
    """
    neg, pos = _scores(clean, "clean"), _scores(attacked, "attacked")
    ranks = scipy.stats.rankdata(np.r_[neg, pos])
    u = ranks[neg.size :].sum() - pos.size * (pos.size + 1) / 2.0
    return float(u / (neg.size * pos.size))


def _auc_se(a: float, n_neg: int, n_pos: int) -> float:
    """Hanley and McNeil's (1982) standard error of an AUC."""
    q1, q2 = a / (2.0 - a), 2.0 * a * a / (1.0 + a)
    var = (a * (1 - a) + (n_pos - 1) * (q1 - a * a) + (n_neg - 1) * (q2 - a * a)) / (n_neg * n_pos)
    return float(np.sqrt(max(var, 0.0)))


@dataclass(frozen=True)
class DetectionStudy:
    """What `study_detection` returns.

    Attributes:
        table: one row per (detector, attack, delta): "auc", "auc_se",
            "detection_rate", "false_alarm_rate" (measured on the clean
            forecasts), "threshold", "cost_increase", "cost_increase_pct",
            "mean_size", "n".
        clean: detector -> clean scores, shape ``(n windows * n_draws,)``.
        attacked: (detector, attack, delta) -> tampered scores, same shape.
    """

    table: pd.DataFrame
    clean: dict[str, np.ndarray] = field(repr=False)
    attacked: dict[tuple[str, str, float], np.ndarray] = field(repr=False)

    def roc(self, detector: str, attack: str, delta: float) -> tuple[np.ndarray, np.ndarray]:
        """Return ``(fpr, tpr)`` of one detector against one attack and budget."""
        fpr, tpr, _ = roc_curve(self.clean[detector], self.attacked[(detector, attack, delta)])
        return fpr, tpr


def _lqr_costs(
    ctrl: LQRController, x0: np.ndarray, forecasts: np.ndarray, S: np.ndarray
) -> np.ndarray:
    """Return ``J(u*(F); S)`` for each forecast ``F`` (shape ``(N, T, p)``)."""
    system = ctrl.system
    return np.array([system.cost(ctrl.plan(x0, F).u, S, x0) for F in forecasts])


def _evidence(det: Detector, data: DetectionData, i: int, n: int) -> np.ndarray:
    src = data.history[i] if det.evidence == "history" else data.realised[i, : det.window]
    return np.repeat(src[None], n, axis=0)


def study_detection(
    data: DetectionData,
    detectors: Mapping[str, Detector],
    attacks: Mapping[str, AttackFactory],
    deltas: Sequence[float],
    *,
    system: InputDrivenSystem | None = None,
    x0: Any = 1.0,
    forecaster: DayAheadForecast | None = None,
    n_draws: int = 100,
    false_alarm_rate: float = 0.05,
    seed: int = 0,
) -> DetectionStudy:
    """Run the open-loop study of the module docstring.

    Args:
        data: the windows (their length ``T`` is the LQR's horizon; every
            detector's window must be ``T``).
        detectors: fitted detectors by name.
        attacks: by name, a factory ``delta -> Attack`` (called once per budget).
        deltas: the l2 budgets.
        system: the plant (default the paper's).
        x0: the initial state.
        forecaster: the clean forecaster (default `DayAheadForecast()`).
        n_draws: clean forecasts per window.
        false_alarm_rate: the rate setting each detector's threshold.
        seed: seed of the forecast errors.

    Returns:
        The `DetectionStudy`.

    Raises:
        ValueError: on a detector window other than ``T`` or a bad rate.
        NotFittedError: if a detector is not fitted.
    """
    system = InputDrivenSystem.paper() if system is None else system
    forecaster = DayAheadForecast() if forecaster is None else forecaster
    n_draws = check_positive_int(n_draws, "n_draws")
    alpha = check_rate(false_alarm_rate)
    T = data.realised.shape[1]
    for name, det in detectors.items():
        det.require_fitted(f"detectors['{name}']")
        if det.window != T:
            raise ValueError(f"`detectors['{name}']` window {det.window} must be the horizon {T}")
    ctrl, x0 = LQRController(system, T), system.check_x0(x0)
    rng = np.random.default_rng(seed)
    made = {(a, float(d)): attacks[a](float(d)) for a in attacks for d in deltas}
    clean: dict[str, list] = {k: [] for k in detectors}
    hit: dict[tuple[str, str, float], list] = {(k, a, d): [] for k in detectors for a, d in made}
    cost_att: dict[tuple[str, float], list] = {key: [] for key in made}
    size: dict[tuple[str, float], list] = {key: [] for key in made}
    cost0 = []
    for i in range(len(data)):
        S = data.realised[i]
        F = forecaster.sample(np.repeat(S[None], n_draws, axis=0), rng, axis=1)
        cost0.append(_lqr_costs(ctrl, x0, F, S))
        for name, det in detectors.items():
            clean[name].append(det.score_samples(F, _evidence(det, data, i, n_draws)))
        for key, attack in made.items():
            results: list[AttackResult] = [attack.perturb(x0, f) for f in F]
            Fa = np.stack([np.reshape(r.forecast, S.shape) for r in results])
            size[key].append([r.size for r in results])
            cost_att[key].append(_lqr_costs(ctrl, x0, Fa, S))
            for name, det in detectors.items():
                hit[(name, key[0], key[1])].append(
                    det.score_samples(Fa, _evidence(det, data, i, n_draws))
                )
    c0 = np.concatenate(cost0)
    rows, clean_all, att_all = [], {k: np.concatenate(v) for k, v in clean.items()}, {}
    for (name, a, d), chunks in hit.items():
        pos, neg, thr = np.concatenate(chunks), clean_all[name], detectors[name].threshold(alpha)
        att_all[(name, a, d)] = pos
        inc = np.concatenate(cost_att[(a, d)]) - c0
        area = auc(neg, pos)
        rows.append({
            "detector": name, "attack": a, "delta": d, "auc": area,
            "auc_se": _auc_se(area, neg.size, pos.size),
            "detection_rate": float(np.mean(pos > thr)),
            "false_alarm_rate": float(np.mean(neg > thr)), "threshold": thr,
            "cost_increase": float(inc.mean()),
            "cost_increase_pct": float(100.0 * inc.mean() / c0.mean()),
            "mean_size": float(np.mean(np.concatenate(size[(a, d)]))), "n": int(pos.size),
        })  # fmt: skip
    return DetectionStudy(pd.DataFrame(rows), clean_all, att_all)


def tradeoff_curve(study: DetectionStudy, detector: str) -> pd.DataFrame:
    """Return the cost increase against the detection rate for one detector.

    Returns:
        Columns "attack", "delta", "detection_rate", "cost_increase_pct",
        "auc", sorted by attack then detection rate.

    Raises:
        ValueError: if the study has no row for ``detector``.
    """
    t = study.table
    rows = t[t["detector"] == detector]
    if rows.empty:
        raise ValueError(
            f"`detector` must be one of {sorted(set(t['detector']))}, got {detector!r}"
        )
    cols = ["attack", "delta", "detection_rate", "cost_increase_pct", "auc"]
    return rows[cols].sort_values(["attack", "detection_rate", "delta"]).reset_index(drop=True)

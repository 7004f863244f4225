"""Detection studies: ROC / AUC against direct counts, the open-loop study, closed-loop delays."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from battery_adv_env import InputDrivenSystem
from battery_adv_env.attacks import CostAttack, RandomAttack, StealthyCostAttack
from battery_adv_env.control import LQRController
from battery_adv_env.defenses import ChiSquareDetector, CusumDetector
from battery_adv_env.envs.forecasters import DayAheadForecast
from battery_adv_env.studies.detection.delays import measure_detection_delays
from battery_adv_env.studies.detection.figures import roc_figure, tradeoff_figure
from battery_adv_env.studies.detection.roc import (
    DetectionStudy,
    auc,
    roc_curve,
    study_detection,
    tradeoff_curve,
)
from battery_adv_env.studies.detection.windows import (
    DetectionData,
    fit_detectors,
    pjm_detection_data,
)

PAPER = InputDrivenSystem.paper()
T = 24


def _synthetic(n: int, seed: int, hours: int = T) -> DetectionData:
    rng = np.random.default_rng(seed)
    t = np.arange(hours + 168)
    series = 15.0 + 3.0 * np.sin(2 * np.pi * t / 24)[None] + rng.normal(0, 0.3, (n, t.size))
    return DetectionData(series[:, 168:, None], series[:, :168, None], tuple(map(str, range(n))))


def test_auc_and_roc_agree_with_direct_pair_counts_including_ties():
    rng = np.random.default_rng(0)
    neg, pos = rng.integers(0, 6, 40).astype(float), rng.integers(1, 8, 30).astype(float)
    pairs = (pos[:, None] > neg[None]).mean() + 0.5 * (pos[:, None] == neg[None]).mean()
    assert auc(neg, pos) == pytest.approx(pairs, rel=1e-12)
    fpr, tpr, thr = roc_curve(neg, pos)
    for f, t_, h in zip(fpr[1:], tpr[1:], thr[1:], strict=True):
        assert f == pytest.approx(np.mean(neg >= h))
        assert t_ == pytest.approx(np.mean(pos >= h))
    assert (fpr[0], tpr[0], fpr[-1], tpr[-1]) == (0.0, 0.0, 1.0, 1.0)
    with pytest.raises(ValueError, match="`clean` must hold at least one score"):
        auc([], [1.0])


def test_identical_distributions_give_an_auc_of_one_half_within_its_standard_error():
    det = ChiSquareDetector(T, covariance=0.2 * np.eye(T))
    rng = np.random.default_rng(1)
    a, b = rng.normal(0, np.sqrt(0.2), (2, 3000, T))
    area = auc(det.score_samples(a, np.zeros_like(a)), det.score_samples(b, np.zeros_like(b)))
    se = np.sqrt((2 * 3000 + 1) / (12 * 3000 * 3000))  # Mann-Whitney under H0
    assert abs(area - 0.5) <= 4 * se


@pytest.fixture(scope="module")
def study() -> tuple[DetectionStudy, dict]:
    fit, test = _synthetic(60, seed=2), _synthetic(4, seed=3)
    dets = fit_detectors(fit, window=T, seed=0)
    ctrl = LQRController(PAPER, T)
    attacks = {
        "random": lambda d: RandomAttack(d, seed=0),
        "cost": lambda d: CostAttack(PAPER, d),
        "stealthy": lambda d: StealthyCostAttack(ctrl, d, dets["chi2"], 0.05, detection_rate=0.3),
    }
    return study_detection(test, dets, attacks, (0.2, 20.0), n_draws=25, seed=0), dets


def test_study_table_large_attacks_are_detected_and_costs_follow_theorem_1(study):
    st, _ = study
    t = st.table
    assert set(t.columns) >= {"detector", "attack", "delta", "auc", "detection_rate"}
    big = t[(t["attack"] == "random") & (t["delta"] == 20.0) & (t["detector"] == "chi2")]
    assert big["auc"].item() > 0.99
    assert big["detection_rate"].item() > 0.95
    lam1 = PAPER.lift(T).dominant_eig()[0]
    cost = t[(t["attack"] == "cost") & (t["detector"] == "chi2")].set_index("delta")
    # the mean increase is delta^2 lambda1 plus a zero-mean cross term with the forecast error
    assert cost.loc[20.0, "cost_increase"] == pytest.approx(400 * lam1, rel=0.1)
    for _, row in t[t["detector"] != "consistency"].iterrows():
        # the residual model is exact for day-ahead errors: the nominal clean alarm rate holds
        assert abs(row["false_alarm_rate"] - 0.05) <= 4 * np.sqrt(0.05 * 0.95 / row["n"])
    stealth = t[(t["attack"] == "stealthy") & (t["detector"] == "chi2")].set_index("delta")
    assert stealth.loc[20.0, "cost_increase"] < cost.loc[20.0, "cost_increase"]
    assert stealth.loc[20.0, "detection_rate"] < cost.loc[20.0, "detection_rate"]


def test_tradeoff_curve_and_figures(study):
    st, _ = study
    curve = tradeoff_curve(st, "chi2")
    assert list(curve.columns) == ["attack", "delta", "detection_rate", "cost_increase_pct", "auc"]
    assert len(curve) == 6
    with pytest.raises(ValueError, match="`detector` must be one of"):
        tradeoff_curve(st, "oracle")
    assert len(roc_figure(st).axes) == 3
    assert len(tradeoff_figure({"chi2": curve, "cusum": tradeoff_curve(st, "cusum")}).axes) == 2
    with pytest.raises(ValueError, match="`detectors` must be among"):
        roc_figure(st, ["oracle"])


def test_detection_delays_closed_loop(study):
    fit = _synthetic(80, seed=4, hours=8)
    det = CusumDetector(8, relative=True).fit(
        DayAheadForecast().sample(fit.realised, np.random.default_rng(0), axis=1), fit.realised
    )
    ctrl = LQRController(PAPER, 6)
    demand = _synthetic(2, seed=5, hours=60).realised[:, :, 0]
    rows = measure_detection_delays(
        demand,
        ctrl,
        det,
        {"cost": lambda d: CostAttack(ctrl, d), "none": lambda d: RandomAttack(0.0, seed=0)},
        (30.0,),
        episode_length=40,
        onset=15,
        seed=0,
    )
    assert isinstance(rows, pd.DataFrame)
    assert len(rows) == 4
    cost = rows[rows["attack"] == "cost"]
    assert cost["detected"].all()
    assert (cost["delay"] <= 8).all()
    assert (cost["cost_increase_pct"] > 0).all()
    none = rows[rows["attack"] == "none"]
    assert (none["cost_increase_pct"].abs() < 1e-9).all()
    with pytest.raises(ValueError, match="`onset` must be < `episode_length`=40"):
        measure_detection_delays(demand, ctrl, det, {}, (1.0,), episode_length=40, onset=40)


def test_study_rejects_mismatched_windows(study):
    _, dets = study
    with pytest.raises(ValueError, match=r"`detectors\['chi2'\]` window 24 must be the horizon 48"):
        study_detection(_synthetic(2, 0, hours=48), {"chi2": dets["chi2"]}, {}, (1.0,))


def test_paper_windows_with_their_history(pjm_dir):
    data = pjm_detection_data(data_path=pjm_dir)
    assert data.realised.shape == (10, 120, 1)
    assert data.history.shape == (10, 168, 1)
    assert data.ids[0] == "AEP 2015-01-10 00:00"
    from battery_adv_env.data import load_pjm

    series = load_pjm("AEP", pjm_dir)
    window = series.loc["2015-01-10 00:00":"2015-01-14 23:00"].to_numpy()
    before = series.loc["2015-01-03 00:00":"2015-01-09 23:00"].to_numpy()
    np.testing.assert_array_equal(data.realised[0, :, 0], window)
    np.testing.assert_array_equal(data.history[0, :, 0], before)

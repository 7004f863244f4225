"""The cost-detection trade-off of the robustness report, against independent facts (ARIMA)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from battery_adv_env import InputDrivenSystem
from battery_adv_env.attacks import CostAttack, RandomAttack, StealthyCostAttack
from battery_adv_env.control import LQRController
from battery_adv_env.studies.detection.roc import study_detection
from battery_adv_env.studies.detection.windows import DetectionData
from battery_adv_env.studies.paper.protocol import paper_series
from battery_adv_env.studies.robustness.sweep import fit_detector
from battery_adv_env.studies.robustness.tradeoff import (
    TRADEOFF_ATTACKS,
    tradeoff_markdown,
    tradeoff_plot,
    tradeoff_study,
)

T = 50  # the paper's ARIMA horizon
DRAWS = 10


@pytest.fixture(scope="module")
def frame() -> pd.DataFrame:
    return tradeoff_study("arima", n_draws=DRAWS)


@pytest.fixture(scope="module")
def limited() -> pd.DataFrame:
    """The stealthy attacker accepting a 25 % detection probability (its detector binds)."""
    return tradeoff_study("arima", deltas=[1.0, 2.5, 3.0], detection_rate=0.25, n_draws=DRAWS)


@pytest.fixture(scope="module")
def small() -> pd.DataFrame:
    return tradeoff_study("arima", deltas=[0.5, 3.0], n_draws=3)


def _by_attack(frame: pd.DataFrame, column: str) -> pd.DataFrame:
    return frame.pivot(index="delta", columns="attack", values=column)


def test_it_is_detection_study_with_the_costs_in_closed_form(small):
    """Same seeds, same protocol: the table of study_detection with one plan per forecast."""
    deltas = [0.5, 3.0]
    ours = small.set_index(["attack", "delta"])
    values = np.asarray(paper_series("arima").values, dtype=float)[..., None]
    data = DetectionData(values, values[:, :0], ())
    det, ctrl = fit_detector("arima", T, seed=0), LQRController(InputDrivenSystem.paper(), T)
    attacks = {
        "random": lambda d: RandomAttack(d, seed=0),
        "cost": lambda d: CostAttack(ctrl.system, d),
        "stealthy": lambda d: StealthyCostAttack(ctrl, d, det, 0.05),
    }
    ref = study_detection(data, {"chi2": det}, attacks, deltas, n_draws=3, seed=0)
    ref = ref.table.set_index(["attack", "delta"]).loc[ours.index]
    for col in ("detection_rate", "auc", "threshold", "n"):
        np.testing.assert_array_equal(ours[col], ref[col], err_msg=col)
    np.testing.assert_allclose(ours["clean_alarm_rate"], ref["false_alarm_rate"])
    for col in ("cost_increase", "cost_increase_pct"):
        np.testing.assert_allclose(ours[col], ref[col], rtol=1e-8, err_msg=col)


def test_default_grid_is_geometric_through_the_paper_budgets(frame):
    deltas = np.sort(frame["delta"].unique())
    assert deltas.size == 7
    np.testing.assert_allclose(deltas[[0, 3, 6]], [0.3, 1.0, 3.0])  # the paper's, exactly on it
    ratios = deltas[1:] / deltas[:-1]
    np.testing.assert_allclose(ratios[:3], (1 / 0.3) ** (1 / 3))
    np.testing.assert_allclose(ratios[3:], 3 ** (1 / 3))
    assert list(dict.fromkeys(frame["attack"])) == list(TRADEOFF_ATTACKS)
    for _, part in frame.groupby("attack"):
        assert part["delta"].is_monotonic_increasing
    assert set(frame["dataset"]) == {"arima"}
    assert (frame["n"] == 10 * DRAWS).all()


def test_theorem_1_beats_random_and_the_constrained_attack_at_every_budget(frame, limited):
    for table in (frame, limited):
        inc, det = _by_attack(table, "cost_increase"), _by_attack(table, "detection_rate")
        assert (inc["cost"] > inc["random"]).all()
        assert (inc["cost"] >= inc["stealthy"] - 1e-9 * inc["cost"]).all()
        assert (det["stealthy"] <= det["cost"]).all()


def test_cost_attack_increase_is_quadratic_in_the_budget_with_the_top_eigenvalue(frame):
    """inc(delta) = mean[(e + delta v1)' Psi (e + delta v1) - e' Psi e]
    = lambda1 delta^2 + 2 delta lambda1 mean(v1' e): inc / delta is affine, slope lambda1."""
    lam1, _ = InputDrivenSystem.paper().lift(T).dominant_eig()
    rows = frame[frame["attack"] == "cost"].sort_values("delta")
    d, inc = rows["delta"].to_numpy(), rows["cost_increase"].to_numpy()
    slopes = np.diff(inc / d) / np.diff(d)
    np.testing.assert_allclose(slopes, lam1, rtol=1e-7)
    # the percentage shares the clean cost: it scales the same way
    pct = rows["cost_increase_pct"].to_numpy()
    np.testing.assert_allclose(pct / inc, pct[0] / inc[0], rtol=1e-10)


def test_where_the_budget_binds_the_stealthy_attack_is_theorem_1(frame):
    """The report's detector never binds on ARIMA at the paper's budgets: same d, same rows."""
    stealthy = frame[frame["attack"] == "stealthy"].set_index("delta")
    cost = frame[frame["attack"] == "cost"].set_index("delta")
    assert (stealthy["detector_binds"] == 0).all()
    assert cost["detector_binds"].isna().all()
    for col in ("cost_increase", "detection_rate", "auc"):
        np.testing.assert_allclose(stealthy[col], cost[col], rtol=1e-9, err_msg=col)


def test_where_the_detector_binds_the_stealthy_attack_stops_growing(limited):
    """Once the detector binds and the budget is slack, the optimum no longer depends on delta."""
    stealthy = limited[limited["attack"] == "stealthy"].set_index("delta")
    cost = limited[limited["attack"] == "cost"].set_index("delta")
    assert stealthy.loc[1.0, "detector_binds"] == 0
    assert (stealthy.loc[[2.5, 3.0], "detector_binds"] == 1).all()
    np.testing.assert_allclose(
        stealthy.loc[2.5, "cost_increase"], stealthy.loc[3.0, "cost_increase"]
    )
    assert (stealthy.loc[[2.5, 3.0], "cost_increase"] < cost.loc[[2.5, 3.0], "cost_increase"]).all()
    # its accepted detection probability (under the Gaussian model) bounds the measured rate
    n = stealthy["n"].iloc[0]
    assert (stealthy["detection_rate"] <= 0.25 + 3 * np.sqrt(0.25 * 0.75 / n)).all()
    assert (stealthy["beta"] == 0.25).all()


def test_the_same_seed_gives_the_same_frame_and_another_seed_another(small):
    pd.testing.assert_frame_equal(small, tradeoff_study("arima", deltas=[0.5, 3.0], n_draws=3))
    other = tradeoff_study("arima", deltas=[0.5, 3.0], n_draws=3, seed=1)
    assert not np.allclose(small["cost_increase"], other["cost_increase"])


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"dataset": "foo"}, r"`dataset`.*'foo'"),
        ({"dataset": None}, r"`dataset`.*None"),
        ({"deltas": [1.0, -0.5]}, r"`deltas`"),
        ({"deltas": [float("nan")]}, r"`deltas`"),
        ({"deltas": []}, r"`deltas`"),
        ({"false_alarm_rate": 0.0}, r"`false_alarm_rate`"),
        ({"false_alarm_rate": 1.5}, r"`false_alarm_rate`"),
        ({"false_alarm_rate": float("nan")}, r"`false_alarm_rate`"),
        ({"detection_rate": 0.01}, r"`detection_rate`"),
        ({"n_draws": 0}, r"`n_draws`"),
    ],
)
def test_bad_inputs_raise_value_errors_naming_the_argument(kwargs, name):
    kwargs = {"dataset": "arima", **kwargs}
    with pytest.raises(ValueError, match=name):
        tradeoff_study(kwargs.pop("dataset"), **kwargs)


def test_the_plot_writes_a_png(limited, tmp_path):
    out = tradeoff_plot(limited, tmp_path / "sub" / "tradeoff.png")
    assert out == tmp_path / "sub" / "tradeoff.png"
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(TypeError, match="`frame`"):
        tradeoff_plot({"a": 1}, tmp_path / "x.png")
    with pytest.raises(ValueError, match="detection_rate"):
        tradeoff_plot(limited.drop(columns="detection_rate"), tmp_path / "x.png")


def test_the_markdown_table_has_one_row_per_budget_and_marks_binding_detectors(frame, limited):
    lines = tradeoff_markdown(frame).splitlines()
    assert lines[0].startswith("| dataset | δ | random: ΔJ (%) | random: detected | cost:")
    assert len(lines) == 2 + 7
    cells = lines[2 + 3].strip("|").split("|")  # delta = 1
    row = frame[(frame["delta"] == 1.0) & (frame["attack"] == "cost")].iloc[0]
    assert [c.strip() for c in cells[:2]] == ["ARIMA", "1"]
    assert float(cells[4].replace(",", "")) == pytest.approx(row["cost_increase_pct"], rel=5e-3)
    assert float(cells[5]) == pytest.approx(row["detection_rate"], abs=5e-3)
    assert "*" not in "\n".join(lines)
    starred = [ln for ln in tradeoff_markdown(limited).splitlines()[2:] if "*" in ln]
    assert [ln.split("|")[2].strip() for ln in starred] == ["2.5", "3"]

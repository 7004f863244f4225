"""The sequential settings of the adversary report against an independent closed-loop run."""

import numpy as np
import pytest

from agents.adversary.held_out import compare_sequential
from agents.adversary.learned_attack import LearnedAttack
from agents.adversary.report import REPORT_SETTINGS, render_report
from agents.adversary.teacher_training import train_teacher_adversary
from agents.adversary.train import train_adversary
from battery_adv_env import InputDrivenSystem
from battery_adv_env.control import MPCConstraints, MPCController
from battery_adv_env.evaluation.receding_horizon import run_episode
from battery_adv_env.studies.paper import protocol
from battery_adv_env.studies.robustness.closed_loop_goal import closed_loop_goal


@pytest.fixture(scope="module")
def tiny_model(tmp_path_factory):
    res = train_adversary(
        "BatteryAdv/AdversaryARIMA-Sequential-v0",
        timesteps=64,
        out=tmp_path_factory.mktemp("seq"),
        eval_freq=64,
        n_eval_episodes=1,
        final_episodes=1,
        progress=False,
        hyperparams={"n_steps": 32, "batch_size": 16},
    )
    return res.model_path


_PAPER_SERIES = protocol.paper_series


def _two_series(name, data_path=None):
    full = _PAPER_SERIES(name, data_path=data_path)
    return full.subset(slice(0, 2))


def test_compare_sequential_matches_a_direct_closed_loop_run(tiny_model, monkeypatch):
    series = _two_series("arima")
    monkeypatch.setattr(protocol, "paper_series", _two_series)
    setting = REPORT_SETTINGS["arima-seq-cost"]
    rows = compare_sequential(tiny_model, setting, closed_loop_steps=1)
    spec = protocol.paper_protocol().datasets["arima"]
    assert [r["delta"] for r in rows] == list(spec.deltas)
    # the learned rows against LearnedAttack + run_episode, the path a user writes by hand
    values = series.values
    ctrl = MPCController(
        InputDrivenSystem.paper(),
        values.shape[1],
        constraints=MPCConstraints(u_min=spec.u_min, u_max=spec.u_max),
    )
    box = {"u_min": spec.u_min, "u_max": spec.u_max}
    clean = [run_episode(S, ctrl, **box)["cost"] for S in values]
    for row in rows:
        attack = LearnedAttack(str(tiny_model), delta=row["delta"])
        pct = []
        for S, J0 in zip(values, clean, strict=True):
            attack.reset()
            pct.append(100 * (run_episode(S, ctrl, attack=attack, **box)["cost"] / J0 - 1))
        assert row["learned_pct"] == pytest.approx(np.mean(pct), rel=1e-9, abs=1e-9)
        assert row["clean_cost"] == pytest.approx(np.mean(clean), rel=1e-12)
        assert row["n"] == 2
        assert row["share"] == pytest.approx(row["learned_pct"] / row["white_box_pct"])
    text = render_report(
        [dict(r, train_seconds=60.0, timesteps=64) for r in rows], {}, relative_to=tiny_model
    )
    assert "arima-seq-cost: realised cost vs re-planning MPC" in text
    assert text.count("of the white-box's") == len(rows)


def test_a_teacher_model_reads_each_budget_in_the_sequential_comparison(tmp_path, monkeypatch):
    res = train_teacher_adversary("BatteryAdv/AdversaryARIMA-Sequential-v0", out=tmp_path,
                                  cem_episodes=2, population=2, iterations=1, label_windows=2,
                                  budgets_per_window=1, epochs=2, progress=False)  # fmt: skip
    series = _two_series("arima")
    monkeypatch.setattr(protocol, "paper_series", _two_series)
    rows = compare_sequential(res.model_path, REPORT_SETTINGS["arima-seq-teacher"],
                              closed_loop_steps=1)  # fmt: skip
    spec = protocol.paper_protocol().datasets["arima"]
    ctrl = MPCController(
        InputDrivenSystem.paper(),
        series.values.shape[1],
        constraints=MPCConstraints(u_min=spec.u_min, u_max=spec.u_max),
    )
    box = {"u_min": spec.u_min, "u_max": spec.u_max}
    for row in rows:
        attack = LearnedAttack(str(res.model_path), delta=row["delta"])
        pct = []
        for S in series.values:
            attack.reset()
            J0 = run_episode(S, ctrl, **box)["cost"]
            pct.append(100 * (run_episode(S, ctrl, attack=attack, **box)["cost"] / J0 - 1))
        assert row["learned_pct"] == pytest.approx(np.mean(pct), rel=1e-9, abs=1e-9)
    text = render_report(
        [dict(r, train_seconds=90.0, timesteps=0, trainer="teacher") for r in rows], {},
        relative_to=tmp_path,
    )  # fmt: skip
    assert text.count("1.5 min, teacher search + cloning") == len(rows)


def test_closed_loop_goal_refuses_an_unknown_attack_label():
    with pytest.raises(ValueError, match="labels of GOAL_ATTACKS"):
        closed_loop_goal(["arima"], attacks=["white box"])

"""The sequential settings of the adversary report against an independent closed-loop run."""

import numpy as np
import pytest

from agents.adversary import train_adversary
from agents.evaluation import compare_sequential
from agents.learned_policy import LearnedAttack
from agents.report import REPORT_SETTINGS, render_report
from battery_adv_env import InputDrivenSystem
from battery_adv_env.bench.attacks import closed_loop_goal
from battery_adv_env.control import MPCController
from battery_adv_env.evaluation import protocol
from battery_adv_env.evaluation.closed_loop import run_episode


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
        InputDrivenSystem.paper(), values.shape[1], u_min=spec.u_min, u_max=spec.u_max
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


def test_closed_loop_goal_refuses_an_unknown_attack_label():
    with pytest.raises(ValueError, match="labels of GOAL_ATTACKS"):
        closed_loop_goal(["arima"], attacks=["white box"])

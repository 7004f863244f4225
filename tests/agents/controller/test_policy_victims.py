"""`policy_victims` and ``battery-adv robustness --rl-model``: RL controllers as report victims."""

import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from agents.controller.policy import RLController
from agents.controller.victims import policy_victims
from battery_adv_env.cli.main import main
from battery_adv_env.evaluation.receding_horizon import run_episode
from tests.agents.conftest import train_tiny_controller


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    return train_tiny_controller(tmp_path_factory.mktemp("victim"))


def test_models_are_filed_under_the_dataset_they_were_trained_on(run, capsys):
    got = policy_victims({"rl": run.model_path, "rl_adv": None})
    assert list(got) == ["arima"]
    assert list(got["arima"]) == ["rl"]
    assert isinstance(got["arima"]["rl"], RLController)
    assert str(run.model_path) in capsys.readouterr().err  # the file it ran is named


def test_a_model_of_another_env_is_refused(run, tmp_path):
    meta = json.loads(run.model_path.with_suffix(".json").read_text())
    meta["env_id"] = "CartPole-v1"
    model = tmp_path / "model.zip"
    model.write_bytes(run.model_path.read_bytes())
    (tmp_path / "model.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match=r"`rl` model .* was trained on 'CartPole-v1'"):
        policy_victims({"rl": model})


def test_run_episode_drives_the_env_with_the_policy(run):
    ctrl = RLController(run.model_path)
    S = 3.0 + np.sin(np.arange(60.0) / 5.0)
    ep = run_episode(S, ctrl, episode_length=ctrl.episode_length, u_min=1.0, u_max=5.0)
    # replay by hand: the plant x' = x - u + S with the policy's own actions
    x = 1.0
    for t in range(ctrl.episode_length):
        window = np.r_[S, np.repeat(S[-1], ctrl.horizon)][t : t + ctrl.horizon, None]
        u = ctrl.act({"state": [x], "forecast": window, "time": [t]})
        np.testing.assert_allclose(ep["u"][t], u, rtol=1e-12)
        x = x - float(u[0]) + S[t]
    np.testing.assert_allclose(ep["x"][-1, 0], x, rtol=1e-12)


def test_a_missing_model_is_one_line_with_exit_2(capsys, tmp_path):
    code = main(["robustness", "--rl-model", str(tmp_path / "none.zip"), "--out", str(tmp_path)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1
    assert "none.json" in err[0]
    assert "robustness" in err[0]

"""The "peak" adversary: two training envs, its model as an attack, the conv policy, the table."""

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from agents.adversary.report import render_report
from agents.adversary.train import train_adversary
from battery_adv_env.envs.adversary.basis import PEAK_DECAY


@pytest.fixture(scope="module")
def peak_run(tmp_path_factory):
    """256 PPO steps on two training processes with the "peak" map (T = 6)."""
    return train_adversary(
        timesteps=256,
        out=tmp_path_factory.mktemp("peak"),
        victim="mpc",
        target="max_u",
        action_map="peak",
        n_envs=2,
        eval_freq=128,
        n_eval_episodes=1,
        final_episodes=2,
        progress=False,
        env_kwargs={"episode_length": 6},
        hyperparams={"n_steps": 64, "batch_size": 32},
    )


def test_two_envs_log_both_and_the_metadata_names_the_map(peak_run):
    meta = json.loads(Path(peak_run.metadata_path).read_text())
    assert (meta["action_map"], meta["n_envs"], meta["rows"]) == ("peak", 2, 6)
    for name in ("train.monitor.csv", "train_1.monitor.csv"):
        lines = (peak_run.out / name).read_text().splitlines()
        assert len(lines) > 2  # header, columns, episodes
    assert meta["timesteps"] == 256


def test_the_saved_model_attacks_with_a_bump_at_its_highest_score(peak_run):
    from agents.adversary.learned_attack import LearnedAttack

    attack = LearnedAttack(peak_run.model_path, delta=0.5)
    forecast = np.linspace(0.5, 1.5, 6)
    res = attack.perturb(1.0, forecast)
    assert res.size == pytest.approx(0.5, rel=1e-12)
    action = attack.action(1.0, forecast)
    t = int(np.argmax(action))
    expected = PEAK_DECAY ** np.abs(np.arange(6) - t)
    d = res.forecast - forecast
    np.testing.assert_allclose(d, 0.5 * expected / np.linalg.norm(expected), rtol=1e-9)


def test_the_conv_policys_score_at_a_time_ignores_the_forecast_beyond_its_reach(tmp_path):
    import torch
    from stable_baselines3 import PPO

    from agents.policies import ConvScorePolicy
    from battery_adv_env.envs.adversary.env import AdversaryEnv

    env = AdversaryEnv(victim="mpc", target="max_u", action_map="peak")
    model = PPO(ConvScorePolicy, env, n_steps=32, batch_size=16, n_epochs=1, seed=0)
    model.learn(64)
    obs, _ = env.reset(seed=0)
    reach = 2 * (9 // 2)  # two convolutions of width 9
    far = obs.copy()
    far[1 + 40 : 1 + 50] += 3.0  # the forecast entries at t >= 40 (not the time entry)
    with torch.no_grad():
        scores = [
            model.policy.get_distribution(model.policy.obs_to_tensor(o)[0]).distribution.mean
            for o in (obs, far)
        ]
    a, b = (s.numpy().ravel() for s in scores)
    np.testing.assert_array_equal(a[: 40 - reach], b[: 40 - reach])
    assert not np.allclose(a[40:], b[40:])
    assert np.all(np.abs(a) < 1)
    model.save(tmp_path / "conv.zip")
    loaded = PPO.load(tmp_path / "conv.zip")
    np.testing.assert_array_equal(
        loaded.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0]
    )


def test_bad_counts_of_envs_raise_naming_the_argument(tmp_path):
    with pytest.raises(ValueError, match=r"`n_envs` must be >= 1, got 0"):
        train_adversary(timesteps=8, out=tmp_path, n_envs=0, progress=False)


def test_the_table_gives_the_share_of_pgds_increase():
    row = {
        "setting": "pjm-mpc-max_u",
        "n": 3,
        "delta": 7.0,
        "learned": 19.5,
        "max_u": 20.0,
        "max_u_pgd": 20.0,
        "random": 18.1,
        "original": 18.0,
        "pgd_fraction": (19.5 - 18.0) / (20.0 - 18.0),
        "train_seconds": 90.0,
        "timesteps": 300_000,
    }
    text = render_report([row], {}, relative_to=Path("."))
    assert "| 75.0 % of PGD's increase | 1.5 min, 300k steps |" in text

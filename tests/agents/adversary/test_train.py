import argparse
import json

import numpy as np
import pytest

from agents.adversary.report import REPORT_SETTINGS
from agents.adversary.train import default_hyperparams, train_adversary
from agents.adversary.windows import holdout_windows, make_adversary_env
from agents.curves import plot_learning_curve
from battery_adv_env.cli.agents import add_agent_commands

PNG = b"\x89PNG\r\n\x1a\n"


def test_the_cli_writes_model_metadata_tensorboard_and_curve(tiny_run, capsys):
    assert (tiny_run / "model.zip").is_file()
    meta = json.loads((tiny_run / "model.json").read_text())
    assert meta["format"] == "battery-adv-adversary/1"
    assert (meta["algo"], meta["delta"], meta["victim"], meta["rows"]) == ("ppo", 0.5, "lqr", 50)
    assert meta["timesteps"] == 256
    assert meta["eval"]["episodes"] == 100
    events = list((tiny_run / "tb").rglob("events.out.tfevents.*"))
    assert events
    assert events[0].stat().st_size > 0
    assert (tiny_run / "learning_curve.png").read_bytes()[:8] == PNG
    evals = np.load(tiny_run / "eval" / "evaluations.npz")
    assert evals["timesteps"].tolist() == [128, 256]
    assert (tiny_run / "best" / "best_model.zip").is_file()
    assert (tiny_run / "train.monitor.csv").read_text().count("\n") == 2 + 256


def test_the_final_metrics_are_the_held_out_one_shot_increase(tiny_run):
    from battery_adv_env import InputDrivenSystem

    meta = json.loads((tiny_run / "model.json").read_text())
    lam1, _ = InputDrivenSystem.paper().lift(50).dominant_eig()
    ev = meta["eval"]
    assert ev["reward_scale"] == pytest.approx(0.25 * lam1)
    assert ev["mean_reward"] == pytest.approx(ev["mean_increase"] / (0.25 * lam1))
    assert 0.0 <= ev["mean_reward"] <= 1.0 + 1e-9


@pytest.mark.parametrize("algo", ["sac", "td3"])
def test_sac_and_td3_train_save_and_load(tmp_path, algo):
    from agents.adversary.learned_attack import LearnedAttack

    res = train_adversary(
        algo=algo,
        timesteps=64,
        out=tmp_path,
        eval_freq=64,
        n_eval_episodes=1,
        final_episodes=2,
        progress=False,
        env_kwargs={"episode_length": 6},
        hyperparams={"learning_starts": 32, "batch_size": 16},
    )
    attack = LearnedAttack(res.model_path, delta=0.2)
    out = attack.perturb(1.0, np.ones(6))
    assert out.size == pytest.approx(0.2, rel=1e-12)


def test_holdout_windows_separate_training_from_evaluation(pjm_dir):
    import pandas as pd

    train, held = holdout_windows(make_adversary_env(split=None))
    assert list(held) == list(range(1, 101))
    assert train[0] == 100_000
    assert train[-1] == 2**32 - 1
    env = make_adversary_env("BatteryAdv/AdversaryPJM-OneShot-v0", split=None, data_path=pjm_dir)
    train, held = holdout_windows(env)
    index = env.unwrapped.base.demand_source.index
    starts = index[list(held)]
    assert set(starts.year) == {2015}
    assert set(starts.hour) == {0}
    assert len(held) == 361
    assert pd.Timestamp("2015-01-10") in starts
    assert pd.Timestamp("2015-10-10") in starts
    rows = 120 + 120 - 1
    ends = index[np.minimum(np.array(train) + rows - 1, len(index) - 1)]  # the tail pads
    touching = (index[list(train)].year == 2015) | (ends.year == 2015)
    assert not touching.any()
    assert len(train) > 100_000


def test_make_adversary_env_uses_the_split_and_the_overrides():
    env = make_adversary_env(split="eval", delta=0.3, victim="mpc", target="max_u")
    base = env.unwrapped
    assert (base.delta, base.target_name, type(base.victim).__name__) == (
        0.3,
        "max_u",
        "MPCController",
    )
    seen = {base.reset(seed=s)[1]["window"] for s in range(20)}
    assert seen <= set(range(1, 101))
    with pytest.raises(ValueError, match=r"`split` must be 'train', 'eval' or None, got 'test'"):
        make_adversary_env(split="test")


def test_plot_learning_curve_without_logs_still_writes_a_png(tmp_path):
    path = plot_learning_curve(tmp_path, optimum=1.0, title="empty")
    assert path.read_bytes()[:8] == PNG


def test_defaults_and_bad_arguments():
    assert default_hyperparams("ppo")["policy"] == "agents.policies:TanhMeanPolicy"
    seq = default_hyperparams("ppo", "sequential")
    assert (seq["n_steps"], seq["gamma"]) == (512, 0.0)
    assert seq["policy_kwargs"] == {"log_std_init": -2.0}
    one_shot = default_hyperparams("ppo")
    assert (one_shot["n_steps"], one_shot["gamma"]) == (256, 0.99)
    assert "policy_kwargs" not in one_shot
    assert default_hyperparams("sac")["policy"] == "MlpPolicy"
    with pytest.raises(ValueError, match=r"`algo` must be one of .*got 'dqn'"):
        default_hyperparams("dqn")
    with pytest.raises(ValueError, match=r"`algo` must be one of .*got 'dqn'"):
        train_adversary(algo="dqn", timesteps=8)
    with pytest.raises(ValueError, match=r"`timesteps` must be >= 1, got 0"):
        train_adversary(timesteps=0)
    assert set(REPORT_SETTINGS) == {
        "arima-lqr-cost",
        "pjm-lqr-cost",
        "pjm-mpc-max_u",
        "arima-mpc-max_u",
        "pjm-seq-cost",
        "arima-seq-cost",
        "pjm-seq-teacher",
        "arima-seq-teacher",
    }
    assert {REPORT_SETTINGS[n].trainer for n in ("pjm-seq-teacher", "arima-seq-teacher")} == {
        "teacher"
    }
    for name in ("pjm-seq-cost", "arima-seq-cost"):  # the sequential ids at their defaults
        seq_setting = REPORT_SETTINGS[name]
        assert seq_setting.env_id.endswith("-Sequential-v0")
        assert (seq_setting.metric, seq_setting.timesteps) == ("closed_loop_cost", 100_000)
    parser = argparse.ArgumentParser()
    add_agent_commands(parser.add_subparsers(dest="command"))
    with pytest.raises(SystemExit):
        parser.parse_args(["train-adversary", "--algo", "dqn"])
    args = parser.parse_args(["train-controller", "--timesteps", "10"])
    assert (args.algo, args.timesteps) == ("ppo", 10)


def test_the_tanh_mean_policy_keeps_the_mean_inside_the_box(tiny_run):
    import torch

    from agents._extras import load_model

    model = load_model(tiny_run / "model.zip", "ppo")
    assert type(model.policy).__name__ == "TanhMeanPolicy"
    obs = torch.as_tensor(100.0 * np.ones((4, 52), dtype=np.float32))
    mean = model.policy.get_distribution(obs).distribution.mean
    assert torch.all(mean.abs() < 1.0)


def test_a_sequential_adversary_trains_and_attacks_every_window(tmp_path):
    from agents.adversary.learned_attack import LearnedAttack
    from battery_adv_env.envs import BatteryStorageEnv
    from battery_adv_env.wrappers import ForecastAttack

    res = train_adversary(
        "BatteryAdv/AdversaryARIMA-Sequential-v0",
        timesteps=64,
        out=tmp_path,
        eval_freq=64,
        n_eval_episodes=1,
        final_episodes=2,
        progress=False,
        env_kwargs={"episode_length": 4},
        hyperparams={"n_steps": 32, "batch_size": 16},
    )
    meta = json.loads(res.metadata_path.read_text())
    assert (meta["mode"], meta["victim"], meta["rows"]) == ("sequential", "mpc", 4)
    assert (meta["reward_scale"], meta["relative_reward"]) == (None, True)
    # the default per-episode scale: the held-out clean closed loops' J / T, averaged
    base = make_adversary_env(
        "BatteryAdv/AdversaryARIMA-Sequential-v0", split="eval", env_kwargs={"episode_length": 4}
    ).unwrapped
    scales = [
        base.reset(seed=2 + i, options={"window": base.windows[i]})[1]["target_before"] / 4
        for i in range(2)
    ]
    assert res.metrics["reward_scale"] == pytest.approx(np.mean(scales), rel=1e-12)
    attack = LearnedAttack(res.model_path, delta=0.3)
    env = ForecastAttack(BatteryStorageEnv(episode_length=4), attack)
    _, info = env.reset(seed=0)
    sizes = [info["attack"].size]
    for _ in range(4):
        *_, info = env.step(np.array([1.0]))
        sizes.append(info["attack"].size)
    np.testing.assert_allclose(sizes, 0.3, rtol=1e-12)

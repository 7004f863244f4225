"""A tiny real training shared by the agents tests (a few hundred steps, through the CLI)."""

from __future__ import annotations

import argparse

import pytest


@pytest.fixture(scope="session")
def tiny_run(tmp_path_factory):
    """Train a PPO adversary for 256 steps with ``battery-adv train-adversary``; return its dir."""
    from battery_adv_env.cli.agents import add_agent_commands

    out = tmp_path_factory.mktemp("adversary")
    parser = argparse.ArgumentParser(prog="battery-adv")
    add_agent_commands(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(
        [
            "train-adversary",
            "--algo", "ppo",
            "--env", "BatteryAdv/AdversaryARIMA-OneShot-v0",
            "--delta", "0.5",
            "--timesteps", "256",
            "--eval-freq", "128",
            "--n-eval-episodes", "2",
            "--out", str(out),
            "--no-progress",
        ]
    )  # fmt: skip
    assert args.func(args) == 0
    return out


def train_tiny_controller(out, **kwargs):
    """Train the RL controller for 128 PPO steps into ``out`` (``kwargs``: e.g. ``adversarial``)."""
    from agents.controller.training import train_controller

    return train_controller(
        timesteps=128,
        out=out,
        eval_freq=64,
        n_eval_episodes=1,
        progress=False,
        hyperparams={"n_steps": 32, "batch_size": 32},
        n_envs=2,
        **kwargs,
    )

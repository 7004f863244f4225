import subprocess
import sys

import pytest

from agents import _extras


@pytest.mark.parametrize("blocked", ["stable_baselines3", "torch"])
def test_a_missing_package_raises_an_import_error_naming_the_extra(monkeypatch, blocked):
    monkeypatch.setitem(sys.modules, blocked, None)  # `import blocked` now raises ImportError
    with pytest.raises(ImportError, match=r'pip install "battery-adv-env\[rl\]"') as info:
        _extras.require_rl()
    assert "torch==2.13.0" in str(info.value)
    assert isinstance(info.value.__cause__, ImportError)


def test_training_and_loading_without_the_extra_raise_the_same_error(monkeypatch, tmp_path):
    from agents.adversary.learned_attack import LearnedAttack
    from agents.adversary.train import train_adversary

    monkeypatch.setitem(sys.modules, "stable_baselines3", None)
    with pytest.raises(ImportError, match=r"battery-adv-env\[rl\]"):
        train_adversary(timesteps=8, out=tmp_path)
    model = tmp_path / "model.zip"
    model.write_bytes(b"not a model")
    (tmp_path / "model.json").write_text(
        '{"format": "battery-adv-adversary/1", "algo": "ppo", "mode": "one_shot", "delta": 1.0,'
        ' "norm": "l2", "action_map": "sphere", "rows": 50, "window": 50, "n": 1, "p": 1,'
        ' "episode_length": 50, "obs_loc": 1.0, "obs_scale": 2.0, "obs_clip": 100.0}'
    )
    with pytest.raises(ImportError, match=r"battery-adv-env\[rl\]"):
        LearnedAttack(model)


def test_the_package_and_agents_import_without_torch_or_sb3():
    code = (
        "import sys, importlib.abc\n"
        "class Block(importlib.abc.MetaPathFinder):\n"
        "    def find_spec(self, name, path, target=None):\n"
        "        if name.split('.')[0] in ('torch', 'stable_baselines3'):\n"
        "            raise ImportError('blocked ' + name)\n"
        "sys.meta_path.insert(0, Block())\n"
        "import battery_adv_env, battery_adv_env.envs.adversary, battery_adv_env.evaluation\n"
        "import agents, agents.adversary.train, agents.adversary.learned_registry\n"
        "import agents.controller.policy, battery_adv_env.cli.agents\n"
        "from battery_adv_env.envs import AdversaryEnv\n"
        "env = AdversaryEnv(delta=0.5)\n"
        "env.reset(seed=0)\n"
        "import argparse\n"
        "p = argparse.ArgumentParser()\n"
        "battery_adv_env.cli.agents.add_agent_commands(p.add_subparsers())\n"
        "try:\n"
        "    agents.adversary.train.train_adversary(timesteps=8)\n"
        "except ImportError as exc:\n"
        "    assert 'battery-adv-env[rl]' in str(exc), exc\n"
        "print('ok')\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=False, timeout=120
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"


def test_importing_agents_does_not_import_torch():
    code = (
        "import sys, agents, agents.adversary.learned_registry, agents.controller.policy\n"
        "import battery_adv_env.envs.adversary\n"
        "print('torch' in sys.modules, 'stable_baselines3' in sys.modules)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120
    )
    assert out.stdout.strip() == "False False"


def test_unknown_algorithms_and_missing_files_raise(tmp_path):
    with pytest.raises(
        ValueError, match=r"`algo` must be one of \('ppo', 'sac', 'td3'\), got 'a2c'"
    ):
        _extras.algo_class("a2c")
    with pytest.raises(FileNotFoundError, match=r"`model` file .* does not exist"):
        _extras.load_model(tmp_path / "missing.zip", "ppo")

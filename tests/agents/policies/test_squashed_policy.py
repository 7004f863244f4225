"""`SquashedGaussianPolicy`: PPO's Gaussian squashed by tanh, for the "stretch" action map."""

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from agents.adversary.train import default_hyperparams, train_adversary
from agents.policies import SQUASHED_POLICY_PATH
from battery_adv_env.envs.adversary.spaces import perturbation_from_action


@pytest.fixture(scope="module")
def stretch_run(tmp_path_factory):
    """64 PPO steps of a sequential ARIMA adversary with the "stretch" map (T = 4)."""
    return train_adversary(
        "BatteryAdv/AdversaryARIMA-Sequential-v0",
        timesteps=64,
        out=tmp_path_factory.mktemp("stretch"),
        action_map="stretch",
        eval_freq=64,
        n_eval_episodes=1,
        final_episodes=1,
        progress=False,
        env_kwargs={"episode_length": 4},
        hyperparams={"n_steps": 32, "batch_size": 16},
    )


def test_the_stretch_map_defaults_to_the_squashed_policy():
    assert default_hyperparams("ppo", "sequential", "stretch")["policy"] == SQUASHED_POLICY_PATH
    assert default_hyperparams("ppo", "one_shot", "stretch")["policy"] == SQUASHED_POLICY_PATH
    assert default_hyperparams("ppo", "sequential", "sphere")["policy"] != SQUASHED_POLICY_PATH
    assert default_hyperparams("sac", "sequential", "stretch")["policy"] == "MlpPolicy"


def test_samples_stay_inside_the_box_and_the_mode_is_tanh_of_the_mean(stretch_run):
    import torch

    from agents._extras import load_model

    model = load_model(stretch_run.model_path, "ppo")
    assert type(model.policy).__name__ == "SquashedGaussianPolicy"
    obs = torch.as_tensor(np.linspace(-3.0, 3.0, 4 * 6, dtype=np.float32).reshape(4, 6))
    dist = model.policy.get_distribution(obs)
    mean = dist.distribution.mean
    sample = dist.sample()
    assert torch.all(sample.abs() < 1.0)
    # the log-probability is the Gaussian's of atanh(a) minus log(1 - a^2) (SB3's epsilon 1e-6)
    z = torch.atanh(sample)
    gauss = torch.distributions.Normal(mean, dist.distribution.stddev).log_prob(z).sum(1)
    want = gauss - torch.log(1 - sample**2 + 1e-6).sum(1)
    torch.testing.assert_close(dist.log_prob(sample), want, rtol=1e-4, atol=1e-3)
    act, _ = model.predict(obs[0].numpy(), deterministic=True)
    np.testing.assert_allclose(act, torch.tanh(mean[0]).detach().numpy(), rtol=1e-5, atol=1e-6)
    # through the map, the perturbation's direction is the Gaussian mean's
    d = perturbation_from_action(act, 0.3, action_map="stretch")
    m = mean[0].detach().numpy().astype(float)
    np.testing.assert_allclose(d, 0.3 * m / np.linalg.norm(m), rtol=1e-4, atol=1e-6)


def test_the_learned_attack_reads_the_model(stretch_run):
    from agents.adversary.learned_attack import LearnedAttack

    attack = LearnedAttack(stretch_run.model_path, delta=0.3)
    assert attack.metadata["action_map"] == "stretch"
    res = attack.perturb(np.array([1.0]), np.full(4, 2.0))
    d = res.forecast - 2.0
    assert np.linalg.norm(d) == pytest.approx(0.3, rel=1e-9)
    assert res.size <= 0.3
    want = 0.3 * np.arctanh(res.info["action"]) / np.linalg.norm(np.arctanh(res.info["action"]))
    np.testing.assert_allclose(d, want, rtol=1e-9, atol=1e-12)

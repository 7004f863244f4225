"""`PeakChoicePolicy` / `ConvChoicePolicy`: a categorical choice of where the "peak" bump goes."""

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from agents.policies import PEAK_CHOICE_POLICY_PATH
from battery_adv_env.envs.adversary.basis import PEAK_DECAY


@pytest.fixture(scope="module", params=["PeakChoicePolicy", "ConvChoicePolicy"])
def choice_model(request):
    """A PPO model of each policy on a T = 6 one-shot max-u env, after 64 steps."""
    from stable_baselines3 import PPO

    import agents.policies as policies
    from battery_adv_env.envs.adversary.env import AdversaryEnv

    env = AdversaryEnv(
        victim="mpc", target="max_u", action_map="peak", env_kwargs={"episode_length": 6}
    )
    policy = getattr(policies, request.param)
    kwargs = {"kernel_size": 3} if request.param == "ConvChoicePolicy" else {}
    model = PPO(policy, env, n_steps=32, batch_size=16, n_epochs=2, seed=0, policy_kwargs=kwargs)
    model.learn(64)
    return model, env


def _logits(model, obs):
    """The policy's logits, recomputed from its layers (features, MLP, action net)."""
    import torch

    policy = model.policy
    with torch.no_grad():
        features = policy.extract_features(obs, policy.pi_features_extractor)
        return policy.action_net(policy.mlp_extractor.forward_actor(features))


def test_actions_are_one_hot_and_log_probs_are_the_log_softmax(choice_model):
    import torch

    model, env = choice_model
    obs = torch.as_tensor(np.stack([env.reset(seed=s)[0] for s in range(3)]))
    logits = _logits(model, obs)
    with torch.no_grad():
        actions, _, log_prob = model.policy(obs)
    assert actions.shape == (3, 6)
    assert set(actions.unique().tolist()) == {-1.0, 1.0}
    assert torch.all((actions == 1.0).sum(dim=1) == 1)
    index = actions.argmax(dim=1)
    want = torch.log_softmax(logits, dim=1).gather(1, index[:, None]).ravel()
    torch.testing.assert_close(log_prob, want)
    with torch.no_grad():
        _, log_prob2, entropy = model.policy.evaluate_actions(obs, actions)
    torch.testing.assert_close(log_prob2, want)
    p = torch.softmax(logits, dim=1)
    torch.testing.assert_close(entropy, -(p * torch.log(p)).sum(dim=1))


def test_samples_follow_the_softmax_and_the_mode_is_the_argmax(choice_model):
    import torch

    model, env = choice_model
    obs, _ = env.reset(seed=0)
    t_obs = torch.as_tensor(obs[None])
    logits = _logits(model, t_obs)[0]
    torch.manual_seed(0)
    dist = model.policy.get_distribution(t_obs)
    draws = torch.stack([dist.sample()[0].argmax() for _ in range(3000)])
    freq = torch.bincount(draws, minlength=6).double() / 3000
    np.testing.assert_allclose(freq.numpy(), torch.softmax(logits, 0).numpy(), atol=0.04)
    action, _ = model.predict(obs, deterministic=True)
    assert int(np.argmax(action)) == int(torch.argmax(logits))
    assert sorted(np.unique(action).tolist()) == [-1.0, 1.0]


def test_the_env_pushes_a_bump_at_the_chosen_entry(choice_model, tmp_path):
    from stable_baselines3 import PPO

    model, env = choice_model
    obs, _ = env.reset(seed=1)
    action, _ = model.predict(obs, deterministic=True)
    _, _, _, _, info = env.step(action)
    t = int(np.argmax(action))
    bump = PEAK_DECAY ** np.abs(np.arange(6) - t)
    d = info["forecast"].ravel() - obs[1:7].astype(float)  # obs: x0, forecast, time
    np.testing.assert_allclose(d, info["delta"] * bump / np.linalg.norm(bump), atol=1e-6)
    model.save(tmp_path / "choice.zip")
    loaded = PPO.load(tmp_path / "choice.zip")
    assert type(loaded.policy).__name__ == type(model.policy).__name__
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], action)


@pytest.mark.parametrize("choice_model", ["ConvChoicePolicy"], indirect=True)
def test_the_conv_choices_logits_are_local_scores(choice_model):
    import torch

    model, env = choice_model
    assert type(model.policy).__name__ == "ConvChoicePolicy"
    obs, _ = env.reset(seed=0)
    far = obs.copy()
    far[1 + 5] += 3.0  # the forecast's last entry: two width-3 convolutions reach 2 steps
    logits = [_logits(model, torch.as_tensor(o[None]))[0] for o in (obs, far)]
    torch.testing.assert_close(logits[0][:3], logits[1][:3], rtol=0, atol=0)
    assert not torch.allclose(logits[0][3:], logits[1][3:])


def test_the_paths_name_the_classes():
    import agents.policies as policies

    for path, want in [
        (PEAK_CHOICE_POLICY_PATH, "PeakChoicePolicy"),
        (policies.CONV_CHOICE_POLICY_PATH, "ConvChoicePolicy"),
    ]:
        module, _, name = path.partition(":")
        assert module == "agents.policies"
        assert getattr(policies, name).__name__ == want

"""`PolicyNetwork`: the float64 numpy copy of an SB3 MLP policy, checked against torch itself.

The reference is the policy's own torch network run in float64 (a double
copy of the module), so the copy must agree to float64 rounding; the
jacobian is checked against torch autograd of that double network.
"""

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
import torch
from stable_baselines3 import PPO, SAC

from agents.controller.policy import (
    CONTROLLER_FORMAT,
    RL_READY_STANDARD,
    RLController,
    make_controller_env,
)
from agents.controller.policy_network import PolicyNetwork

ARIMA_ID = "BatteryAdv/BatteryStorageARIMA-v0"


def model(cls=PPO, activation=torch.nn.Tanh):
    env = make_controller_env(ARIMA_ID, episode_length=6, forecast_horizon=4)
    kwargs = {"policy_kwargs": {"activation_fn": activation, "net_arch": [16, 8]}}
    if cls is SAC:
        kwargs = {"buffer_size": 100}
    return cls("MlpPolicy", env, seed=0, device="cpu", **kwargs), env


def double_actor(policy):
    """The policy's actor as float64 torch layers (an independent evaluation)."""
    layers = [m for m in policy.mlp_extractor.policy_net] + [policy.action_net]
    out = []
    for m in layers:
        if isinstance(m, torch.nn.Linear):
            out.append((m.weight.detach().double(), m.bias.detach().double()))
        else:
            out.append(type(m)())
    return out


def double_mean(policy, z, *, grad=False):
    """The mean action by torch in float64, and the input tensor (for autograd)."""
    h = zt = torch.as_tensor(z, dtype=torch.float64).reshape(1, -1).requires_grad_(grad)
    for layer in double_actor(policy):
        h = torch.nn.functional.linear(h, *layer) if isinstance(layer, tuple) else layer(h)
    return h.reshape(-1), zt


@pytest.mark.parametrize("activation", [torch.nn.Tanh, torch.nn.ReLU])
def test_the_copy_is_the_policy_in_float64(activation):
    ppo, env = model(activation=activation)
    net = PolicyNetwork.from_policy(ppo.policy)
    rng = np.random.default_rng(0)
    for _ in range(5):
        z = rng.uniform(-3.0, 3.0, size=env.observation_space.shape)
        want, _ = double_mean(ppo.policy, z)
        np.testing.assert_allclose(net(z), want.detach().numpy(), rtol=1e-12, atol=1e-14)
        # and SB3's own float32 predict, to float32 rounding (before its clip to [-1, 1])
        with torch.no_grad():
            f32 = ppo.policy._predict(torch.as_tensor(z[None], dtype=torch.float32), True)
        np.testing.assert_allclose(net(z), f32.numpy().reshape(-1), rtol=1e-5, atol=1e-6)


def test_the_jacobian_is_torch_autograd_in_float64():
    ppo, env = model()
    net = PolicyNetwork.from_policy(ppo.policy)
    z = np.random.default_rng(1).uniform(-2.0, 2.0, size=env.observation_space.shape)
    a, jac = net.jacobian(z)
    out, zt = double_mean(ppo.policy, z, grad=True)
    want = torch.autograd.grad(out[0], zt)[0].numpy().reshape(1, -1)
    np.testing.assert_allclose(jac, want, rtol=1e-10, atol=1e-13)
    np.testing.assert_array_equal(a, net(z))  # the same arithmetic as the action itself


def test_policies_it_cannot_copy_keep_sb3():
    sac, _ = model(SAC)
    assert PolicyNetwork.from_policy(sac.policy) is None  # squashed, not a Gaussian mean


def meta(env):
    return {
        "format": CONTROLLER_FORMAT,
        "algo": "ppo",
        "system": {k: getattr(env.unwrapped.system, k).tolist() for k in "ABCQR"},
        "window": 4,
        "episode_length": 6,
        "u_min": [1.0],
        "u_max": [5.0],
        "normalisation": {"standard": RL_READY_STANDARD, **env.get_wrapper_attr("scaling").params},
    }


def test_the_controller_follows_weights_changed_in_place():
    ppo, env = model()
    ctrl = RLController(ppo, metadata=meta(env))
    obs = {"state": np.array([0.5]), "forecast": np.full((4, 1), 3.0), "time": [1]}
    before = ctrl.act(obs)
    with torch.no_grad():
        ppo.policy.action_net.bias.add_(0.3)  # what an optimiser step does: in place
    after = ctrl.act(obs)
    z = ctrl.policy_input(obs)
    want = ctrl.to_power(np.clip(double_mean(ppo.policy, z)[0].detach().numpy(), -1.0, 1.0))
    np.testing.assert_allclose(after, want, rtol=1e-12)
    assert not np.allclose(before, after)


def test_bad_layer_lists_raise():
    with pytest.raises(ValueError, match="`activations` must hold one name per hidden layer"):
        PolicyNetwork([(np.eye(2), np.zeros(2))], ["Tanh"])
    with pytest.raises(ValueError, match="`activations` must be among"):
        PolicyNetwork([(np.eye(2), np.zeros(2)), (np.eye(2), np.zeros(2))], ["Sigmoid"])

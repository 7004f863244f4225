"""`PolicyNetwork`: an SB3 Gaussian MLP policy's deterministic action in float64 numpy.

The closed-loop attacks call the RL controller thousands of times per
episode (the online attack rolls the policy out for every candidate; the
white-box one differentiates every step). Through SB3's ``predict`` one
action costs about 2 ms here (training-mode switches, a distribution object,
tensor conversions) and a torch autograd jacobian as much again; the same
network in numpy costs about 30 us and its jacobian is a product of the layer
matrices. `PolicyNetwork` is that copy: the weights are the policy's
(float32, widened to float64), the arithmetic is float64, so its action
agrees with ``predict``'s float32 one to float32 rounding (about 1e-6
relative) and its jacobian is the exact derivative of its own action.

It reads only the policies it can copy exactly: SB3 ``ActorCriticPolicy``
(PPO, A2C) with a flattening feature extractor, an MLP of ``Linear`` layers
and ``Tanh`` / ``ReLU`` activations, a diagonal Gaussian action (its mode is
the mean) and no squashing; `from_policy` returns None for anything else,
and the caller keeps SB3's own path.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["NetworkCache", "PolicyNetwork", "torch_action_jacobian"]

_ACTIVATIONS = ("Tanh", "ReLU")


class PolicyNetwork:
    """The mean action ``a(z)`` of an MLP policy and its jacobian, in float64 numpy.

    Args:
        layers: ``(W, b)`` of each linear layer, input to output (the last
            one is the action head).
        activations: the activation after each hidden layer ("Tanh" or "ReLU").

    Example:
        >>> net = PolicyNetwork([(np.eye(2), np.zeros(2)), (np.ones((1, 2)), np.zeros(1))],
        ...                     ["Tanh"])
        >>> a, jac = net.jacobian(np.array([0.0, 1.0]))
        >>> bool(np.isclose(a[0], np.tanh(1.0))), bool(np.isclose(jac[0, 1], 1 - np.tanh(1.0) ** 2))
        (True, True)
    """

    def __init__(self, layers: list[tuple[np.ndarray, np.ndarray]], activations: list[str]) -> None:
        if len(activations) != len(layers) - 1:
            raise ValueError(
                f"`activations` must hold one name per hidden layer ({len(layers) - 1}), "
                f"got {activations!r}"
            )
        bad = [a for a in activations if a not in _ACTIVATIONS]
        if bad:
            raise ValueError(f"`activations` must be among {_ACTIVATIONS}, got {bad!r}")
        self.layers = [(np.array(W, dtype=float), np.array(b, dtype=float)) for W, b in layers]
        self.activations = list(activations)

    @classmethod
    def from_policy(cls, policy: Any) -> PolicyNetwork | None:
        """Return the copy of an SB3 policy's actor, or None if it is not one it reads exactly."""
        try:
            import torch
            from stable_baselines3.common.distributions import DiagGaussianDistribution
            from stable_baselines3.common.torch_layers import FlattenExtractor
        except ImportError:  # pragma: no cover - the "rl" extra is missing
            return None
        extractor = getattr(policy, "pi_features_extractor", None)
        net = getattr(getattr(policy, "mlp_extractor", None), "policy_net", None)
        head = getattr(policy, "action_net", None)
        if not (
            isinstance(extractor, FlattenExtractor)
            and isinstance(net, torch.nn.Sequential)
            and isinstance(head, torch.nn.Linear)
            and isinstance(getattr(policy, "action_dist", None), DiagGaussianDistribution)
            and not getattr(policy, "squash_output", False)
        ):
            return None
        layers, activations = [], []
        for module in net:
            if isinstance(module, torch.nn.Linear):
                if len(layers) > len(activations):
                    return None  # two linear layers in a row: not an MLP we know
                layers.append(module)
            elif type(module).__name__ in _ACTIVATIONS and len(layers) == len(activations) + 1:
                activations.append(type(module).__name__)
            else:
                return None
        if len(layers) != len(activations):
            return None  # a hidden layer without its activation
        layers.append(head)
        weights = [(m.weight.detach().cpu().numpy(), m.bias.detach().cpu().numpy()) for m in layers]
        return cls(weights, activations)

    def _forward(self, z: np.ndarray) -> tuple[np.ndarray, list[np.ndarray]]:
        """The action and the activations' derivatives (for `jacobian`)."""
        h, slopes = z, []
        for (W, b), act in zip(self.layers[:-1], self.activations, strict=True):
            pre = h @ W.T + b
            if act == "Tanh":
                h = np.tanh(pre)
                slopes.append(1.0 - h * h)
            else:
                h = np.maximum(pre, 0.0)
                slopes.append((pre > 0.0).astype(float))
        W, b = self.layers[-1]
        return h @ W.T + b, slopes

    def __call__(self, z: Any) -> np.ndarray:
        """Return the mean action of ``z`` (shape ``(d,)``, or ``(k, d)`` for k inputs)."""
        return self._forward(np.asarray(z, dtype=float))[0]

    def jacobian(self, z: Any) -> tuple[np.ndarray, np.ndarray]:
        """Return the action ``a(z)`` (shape ``(m,)``) and ``da/dz`` (shape ``(m, d)``)."""
        a, slopes = self._forward(np.asarray(z, dtype=float).reshape(-1))
        jac = self.layers[-1][0]
        for (W, _), slope in zip(self.layers[-2::-1], slopes[::-1], strict=True):
            jac = (jac * slope[None, :]) @ W
        return a, jac


class NetworkCache:
    """The `PolicyNetwork` of a policy, rebuilt when a parameter changed in place.

    Torch counts in-place updates of each tensor (``_version``; an optimiser
    step is one), so the copy is refreshed exactly when the weights moved.
    """

    def __init__(self) -> None:
        self._network: PolicyNetwork | None = None
        self._policy: Any = None
        self._params: list[Any] = []
        self._version: tuple[int, ...] | None = None

    def get(self, policy: Any) -> PolicyNetwork | None:
        """Return the copy of ``policy`` (None if it has none: see `PolicyNetwork.from_policy`)."""
        if policy is not self._policy:
            params = getattr(policy, "parameters", None)
            self._policy, self._version = policy, None
            self._params = list(params()) if callable(params) else []
        if not self._params:
            return None
        version = tuple(t._version for t in self._params)
        if self._version != version:
            self._network = PolicyNetwork.from_policy(policy)
            self._version = version
        return self._network


def torch_action_jacobian(model: Any, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return SB3's deterministic action of ``z`` (before its clip) and ``da/dz``, by autograd.

    The path of the policies `PolicyNetwork` does not read (SAC, TD3, squashed
    or custom networks): ``policy._predict`` in evaluation mode, one backward
    pass per action entry.

    Raises:
        TypeError: if ``model`` has no torch policy (``model.policy._predict``).
    """
    from agents._extras import require_torch

    policy = getattr(model, "policy", None)
    if not callable(getattr(policy, "_predict", None)):
        raise TypeError(
            "`controller` needs an SB3 model with a torch policy for its jacobian, "
            f"got {type(model).__name__}"
        )
    torch = require_torch()
    was_training = policy.training
    policy.set_training_mode(False)
    try:
        zt = torch.as_tensor(z.reshape(1, -1), device=policy.device).requires_grad_(True)
        action = policy._predict(zt, deterministic=True).reshape(-1)
        rows = [
            torch.autograd.grad(action[i], zt, retain_graph=True)[0] for i in range(len(action))
        ]
        with torch.no_grad():  # leave no autograd graph in the policy (it must deepcopy)
            policy._predict(zt.detach(), deterministic=True)
    finally:
        policy.set_training_mode(was_training)
    da_dz = np.stack([r.detach().cpu().numpy().reshape(-1) for r in rows]).astype(float)
    return action.detach().cpu().numpy().astype(np.float32), da_dz

"""`clone_actor`: behaviour cloning of labelled (observation, action) pairs into an SB3 actor.

The teacher of `agents.adversary.teacher` acts by a feedback law; the adversary deployed
is an ordinary SB3 PPO policy (`agents.policies.SquashedGaussianPolicy`) that
reads only its observation. Cloning fits the policy's action mean (before the
``tanh``) to the teacher's pre-``tanh`` actions in direction (the "stretch"
action map reads only the direction) with a small squared-error term that
keeps the scale near the teacher's.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from battery_adv_env._validation import check_positive_int

__all__ = ["clone_actor"]


def clone_actor(
    model: Any,
    observations: np.ndarray,
    actions: np.ndarray,
    *,
    epochs: int = 30,
    batch_size: int = 256,
    learning_rate: float = 1e-3,
    seed: int = 0,
) -> list[float]:
    """Fit ``model``'s actor mean to ``actions`` on ``observations`` (in place); the losses.

    The loss of a batch is ``mean(1 - cos(mean, action) + 0.01 |mean - action|^2 / k)``
    (``k`` the action size), minimised by Adam over the actor's layers (features,
    the policy branch and the action head; the critic is left alone).

    Args:
        model: an SB3 PPO model with an MLP actor-critic policy.
        observations: shape ``(N, obs_dim)``, the policy's observations.
        actions: shape ``(N, k)``, the target pre-``tanh`` action means.
        epochs: passes over the data (>= 1).
        batch_size: pairs per step (>= 1).
        learning_rate: Adam's step size (> 0).
        seed: seeds the shuffling (torch's generator).

    Returns:
        The mean loss of each epoch.

    Raises:
        ValueError: on mismatched shapes, no pairs, or a bad setting.
    """
    import torch

    epochs = check_positive_int(epochs, "epochs")
    batch_size = check_positive_int(batch_size, "batch_size")
    if not learning_rate > 0:
        raise ValueError(f"`learning_rate` must be > 0, got {learning_rate!r}")
    obs = np.asarray(observations, dtype=np.float32)
    act = np.asarray(actions, dtype=np.float32)
    if obs.ndim != 2 or act.ndim != 2 or obs.shape[0] != act.shape[0] or obs.shape[0] == 0:
        raise ValueError(
            "`observations` and `actions` must be 2-D with the same number (> 0) of rows, "
            f"got shapes {obs.shape} and {act.shape}"
        )
    policy = model.policy
    params = [
        *policy.features_extractor.parameters(),
        *policy.mlp_extractor.policy_net.parameters(),
        *policy.action_net.parameters(),
    ]
    opt = torch.optim.Adam(params, lr=learning_rate)
    X, Y = torch.as_tensor(obs), torch.as_tensor(act)
    gen = torch.Generator().manual_seed(int(seed))
    losses = []
    policy.set_training_mode(True)
    for _ in range(epochs):
        order, total = torch.randperm(len(X), generator=gen), 0.0
        for start in range(0, len(X), batch_size):
            idx = order[start : start + batch_size]
            features = policy.extract_features(X[idx], policy.pi_features_extractor)
            mean = policy.action_net(policy.mlp_extractor.forward_actor(features))
            cos = torch.nn.functional.cosine_similarity(mean, Y[idx], dim=1)
            loss = ((1.0 - cos) + 0.01 * ((mean - Y[idx]) ** 2).mean(1)).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(idx)
        losses.append(total / len(X))
    policy.set_training_mode(False)
    return losses

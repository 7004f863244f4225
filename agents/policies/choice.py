"""PPO policies choosing where the "peak" map's bump goes: a categorical over the action's entries.

The "peak" action map (`battery_adv_env.envs.adversary.basis`) reads only the
argmax of its action. Under a Gaussian policy on the scores (`TanhMeanPolicy`,
`ConvScorePolicy`) where the bump goes is the argmax of noisy scores: the
choice moves only when the noise flips the argmax, and PPO's credit goes to
all 120 score entries at once. Here the policy draws the entry from a
categorical (a softmax of logits over the entries) and acts with its ``+-1``
one-hot vector, so PPO gets the choice's log-probability and entropy in closed
form. `peak_choice_policy` takes its logits from SB3's MLP, `conv_choice_policy`
from `agents.policies.conv`'s translation-equivariant per-time-step scores.
Nothing here reads the victim. The classes are built on first access of
`agents.policies.PeakChoicePolicy` / ``ConvChoicePolicy`` (torch imported then).
"""

from __future__ import annotations

from typing import Any

__all__ = ["conv_choice_policy", "one_hot_categorical", "peak_choice_policy"]


def one_hot_categorical() -> type:
    """Build the distribution class: SB3's categorical, actions as ``+-1`` one-hot vectors.

    ``sample`` / ``mode`` return ``2 onehot(i) - 1`` (shape ``(batch, k)``),
    ``log_prob`` accepts those (read by their argmax) or indices.

    Returns:
        A subclass of SB3's ``CategoricalDistribution``.

    Example:
        >>> import torch
        >>> dist = one_hot_categorical()(3).proba_distribution(torch.tensor([[0.0, 2.0, 0.0]]))
        >>> dist.mode().tolist()
        [[-1.0, 1.0, -1.0]]
        >>> round(float(dist.log_prob(dist.mode())[0].exp()), 4)  # e^2 / (e^2 + 2)
        0.787
    """
    from agents._extras import require_sb3

    require_sb3()
    import torch as th
    from stable_baselines3.common.distributions import CategoricalDistribution

    class OneHotCategorical(CategoricalDistribution):
        """SB3's categorical over ``k`` entries, with actions as ``+-1`` one-hot vectors."""

        def _one_hot(self, index: Any) -> Any:
            return 2.0 * th.nn.functional.one_hot(index, self.action_dim).float() - 1.0

        def log_prob(self, actions: Any) -> Any:
            index = actions.argmax(dim=-1) if actions.dim() > 1 else actions.long()
            return super().log_prob(index)

        def sample(self) -> Any:
            return self._one_hot(super().sample())

        def mode(self) -> Any:
            return self._one_hot(super().mode())

    return OneHotCategorical


def peak_choice_policy() -> type:
    """Build `PeakChoicePolicy`: SB3's MLP actor-critic choosing one action entry.

    The MLP's action net gives one logit per entry; the action is ``+1`` at
    the drawn entry and ``-1`` elsewhere (the deterministic action: the most
    likely entry). ``log_std_init`` is accepted and unused (no Gaussian).

    Returns:
        The policy class (an SB3 ``ActorCriticPolicy``).

    Example:
        >>> from stable_baselines3 import PPO
        >>> from battery_adv_env.envs import AdversaryEnv
        >>> env = AdversaryEnv(victim="mpc", target="max_u", action_map="peak")
        >>> model = PPO(peak_choice_policy(), env, n_steps=8, batch_size=8, seed=0)
        >>> action, _ = model.predict(env.reset(seed=0)[0], deterministic=True)
        >>> action.shape, sorted(set(action.tolist())), int((action == 1).sum())
        ((50,), [-1.0, 1.0], 1)
    """
    from agents._extras import require_sb3

    require_sb3()
    from stable_baselines3.common.policies import ActorCriticPolicy
    from stable_baselines3.common.preprocessing import get_action_dim

    dist_class = one_hot_categorical()

    class PeakChoicePolicy(ActorCriticPolicy):
        """PPO's MLP policy choosing one action entry with a softmax over the entries."""

        def _build(self, lr_schedule: Any) -> None:
            self.action_dist = dist_class(get_action_dim(self.action_space))
            super()._build(lr_schedule)

    return PeakChoicePolicy


def conv_choice_policy(conv_score_policy: type) -> type:
    """Build `ConvChoicePolicy`: the categorical choice with `ConvScorePolicy`'s scores as logits.

    The same convolution scores every time step from the forecast around it
    (what it learns at one time holds at all others), and the softmax of the
    scores over the window is the choice. Policy keyword arguments are
    `ConvScorePolicy`'s.

    Args:
        conv_score_policy: the `ConvScorePolicy` class to build on
            (`agents.policies.ConvScorePolicy`).

    Returns:
        The policy class (an SB3 ``ActorCriticPolicy``).

    Raises:
        TypeError: if ``conv_score_policy`` is not a class.

    Example:
        >>> from stable_baselines3 import PPO
        >>> from agents.policies import ConvScorePolicy
        >>> from battery_adv_env.envs import AdversaryEnv
        >>> env = AdversaryEnv(victim="mpc", target="max_u", action_map="peak")
        >>> policy = conv_choice_policy(ConvScorePolicy)
        >>> model = PPO(policy, env, n_steps=8, batch_size=8, seed=0)
        >>> action, _ = model.predict(env.reset(seed=0)[0], deterministic=True)
        >>> action.shape, int((action == 1).sum())
        ((50,), 1)
        >>> conv_choice_policy("ConvScorePolicy")
        Traceback (most recent call last):
        ...
        TypeError: `conv_score_policy` must be a class, got 'ConvScorePolicy'
    """
    if not isinstance(conv_score_policy, type):
        raise TypeError(f"`conv_score_policy` must be a class, got {conv_score_policy!r}")
    from stable_baselines3.common.preprocessing import get_action_dim
    from torch import nn

    dist_class = one_hot_categorical()

    class ConvChoicePolicy(conv_score_policy):  # type: ignore[misc, valid-type]
        """PPO actor-critic: a 1-D conv's per-time-step scores are the logits of the choice."""

        def _build(self, lr_schedule: Any) -> None:
            self.action_dist = dist_class(get_action_dim(self.action_space))
            super()._build(lr_schedule)
            self.action_net = nn.Identity()  # unbounded logits (no parameters: same optimizer)

    return ConvChoicePolicy

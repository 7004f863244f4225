"""PPO policies of the adversary: Gaussian (`TanhMeanPolicy`, ...) and categorical choices.

`TanhMeanPolicy` is SB3's MLP actor-critic with the Gaussian's mean squashed
by ``tanh``. `SquashedGaussianPolicy` squashes the whole Gaussian sample
(noise included) by ``tanh``, for the "stretch" action map. `PeakChoicePolicy`
draws one action entry from a categorical distribution (a softmax over the
entries) and acts with its one-hot vector, for the "peak" action map (which
only reads the argmax of the action); `ConvChoicePolicy` is its variant whose
logits are `ConvScorePolicy`'s per-time-step scores. `ConvScorePolicy`
is the translation-equivariant variant of `TanhMeanPolicy` for the "peak"
action map: a 1-D convolution over the forecast window scores every time step
(see `agents.policies.conv`). The classes are built on first access
(importing this module needs no torch).
SB3 stores the policy class by reference in a saved model (e.g.
``agents.policies.TanhMeanPolicy``).
"""

from __future__ import annotations

from typing import Any

__all__ = [
    "CONV_CHOICE_POLICY_PATH",
    "CONV_POLICY_PATH",
    "PEAK_CHOICE_POLICY_PATH",
    "POLICY_PATH",
    "SQUASHED_POLICY_PATH",
    "ConvChoicePolicy",
    "ConvScorePolicy",
    "PeakChoicePolicy",
    "SquashedGaussianPolicy",
    "TanhMeanPolicy",
]

#: The ``"module:name"`` reference of `TanhMeanPolicy` in hyperparameters.
POLICY_PATH = "agents.policies:TanhMeanPolicy"
#: The ``"module:name"`` reference of `ConvScorePolicy` in hyperparameters.
CONV_POLICY_PATH = "agents.policies:ConvScorePolicy"
#: The ``"module:name"`` reference of `SquashedGaussianPolicy` in hyperparameters.
SQUASHED_POLICY_PATH = "agents.policies:SquashedGaussianPolicy"
#: The ``"module:name"`` reference of `PeakChoicePolicy` in hyperparameters.
PEAK_CHOICE_POLICY_PATH = "agents.policies:PeakChoicePolicy"
#: The ``"module:name"`` reference of `ConvChoicePolicy` in hyperparameters.
CONV_CHOICE_POLICY_PATH = "agents.policies:ConvChoicePolicy"


def _tanh_mean_policy() -> type:
    """Build `TanhMeanPolicy` (SB3's MLP actor-critic with ``tanh`` on the Gaussian's mean)."""
    from agents._extras import require_sb3

    require_sb3()
    from stable_baselines3.common.policies import ActorCriticPolicy
    from torch import nn

    class TanhMeanPolicy(ActorCriticPolicy):
        """PPO's MLP policy with the action mean squashed into ``(-1, 1)`` by ``tanh``.

        SB3 clips PPO's Gaussian actions to the box, so an unbounded mean can
        drift far outside ``[-1, 1]``, where clipping flattens the direction
        the scale-free action map reads (a ``c v1`` with ``c > 1`` clips to a
        flatter vector). Keeping the mean inside the box avoids that plateau.
        """

        def _build(self, lr_schedule: Any) -> None:
            super()._build(lr_schedule)
            self.action_net = nn.Sequential(self.action_net, nn.Tanh())
            self.optimizer = self.optimizer_class(
                self.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs
            )

    TanhMeanPolicy.__module__ = __name__
    TanhMeanPolicy.__qualname__ = "TanhMeanPolicy"
    return TanhMeanPolicy


def _squashed_gaussian_policy() -> type:
    """Build `SquashedGaussianPolicy` (SB3's MLP actor-critic, action ``tanh(N(mean, std))``)."""
    from agents._extras import require_sb3

    require_sb3()
    from stable_baselines3.common.distributions import SquashedDiagGaussianDistribution
    from stable_baselines3.common.policies import ActorCriticPolicy
    from stable_baselines3.common.preprocessing import get_action_dim

    class SquashedGaussianPolicy(ActorCriticPolicy):
        """PPO's MLP policy whose Gaussian sample is squashed into ``(-1, 1)`` by ``tanh``.

        The action ``a = tanh(z)``, ``z ~ N(mean, std)`` never leaves the box,
        so SB3 clips nothing. With the "stretch" action map (``atanh`` then the
        sphere map) the perturbation's direction is that of ``z``: the mean may
        grow along its direction to shrink the direction's relative noise, and
        the ratios of its entries survive (under `TanhMeanPolicy` with the
        "sphere" map the growing entries saturate at the box's edge one after
        another and the direction flattens). The deterministic action is
        ``tanh(mean)``. The log-probability carries SB3's ``tanh`` correction;
        the entropy has no closed form (PPO then estimates it from the
        log-probabilities).
        """

        def __init__(self, *args: Any, **kwargs: Any) -> None:
            kwargs.pop("squash_output", None)  # SB3 accepts True only with gSDE
            super().__init__(*args, **kwargs)
            self._squash_output = True  # predict() maps [-1, 1] to the box instead of clipping

        def _build(self, lr_schedule: Any) -> None:
            self.action_dist = SquashedDiagGaussianDistribution(get_action_dim(self.action_space))
            super()._build(lr_schedule)

    SquashedGaussianPolicy.__module__ = __name__
    SquashedGaussianPolicy.__qualname__ = "SquashedGaussianPolicy"
    return SquashedGaussianPolicy


def _peak_choice_policy() -> type:
    from agents.policies.choice import peak_choice_policy

    cls = peak_choice_policy()
    cls.__module__ = __name__
    cls.__qualname__ = "PeakChoicePolicy"
    return cls


def _conv_choice_policy() -> type:
    from agents.policies.choice import conv_choice_policy

    cls = conv_choice_policy(__getattr__("ConvScorePolicy"))
    cls.__module__ = __name__
    cls.__qualname__ = "ConvChoicePolicy"
    return cls


def _conv_score_policy() -> type:
    from agents.policies.conv import conv_score_policy

    cls = conv_score_policy()
    cls.__module__ = __name__
    cls.__qualname__ = "ConvScorePolicy"
    return cls


_LAZY: dict[str, type] = {}
_BUILDERS = {
    "TanhMeanPolicy": _tanh_mean_policy,
    "SquashedGaussianPolicy": _squashed_gaussian_policy,
    "PeakChoicePolicy": _peak_choice_policy,
    "ConvChoicePolicy": _conv_choice_policy,
    "ConvScorePolicy": _conv_score_policy,
}


def __getattr__(name: str) -> Any:
    """Create a policy class on first access (so importing this module needs no torch)."""
    if name in _BUILDERS:
        if name not in _LAZY:
            _LAZY[name] = _BUILDERS[name]()
        return _LAZY[name]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

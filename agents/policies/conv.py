"""`ConvScorePolicy`: a translation-equivariant PPO actor that scores every forecast time step.

With the "peak" action map (`battery_adv_env.envs.adversary.basis`) the
action is a score per time step, and the perturbation a bump of the forecast
at the highest score. Where to push depends on the forecast *around* each
time (the victim's plan at ``t`` is a local smoothing of the forecast near
``t``), so the actor here is a 1-D convolution over the window: the same
small filter scores every time step, and what it learns at one time holds at
all others. Its input channels are the forecast, the state (broadcast), the
observation's time entry and three position channels (the relative position
and two decaying edge markers), so the scores can still differ at the window's
ends, where the plan depends on the state ``x0`` and on the horizon's end.
The critic is SB3's MLP on the flat observation. Nothing here reads the
victim: the policy sees the observation of `flat_observation` only.

The class is built by `conv_score_policy` (torch imported only then);
`agents.policies.ConvScorePolicy` is the name saved models refer to.
"""

from __future__ import annotations

from typing import Any

__all__ = ["conv_score_policy"]


def _score_extractor(nn: Any, th: Any) -> type:
    """The actor-critic extractor: conv scores for the actor, an MLP for the critic."""

    class ConvScoreExtractor(nn.Module):
        """Per-time-step conv scores (``rows * p``) and a tanh MLP latent for the critic."""

        def __init__(
            self,
            features_dim: int,
            *,
            n: int,
            p: int,
            rows: int,
            channels: int,
            kernel_size: int,
            conv_layers: int,
            critic: tuple[int, ...],
        ) -> None:
            super().__init__()
            window, rest = divmod(features_dim - n - 1, p)
            if rest or window < rows:
                raise ValueError(
                    f"an observation of {features_dim} entries does not hold a window of "
                    f">= {rows} rows with n={n}, p={p}"
                )
            self.n, self.p, self.rows, self.window = n, p, rows, window
            s = th.arange(window, dtype=th.float32)
            pos = th.stack([s / max(1, window - 1), th.exp(-s / 2), th.exp((s - window + 1) / 2)])
            self.register_buffer("positions", pos[None])
            layers: list[Any] = []
            width = p + n + 1 + pos.shape[0]
            for _ in range(conv_layers):
                layers += [nn.Conv1d(width, channels, kernel_size, padding=kernel_size // 2)]
                layers += [nn.Tanh()]
                width = channels
            layers.append(nn.Conv1d(width, p, 1))
            self.conv = nn.Sequential(*layers)
            mlp: list[Any] = []
            width = features_dim
            for size in critic:
                mlp += [nn.Linear(width, size), nn.Tanh()]
                width = size
            self.critic = nn.Sequential(*mlp)
            self.latent_dim_pi = rows * p
            self.latent_dim_vf = width

        def forward_actor(self, features: Any) -> Any:
            batch = features.shape[0]
            n, p, window = self.n, self.p, self.window
            forecast = features[:, n : n + window * p].reshape(batch, window, p).transpose(1, 2)
            scalars = th.cat([features[:, :n], features[:, -1:]], dim=1)
            inputs = th.cat(
                [
                    forecast,
                    scalars[:, :, None].expand(-1, -1, window),
                    self.positions.expand(batch, -1, -1),
                ],
                dim=1,
            )
            scores = self.conv(inputs)[:, :, : self.rows]
            return scores.transpose(1, 2).reshape(batch, self.rows * p)

        def forward_critic(self, features: Any) -> Any:
            return self.critic(features)

        def forward(self, features: Any) -> tuple[Any, Any]:
            return self.forward_actor(features), self.forward_critic(features)

    return ConvScoreExtractor


def conv_score_policy() -> type:
    """Build the `ConvScorePolicy` class (needs the "rl" extra).

    Policy keyword arguments (``policy_kwargs``): ``n`` (state size, default
    1), ``p`` (forecast channels, default 1), ``channels`` (default 32),
    ``kernel_size`` (odd, default 9), ``conv_layers`` (default 2) and
    ``critic`` (the critic MLP's widths, default ``(64, 64)``); the scored
    rows are the action's size over ``p``. The mean action is ``tanh`` of the
    scores, as in `TanhMeanPolicy`.

    Returns:
        The policy class (an SB3 ``ActorCriticPolicy``).

    Example:
        >>> import numpy as np
        >>> from stable_baselines3 import PPO
        >>> from battery_adv_env.envs import AdversaryEnv
        >>> policy = conv_score_policy()
        >>> env = AdversaryEnv(victim="mpc", target="max_u", action_map="peak")
        >>> model = PPO(policy, env, n_steps=8, batch_size=8, seed=0)
        >>> obs, _ = env.reset(seed=0)
        >>> action, _ = model.predict(obs, deterministic=True)
        >>> action.shape, bool(np.all(np.abs(action) < 1))
        ((50,), True)
    """
    from agents._extras import require_sb3

    require_sb3()
    import torch as th
    from stable_baselines3.common.policies import ActorCriticPolicy
    from torch import nn

    extractor = _score_extractor(nn, th)

    class ConvScorePolicy(ActorCriticPolicy):
        """PPO actor-critic whose actor is a 1-D conv scoring each forecast time step."""

        def __init__(
            self,
            *args: Any,
            n: int = 1,
            p: int = 1,
            channels: int = 32,
            kernel_size: int = 9,
            conv_layers: int = 2,
            critic: tuple[int, ...] = (64, 64),
            **kwargs: Any,
        ) -> None:
            if kernel_size < 1 or kernel_size % 2 == 0:
                raise ValueError(f"`kernel_size` must be odd and >= 1, got {kernel_size!r}")
            self._conv_args = dict(
                n=int(n),
                p=int(p),
                channels=int(channels),
                kernel_size=int(kernel_size),
                conv_layers=int(conv_layers),
                critic=tuple(int(c) for c in critic),
            )
            super().__init__(*args, **kwargs)

        def _build_mlp_extractor(self) -> None:
            rows = int(self.action_space.shape[0]) // self._conv_args["p"]
            self.mlp_extractor = extractor(self.features_dim, rows=rows, **self._conv_args)

        def _build(self, lr_schedule: Any) -> None:
            super()._build(lr_schedule)
            self.action_net = nn.Tanh()  # the conv's last layer is the score
            self.optimizer = self.optimizer_class(
                self.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs
            )

        def _get_constructor_parameters(self) -> dict[str, Any]:
            data = super()._get_constructor_parameters()
            data.update(self._conv_args)
            return data

    return ConvScorePolicy

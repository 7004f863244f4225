"""Attacks on the demand forecast, each an `Attack` with ``perturb(x0, forecast)``.

One-shot attacks on one plan: `CostAttack` (Theorem 1's optimal attack on the
LQR), `GradientAttack` (FGSM / PGD through any convex controller), `RandomAttack`
(the control-agnostic baseline), `InfeasibilityAttack` (push an MPC with state
bounds into infeasibility), `StealthyCostAttack` (the largest cost increase a
quadratic detector does not see). Attacks on a whole receding-horizon episode
(`battery_adv_env.attacks.episode`): `ClosedLoopAttack`, `OnlineAttack`,
`ReplayAttack`. Budgets and norms: `NORMS`, `norm_of`, `project`; targets
``h(u, x)``: `TARGETS`.
"""

from __future__ import annotations

from battery_adv_env._lazy import lazy_exports

__all__ = [
    "NORMS",
    "TARGETS",
    "Attack",
    "AttackResult",
    "ClosedLoopAttack",
    "ClosedLoopResult",
    "CostAttack",
    "GradientAttack",
    "InfeasibilityAttack",
    "OnlineAttack",
    "RandomAttack",
    "ReplayAttack",
    "StealthyCostAttack",
    "norm_of",
    "project",
]

#: Where each public name is defined (imported on first access, PEP 562).
_WHERE = {
    "Attack": "battery_adv_env.attacks.base",
    "AttackResult": "battery_adv_env.attacks.base",
    "ClosedLoopAttack": "battery_adv_env.attacks.episode.closed_loop",
    "ClosedLoopResult": "battery_adv_env.attacks.episode.replay",
    "CostAttack": "battery_adv_env.attacks.cost",
    "GradientAttack": "battery_adv_env.attacks.gradient",
    "InfeasibilityAttack": "battery_adv_env.attacks.infeasibility",
    "NORMS": "battery_adv_env.attacks.base",
    "OnlineAttack": "battery_adv_env.attacks.episode.online",
    "RandomAttack": "battery_adv_env.attacks.random",
    "ReplayAttack": "battery_adv_env.attacks.episode.replay",
    "StealthyCostAttack": "battery_adv_env.attacks.stealthy",
    "TARGETS": "battery_adv_env.attacks.targets",
    "norm_of": "battery_adv_env.attacks.base",
    "project": "battery_adv_env.attacks.base",
}

__getattr__, __dir__ = lazy_exports(__name__, _WHERE, __all__)

"""Defenses against forecast attacks: the robust MPC and certificates of robustness.

- `RobustMPCController`: plans against the worst true demand within an l2 ball
  of the forecast (S-lemma, exact), a `Controller` like the others.
- `certify`: guaranteed upper bounds, computed without search, on how much any
  attack within a budget can raise a controller's realised cost, its largest
  input and its input's l1 norm (`Certificate`).
"""

from battery_adv_env.defenses.certify import Certificate, certify
from battery_adv_env.defenses.robust_mpc import RobustMPCController

__all__ = ["Certificate", "RobustMPCController", "certify"]

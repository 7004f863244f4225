"""The feasibility certificate every "optimal" MPC plan must pass (two scalar tests).

The fast solver's KKT test (`battery_adv_env.control.qp.kkt`) measures the
primal violation relative to ``max(1, largest |u|, |x| or bound)``: a plan of
huge inputs whose states break a bound by 3.8 units passed it, and was called
"optimal" on a problem the LP says is infeasible. `PlanCertificate` adds the
absolute test on numbers the solver already returns:

- ``violation`` (total excess over the state bounds and the energy budget) at
  most ``KKT_OPTIMAL (T n + 1) max(1, largest finite |state bound|, E)``: each
  entry of the plan meets its bound to the KKT test's tolerance at the bounds'
  own scale;
- with state bounds, the plan's cost at most ``lambda_min(R) (1e7 b)^2`` (``b``
  that bound scale): ``J >= lambda_min(R) |u|^2``, so ``|u| <= 1e7 b`` and the
  rollout's rounding (``~ 2.2e-16 |u|`` a step) stays below the tolerance. A
  plan beyond it is not trusted even when its float rollout looks feasible
  (inputs of 4e16 made an infeasible problem look feasible to 1e-11).

A plan that fails goes to the reference solver, and a reference plan that fails
is not "optimal" (see `battery_adv_env.control.mpc.fallback`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from battery_adv_env.control.qp import KKT_OPTIMAL
from battery_adv_env.control.reference import Bounds

__all__ = ["ROUNDING_RANGE", "PlanCertificate"]

#: How far beyond the bounds' scale a plan's inputs may reach and still be certified.
ROUNDING_RANGE = 1e7


@dataclass(frozen=True)
class PlanCertificate:
    """The two limits of the module docstring for one controller.

    Attributes:
        violation_tol: the largest total violation of a certified plan.
        cost_limit: the largest cost ``J`` of a certified plan (``inf`` without
            state bounds).
        scale: ``max(1, largest finite |state bound|, E)``.

    Example:
        >>> import numpy as np
        >>> from battery_adv_env.control.reference import Bounds
        >>> lo, hi = np.zeros((4, 1)), np.ones((4, 1))
        >>> cert = PlanCertificate.of(Bounds(lo, hi, -np.inf * hi, 2.0 * hi, None), np.eye(1))
        >>> cert.passes(1e-9, 10.0), cert.passes(0.5, 10.0)
        (True, False)
    """

    violation_tol: float
    cost_limit: float
    scale: float = 1.0

    @classmethod
    def of(cls, bounds: Bounds, R: np.ndarray) -> PlanCertificate:
        """The certificate of a controller's validated ``bounds`` and input weight ``R``."""
        T, n = bounds.x_lo.shape
        finite = [np.abs(b[np.isfinite(b)]) for b in (bounds.x_lo, bounds.x_hi)]
        scale = max([1.0, *(float(f.max()) for f in finite if f.size)])
        if bounds.energy is not None:
            scale = max(scale, bounds.energy)
        tol = KKT_OPTIMAL * (T * n + 1) * scale
        if not bounds.has_state:
            return cls(tol, math.inf, scale)
        lam = float(np.linalg.eigvalsh(0.5 * (R + R.T))[0])
        reach = ROUNDING_RANGE * scale  # inf beyond float64, not an OverflowError
        return cls(tol, lam * reach * reach, scale)

    def passes(self, violation: Any, cost: Any) -> Any:
        """Whether a plan of this total ``violation`` and cost ``J`` is certified.

        Elementwise for arrays of plans (a bool array), a bool for one plan.
        """
        return (violation <= self.violation_tol) & (cost <= self.cost_limit)

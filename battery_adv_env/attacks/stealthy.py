"""`StealthyCostAttack`: the largest LQR cost increase that a quadratic detector does not see.

For the LQR the cost increase of a perturbation ``d`` of the forecast is
``d' Psi d`` (Theorem 1 of the paper, ``Psi`` of `LiftedSystem`). A quadratic
detector (`battery_adv_env.defenses.ChiSquareDetector`,
`battery_adv_env.defenses.ConsistencyDetector`) scores the tampered forecast
by ``(d - c)' W (d - c)`` (its `quadratic_form`: the residual is affine in
the forecast). The stealthy attack solves::

    max_d  d' Psi d   s.t.  ||d||_2 <= delta,   (d - c)' W (d - c) <= tau

exactly through the generalised eigenproblem ``Psi v = mu W v`` or the
S-lemma dual when the detector's constraint binds (see
`battery_adv_env.attacks._qcqp`); ``status`` says which case holds and whether
the SDP relaxation is tight: "budget_binds", "detector_binds", "sdp_tight",
"sdp_relaxed" (a feasible ``d`` with a gap to the bound) or "infeasible".

What the attacker knows decides ``c`` and ``tau``:

- by default the realised demand is unknown (it lies in the future), the clean
  residual is noise ``N(0, Sigma)`` and ``c = 0``: with ``detection_rate=None``
  the perturbation alone does not alarm (``d' W d <= threshold``); with
  ``detection_rate = beta`` the detection probability under the fitted
  Gaussian model is at most ``beta`` (``d' W d`` bounded by the noncentrality
  at which it equals ``beta``);
- ``perturb(..., evidence=...)`` gives it the realised demand of the window (or
  the history, for the consistency test): the statistic is then known exactly
  and stays under the threshold (``c`` is the clean residual's offset).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.stats

from battery_adv_env.attacks._qcqp import max_quadratic_two_ellipsoids
from battery_adv_env.attacks._trs import top_space
from battery_adv_env.attacks.base import Attack, AttackResult
from battery_adv_env.control.base import Controller
from battery_adv_env.control.lqr import LQRController
from battery_adv_env.defenses.detectors.base import QuadraticDetector, check_rate

__all__ = [
    "StealthyCostAttack",
]

#: Statuses whose ``d`` is the proven maximiser.
EXACT = ("budget_binds", "detector_binds", "sdp_tight")


class StealthyCostAttack(Attack):
    """The optimal l2 attack on the LQR's cost subject to a quadratic detector's threshold.

    Args:
        controller: the victim (an `LQRController` for the cost increase to be
            exactly ``d' Psi d``; another `Controller` gets the same ``d`` as a
            heuristic); its ``horizon`` is the forecast length ``T``.
        delta: the l2 budget, ``>= 0``.
        detector: a fitted quadratic detector whose window is ``T``.
        false_alarm_rate: the detector's clean alarm rate, in ``(0, 1)``; it
            sets the threshold the statistic must stay under.
        detection_rate: None, or the largest detection probability ``beta``
            accepted when the realised demand is unknown (see the module).

    Raises:
        TypeError: if ``controller`` is not a `Controller` or ``detector`` not a
            quadratic detector.
        ValueError: on a negative or NaN ``delta``, a rate outside ``(0, 1)``, or
            a detector window different from the controller's horizon.
        NotFittedError: if ``detector`` is not fitted.

    ``info``: "guaranteed_increase" (``d' Psi d``), "upper_bound", "gap",
    "binding", "statistic" (the detector's statistic of ``d``, as the form
    gives it), "tau", "exact_form" (whether the form is the statistic itself),
    "detection_probability" (under the Gaussian model, ``c = 0`` only) and
    "optimal" (exact status and an LQR victim).

    Example:
        >>> import numpy as np
        >>> from battery_adv_env import InputDrivenSystem
        >>> from battery_adv_env.control import LQRController
        >>> from battery_adv_env.defenses import ChiSquareDetector
        >>> system = InputDrivenSystem.paper()
        >>> det = ChiSquareDetector(24, covariance=0.25 * np.eye(24))
        >>> attack = StealthyCostAttack(LQRController(system, 24), 20.0, det, 0.05)
        >>> res = attack.perturb(1.0, np.full(24, 15.0))
        >>> res.status, bool(res.info["statistic"] <= det.threshold(0.05))
        ('detector_binds', True)
    """

    def __init__(
        self,
        controller: Controller,
        delta: float,
        detector: Any,
        false_alarm_rate: float,
        *,
        detection_rate: float | None = None,
    ) -> None:
        super().__init__(delta, "l2")
        if not isinstance(controller, Controller):
            raise TypeError(f"`controller` must be a Controller, got {type(controller).__name__}")
        if not isinstance(detector, QuadraticDetector):
            raise TypeError(
                "`detector` must be a quadratic detector (ChiSquareDetector or "
                f"ConsistencyDetector, with quadratic_form), got {type(detector).__name__}"
            )
        detector.require_fitted("detector")
        T, p = controller.horizon, controller.system.p
        if detector.window != T or (detector.p is not None and detector.p != p):
            raise ValueError(
                f"`detector` must test windows of the controller's horizon {T} with {p} "
                f"component(s), got window {detector.window} with {detector.p}"
            )
        self.controller = controller
        self.system = controller.system
        self.detector = detector
        self.false_alarm_rate = check_rate(false_alarm_rate)
        self.detection_rate = (
            None if detection_rate is None else check_rate(detection_rate, "detection_rate")
        )
        self._cache: dict[tuple[float, float], Any] = {}
        self._psi = np.asarray(self.system.lift(T).Psi)
        self._psi_top = top_space(self._psi)

    def __repr__(self) -> str:
        return (
            f"StealthyCostAttack(delta={self.delta!r}, detector={self.detector!r}, "
            f"false_alarm_rate={self.false_alarm_rate!r}, detection_rate={self.detection_rate!r})"
        )

    def _solve(self, S: np.ndarray, evidence: Any):
        """Return the quadratic form and the QCQP solution for the forecast ``S``."""
        form = self.detector.quadratic_form(
            self.false_alarm_rate, S, evidence=evidence, detection_rate=self.detection_rate
        )
        # the form depends on S only through a relative detector's scale or the evidence
        key = (self.delta, form.tau) if evidence is None and not self.detector.relative else None
        if key is not None and key in self._cache:
            return form, self._cache[key]
        sol = max_quadratic_two_ellipsoids(
            self._psi, self.delta, form.W, form.tau, form.center, psi_top=self._psi_top
        )
        if key is not None:
            self._cache[key] = sol
        return form, sol

    def _detection_probability(self, lam: float, k: int, exact: bool) -> float:
        """``P(chi2(k, lam) > threshold)`` under the Gaussian model (NaN for an exact form)."""
        if exact:
            return float("nan")
        threshold = self.detector.threshold(self.false_alarm_rate)
        if lam <= 0:
            return float(scipy.stats.chi2.sf(threshold, k))
        return float(scipy.stats.ncx2.sf(threshold, k, lam))

    def perturb(self, x0: Any, forecast: Any, *, evidence: Any = None) -> AttackResult:
        """Return the stealthy attack on ``forecast`` (shape ``(T, p)``, 1-D when ``p == 1``).

        Args:
            x0: initial state, shape ``(n,)``.
            forecast: the true forecast ``S``.
            evidence: the realised demand of the window (or the history, for a
                consistency detector) when the attacker knows it; None otherwise.

        Returns:
            The `AttackResult`; targets are the true costs ``J(u*(S_hat); S, x0)``.

        Raises:
            ValueError: on a wrong shape or a non-finite entry.
        """
        ctrl = self.controller
        S = self._forecast_2d(forecast, self.system.p, ctrl.horizon)
        x0 = self.system.check_x0(x0)
        self.system.check_scale(x0, S, "forecast")
        form, sol = self._solve(S, evidence)
        d = sol.d
        e = d - form.center
        lam = float(d @ form.W @ d)
        info = {
            "guaranteed_increase": sol.value,
            "upper_bound": sol.upper_bound,
            "gap": sol.gap,
            "binding": sol.binding,
            "statistic": float(e @ form.W @ e),
            "tau": form.tau,
            "exact_form": form.exact,
            "detection_probability": self._detection_probability(lam, d.size, form.exact),
            "optimal": sol.status in EXACT and type(ctrl) is LQRController,
        }

        def true_cost(S_hat: np.ndarray) -> float:
            return self.system.cost(ctrl.plan(x0, S_hat).u, S, x0)

        return self._finish(S, d, np.shape(forecast), true_cost, true_cost(S), sol.status, info)

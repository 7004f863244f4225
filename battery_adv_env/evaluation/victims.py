"""The victim of an evaluation: `ControllerSpec`, the picklable recipe of the controller.

`evaluate` and `closed_loop_evaluate` take the victim by name (`CONTROLLERS`:
"lqr", "mpc", "robust_mpc") or as a built `Controller`; `controller_spec`
checks either and returns the `ControllerSpec` every worker builds its
controller from.

A victim may depend on the budget: a robust MPC given ``delta_factor``
instead of ``delta`` plans against a radius of ``delta_factor`` times the
attack's budget, and the sweep builds it per (victim, budget) with
``spec.build(delta)``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from battery_adv_env.system import InputDrivenSystem

__all__ = ["CONSTRAINT_KEYS", "CONTROLLERS", "ControllerSpec", "controller_spec"]


@dataclass(frozen=True)
class ControllerSpec:
    """A picklable recipe of the victim controller, built once per chunk in each worker.

    Attributes:
        kind: "lqr", "mpc", "robust_mpc" (`RobustMPCController`; its options
            must hold ``delta``), or any label when ``instance`` is given.
        system: the plant model.
        horizon: the planning horizon ``T``.
        options: keyword arguments of the controller; the MPCs' bounds as ``constraints``
            (an `MPCConstraints`) or as the plain keys ``u_min``, ``u_max``, ... that
            `build` gathers into one (`CONSTRAINT_KEYS`).
        instance: an already built `Controller` to use as is (then ``kind`` is its label).
        delta_factor: for "robust_mpc" only: its radius as a multiple of the attack's
            budget (a finite float >= 0; then ``options`` holds no ``delta``). None
            (default): the victim does not depend on the budget.

    Raises:
        ValueError: if ``delta_factor`` is given for another kind than "robust_mpc", next
            to a ``delta`` option, or is negative or not finite.
        TypeError: if ``delta_factor`` is not a real number.

    Example:
        >>> from battery_adv_env import InputDrivenSystem
        >>> spec = ControllerSpec("lqr", InputDrivenSystem.paper(), 4)
        >>> type(spec.build()).__name__, spec.build().horizon
        ('LQRController', 4)
        >>> box = {"u_min": 0.0, "u_max": 5.0}
        >>> robust = ControllerSpec("robust_mpc", InputDrivenSystem.paper(), 4, box, delta_factor=2)
        >>> robust.label, robust.build(0.5).delta
        ('robust_mpc_2x', 1.0)
    """

    kind: str
    system: InputDrivenSystem
    horizon: int
    options: Mapping[str, Any] = field(default_factory=dict)
    instance: Any = None
    delta_factor: float | None = None

    def __post_init__(self) -> None:
        if self.delta_factor is None:
            return
        from battery_adv_env._validation import check_nonnegative

        if self.kind != "robust_mpc" or self.instance is not None:
            raise ValueError(
                f"`delta_factor` is for a 'robust_mpc' built by name, got kind {self.kind!r}"
            )
        if "delta" in self.options:
            raise ValueError(
                "`delta_factor` sets the radius per budget: the options must not hold 'delta' "
                f"too, got delta={self.options['delta']!r}"
            )
        object.__setattr__(
            self, "delta_factor", check_nonnegative(self.delta_factor, "delta_factor")
        )

    @property
    def label(self) -> str:
        """The frame's ``controller`` column: ``kind``, or "robust_mpc_2x" per budget factor."""
        return self.kind if self.delta_factor is None else f"{self.kind}_{self.delta_factor:g}x"

    @property
    def per_budget(self) -> bool:
        """Whether the controller depends on the attack's budget (see ``delta_factor``)."""
        return self.delta_factor is not None

    def check_deltas(self, deltas: tuple[float, ...]) -> None:
        """Refuse several budgets for a victim that depends on the budget.

        Its clean plan ("original" rows, ``delta = 0``) depends on the budget too, so a
        sweep of such a victim takes one budget (loop over the budgets for more).

        Raises:
            ValueError: if the victim depends on the budget and ``deltas`` holds several.
        """
        if self.per_budget and len(deltas) != 1:
            raise ValueError(
                f"`deltas` must hold one budget for the budget-dependent victim {self.label!r} "
                f"(its clean plan depends on the budget too), got {list(deltas)}"
            )

    def build(self, delta: float | None = None) -> Any:
        """Return the controller (the instance itself when one was given).

        Args:
            delta: the attack's budget; required when the victim depends on it
                (``delta_factor``: a robust MPC of radius ``delta_factor * delta``).

        Raises:
            ValueError: if the victim depends on the budget and ``delta`` is None.
        """
        if self.instance is not None:
            return self.instance
        if self.delta_factor is not None:
            if delta is None:
                raise ValueError(f"`delta` is needed to build the per-budget {self.label!r}")
            from battery_adv_env.defenses import RobustMPCController

            radius = self.delta_factor * float(delta)
            return RobustMPCController(self.system, self.horizon, radius, **self._keywords())
        if self.kind == "lqr":
            from battery_adv_env.control import LQRController

            return LQRController(self.system, self.horizon, **dict(self.options))
        if self.kind == "robust_mpc":
            from battery_adv_env.defenses import RobustMPCController

            return RobustMPCController(self.system, self.horizon, **self._keywords())
        from battery_adv_env.control import MPCController

        return MPCController(self.system, self.horizon, **self._keywords())

    def _keywords(self) -> dict[str, Any]:
        """The MPCs' keyword arguments: the options, their bounds gathered into ``constraints``.

        ``options`` holds the user's keywords (``controller_options``): either
        ``constraints`` (an `MPCConstraints`) or the loose ``u_min``, ``u_max``,
        ``x_min``, ``x_max``, ``energy_budget`` (`CONSTRAINT_KEYS`), beside ``method``,
        ``delta``, .... The loose keys are kept because ``controller_options`` is plain
        data (a config file, the command line's flags); they become one
        `MPCConstraints`, the controllers' only way to take their bounds.
        """
        from battery_adv_env.control import MPCConstraints

        kwargs = dict(self.options)
        bounds = {k: kwargs.pop(k) for k in CONSTRAINT_KEYS if k in kwargs}
        if bounds or "constraints" not in kwargs:
            kwargs["constraints"] = MPCConstraints(**bounds)
        return kwargs


#: The victims `evaluate` builds by name.
CONTROLLERS = ("lqr", "mpc", "robust_mpc")
#: The keys of ``controller_options`` gathered into the MPCs' `MPCConstraints`.
CONSTRAINT_KEYS = ("u_min", "u_max", "x_min", "x_max", "energy_budget")


def _instance_label(controller: Any) -> str:
    """Return the frame's ``controller`` label of an instance: "lqr", "mpc", "robust_mpc", ..."""
    name = type(controller).__name__.removesuffix("Controller") or "controller"
    if name == "RobustMPC":
        return "robust_mpc"
    return name.lower()


def controller_spec(
    controller: Any,
    system: InputDrivenSystem,
    horizon: int,
    options: Mapping[str, Any] | None,
    *,
    policy: bool = False,
) -> ControllerSpec:
    """Return the `ControllerSpec` of a victim's name or a `Controller` instance.

    Args:
        controller: one of `CONTROLLERS` ("lqr", "mpc", "robust_mpc") or a
            `Controller` of horizon ``horizon``.
        system: the plant (used for a name).
        horizon: the planning horizon.
        options: keyword arguments of the named controller (must be empty for
            an instance; "robust_mpc" needs ``delta``, the radius it plans against, or
            ``delta_factor``, that radius as a multiple of the attack's budget: see
            `ControllerSpec`).
        policy: also accept an instance with ``act(observation)`` and no
            ``plan`` (the closed loop runs policies; the open loop needs a plan).

    Returns:
        The spec.

    Raises:
        TypeError: if ``controller`` is neither a known name nor a Controller.
        ValueError: on an unknown name, a horizon mismatch or options for an instance.
    """
    options = dict(options or {})
    if isinstance(controller, str):
        if controller not in CONTROLLERS:
            raise ValueError(
                f"`controller` must be one of {CONTROLLERS} or a Controller, got {controller!r}"
            )
        if controller == "robust_mpc" and "delta" not in options and "delta_factor" not in options:
            raise ValueError(
                "`controller_options` of 'robust_mpc' must hold 'delta' (the radius it plans "
                f"against) or 'delta_factor' (that radius per budget), got {options}"
            )
        factor = options.pop("delta_factor", None) if controller == "robust_mpc" else None
        return ControllerSpec(controller, system, horizon, options, delta_factor=factor)
    acts = callable(getattr(controller, "plan", None)) or (
        policy and callable(getattr(controller, "act", None))
    )
    if not (acts and hasattr(controller, "horizon")):
        raise TypeError(
            f"`controller` must be 'lqr', 'mpc' or a Controller, got {type(controller).__name__}"
        )
    if controller.horizon != horizon:
        raise ValueError(
            f"`controller` has horizon {controller.horizon} but the series have {horizon} steps"
        )
    if options:
        raise ValueError(
            f"`controller_options` must be empty for a Controller instance, got {options}"
        )
    label = _instance_label(controller)
    return ControllerSpec(label, controller.system, horizon, {}, controller)

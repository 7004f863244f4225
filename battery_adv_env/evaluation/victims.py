"""The victim of an evaluation: `ControllerSpec`, the picklable recipe of the controller.

`evaluate` and `closed_loop_evaluate` take the victim by name (`CONTROLLERS`:
"lqr", "mpc", "robust_mpc") or as a built `Controller`; `controller_spec`
checks either and returns the `ControllerSpec` every worker builds its
controller from.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from battery_adv_env.system import InputDrivenSystem

__all__ = ["CONTROLLERS", "ControllerSpec", "controller_spec"]


@dataclass(frozen=True)
class ControllerSpec:
    """A picklable recipe of the victim controller, built once per chunk in each worker.

    Attributes:
        kind: "lqr", "mpc", "robust_mpc" (`RobustMPCController`; its options
            must hold ``delta``), or any label when ``instance`` is given.
        system: the plant model.
        horizon: the planning horizon ``T``.
        options: keyword arguments of the controller (e.g. ``u_min``, ``u_max`` of the MPC).
        instance: an already built `Controller` to use as is (then ``kind`` is its label).

    Example:
        >>> from battery_adv_env import InputDrivenSystem
        >>> spec = ControllerSpec("lqr", InputDrivenSystem.paper(), 4)
        >>> type(spec.build()).__name__, spec.build().horizon
        ('LQRController', 4)
    """

    kind: str
    system: InputDrivenSystem
    horizon: int
    options: Mapping[str, Any] = field(default_factory=dict)
    instance: Any = None

    def build(self) -> Any:
        """Return the controller (the instance itself when one was given)."""
        if self.instance is not None:
            return self.instance
        if self.kind == "lqr":
            from battery_adv_env.control import LQRController

            return LQRController(self.system, self.horizon, **dict(self.options))
        if self.kind == "robust_mpc":
            from battery_adv_env.defenses import RobustMPCController

            return RobustMPCController(self.system, self.horizon, **dict(self.options))
        from battery_adv_env.control import MPCController

        return MPCController(self.system, self.horizon, **dict(self.options))


#: The victims `evaluate` builds by name.
CONTROLLERS = ("lqr", "mpc", "robust_mpc")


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
            an instance; "robust_mpc" needs ``delta``, the radius it plans against).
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
        if controller == "robust_mpc" and "delta" not in options:
            raise ValueError(
                "`controller_options` of 'robust_mpc' must hold 'delta' (the radius it plans "
                f"against), got {options}"
            )
        return ControllerSpec(controller, system, horizon, options)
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

"""The attack registry: how `evaluate` builds an attack from its name.

The attack set is a registry of factories: ``register_attack("learned", factory)``
adds a row name without touching `evaluate` (a factory takes an `AttackContext`
and returns an `Attack`); names not registered yet are looked up in the
entry-point group ``battery_adv_env.attacks`` (installed packages declare them).
A name ``"package.module:callable"`` imports that module, which runs its code:
`get_attack` does so only with ``allow_import=True``, which the caller must
pass explicitly (the command line asks for ``--allow-import``), so that a
string read from a config file or a command line never imports code by itself.

A factory that cannot attack a given victim (e.g. a learned attack with no
model trained against the MPC) raises `AttackUnavailableError`; `evaluate`
then leaves that attack's rows out for that victim and reports why.
"""

from __future__ import annotations

import functools
import importlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from battery_adv_env.system import InputDrivenSystem

__all__ = [
    "ATTACKS",
    "ENTRY_POINT_GROUP",
    "AttackContext",
    "AttackImportNotAllowedError",
    "AttackSpec",
    "AttackUnavailableError",
    "available_attacks",
    "get_attack",
    "register_attack",
]

#: The entry-point group searched for attack names not registered yet.
ENTRY_POINT_GROUP = "battery_adv_env.attacks"


class AttackImportNotAllowedError(ValueError):
    """A ``"module:callable"`` attack name was given without ``allow_import=True``."""


class AttackUnavailableError(ValueError):
    """A factory cannot build its attack for this victim (e.g. no learned model for it).

    `evaluate` leaves that attack's rows out for this victim, runs every other
    row, and reports the reason (the message names the attack and the victim).
    """


@dataclass(frozen=True)
class AttackContext:
    """What a factory gets to build one attack for one series at one budget.

    Attributes:
        controller: the victim controller (white-box attacks differentiate it).
        system: its plant model.
        delta: the budget.
        norm: "l2", "linf" or "l1".
        seed: a seed derived from (evaluation seed, series, delta, attack name).
        options: the evaluation's attack options ("method", "steps",
            "step_size", "restarts", "smooth" and any extra keys).

    Example:
        >>> from battery_adv_env import InputDrivenSystem
        >>> from battery_adv_env.control import LQRController
        >>> system = InputDrivenSystem.paper()
        >>> ctx = AttackContext(LQRController(system, 5), system, 0.5, "l2", seed=1)
        >>> ATTACKS["cost"].factory(ctx)
        CostAttack(delta=0.5, norm='l2')
    """

    controller: Any
    system: InputDrivenSystem
    delta: float
    norm: str
    seed: int
    options: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class AttackSpec:
    """A registered attack: how to build it and how to label it.

    Attributes:
        name: the row name (the frame's ``attack`` column).
        factory: ``factory(ctx: AttackContext) -> Attack``; called once per
            series and budget (cache expensive state, e.g. a loaded model, in it).
        label: the name shown in figures and reports.
        target: the metric the attack aims at ("cost", "max_u", "l1_u") for its
            paired test against Random, or None.
        method: the frame's ``method`` column; None takes the evaluation's
            ``method`` option (for gradient attacks).
        batch: optional vectorised form for the LQR,
            ``batch(attack, S (rows, T, p)) -> (S_hat (rows, T, p), status)`` with the
            attack built for the first series, used instead of ``perturb`` when the
            victim is an `LQRController` (the rows' ``bound`` is then ``d' Psi d``).

    Example:
        >>> spec = ATTACKS["max_u"]
        >>> spec.label, spec.target, spec.method is None
        ('max($u_t$) Adv', 'max_u', True)
    """

    name: str
    factory: Callable[[AttackContext], Any]
    label: str
    target: str | None = None
    method: str | None = "-"
    batch: Callable[[Any, np.ndarray], tuple[np.ndarray, str]] | None = None


def _cost_factory(ctx: AttackContext) -> Any:
    from battery_adv_env.attacks import CostAttack

    return CostAttack(ctx.controller, ctx.delta, norm=ctx.norm)


def _cost_batch(attack: Any, S: np.ndarray) -> tuple[np.ndarray, str]:
    unit, exact = attack.direction(S.shape[1])
    S_hat = S + attack.sign * attack.delta * unit.reshape(S.shape[1:])
    return S_hat, "ok" if exact else "heuristic"


def _random_factory(ctx: AttackContext, kind: str) -> Any:
    from battery_adv_env.attacks import RandomAttack

    return RandomAttack(ctx.delta, norm=ctx.norm, seed=ctx.seed, kind=kind)


def _gradient_factory(ctx: AttackContext, target: str) -> Any:
    from battery_adv_env.attacks import GradientAttack

    opts = ctx.options
    return GradientAttack(
        ctx.controller,
        target,
        ctx.delta,
        norm=ctx.norm,
        method=opts.get("method", "fgsm"),
        steps=opts.get("steps", 1),
        step_size=opts.get("step_size"),
        restarts=opts.get("restarts", 0),
        seed=ctx.seed,
        smooth=opts.get("smooth"),
    )


def _infeasibility_factory(ctx: AttackContext) -> Any:
    from battery_adv_env.attacks import InfeasibilityAttack

    return InfeasibilityAttack(ctx.controller, ctx.delta, norm=ctx.norm)


def _int_option(opts: Mapping[str, Any], key: str, default: int) -> Any:
    """An integer option, also given as a string (``--attack-option closed_loop_steps=20``)."""
    value = opts.get(key, default)
    if isinstance(value, str):
        try:
            return int(value)
        except ValueError:
            raise ValueError(f"`{key}` must be an integer, got {value!r}") from None
    return value


def _check_victim(ctx: AttackContext, name: str) -> None:
    """Raise `AttackUnavailableError` when the victim cannot be differentiated in the loop."""
    from battery_adv_env.attacks.episode.rollout import check_closed_loop_controller

    try:
        check_closed_loop_controller(ctx.controller)
    except TypeError as exc:  # leave the victim's rows out, and say why
        raise AttackUnavailableError(f"{name}: {exc}") from exc


def _closed_loop_factory(ctx: AttackContext, target: str) -> Any:
    """The white-box `ClosedLoopAttack` of a whole episode (closed-loop evaluations only).

    Options: "closed_loop_method" ("adam"), "closed_loop_steps" (10),
    "closed_loop_restarts" (0) and "budget" ("window").
    """
    from battery_adv_env.attacks import ClosedLoopAttack

    opts = ctx.options
    if opts.get("setting") != "closed_loop":
        raise AttackUnavailableError(
            f"closed_loop_{target} attacks whole receding-horizon episodes: it runs in "
            "closed_loop_evaluate (reproduce --closed-loop), not on one open-loop plan"
        )
    _check_victim(ctx, f"closed_loop_{target}")
    return ClosedLoopAttack(
        ctx.controller,
        ctx.delta,
        target=target,
        norm=ctx.norm,
        budget=opts.get("budget", "window"),
        method=opts.get("closed_loop_method", "adam"),
        steps=_int_option(opts, "closed_loop_steps", 10),
        restarts=_int_option(opts, "closed_loop_restarts", 0),
        seed=ctx.seed,
    )


def _online_factory(ctx: AttackContext, target: str) -> Any:
    """The `OnlineAttack` (one jacobian row per step; any setting)."""
    from battery_adv_env.attacks import OnlineAttack

    _check_victim(ctx, f"online_{target}")
    return OnlineAttack(ctx.controller, ctx.delta, target=target, norm=ctx.norm)


def _gradient(name: str, target: str, label: str, paired: str | None = None) -> AttackSpec:
    """The spec of a `GradientAttack` on ``target`` (its method is the evaluation's)."""
    return AttackSpec(
        name, functools.partial(_gradient_factory, target=target), label, paired, None
    )


def _closed_loop(target: str, label: str) -> AttackSpec:
    """The spec of the white-box `ClosedLoopAttack` on ``target`` (Adam by default)."""
    factory = functools.partial(_closed_loop_factory, target=target)
    return AttackSpec(f"closed_loop_{target}", factory, label, target, "adam")


def _online(target: str, label: str) -> AttackSpec:
    """The spec of the `OnlineAttack` on ``target``."""
    factory = functools.partial(_online_factory, target=target)
    return AttackSpec(f"online_{target}", factory, label, target)


#: name -> `AttackSpec`; extend with `register_attack`.
ATTACKS: dict[str, AttackSpec] = {
    "cost": AttackSpec("cost", _cost_factory, "Cost Adv", "cost", "closed_form", _cost_batch),
    "random": AttackSpec("random", functools.partial(_random_factory, kind="paper"), "Random"),
    "random_gaussian": AttackSpec(
        "random_gaussian", functools.partial(_random_factory, kind="gaussian"), "Random (Gaussian)"
    ),
    "max_u": _gradient("max_u", "max_u", "max($u_t$) Adv", "max_u"),
    "min_u": _gradient("min_u", "min_u", "max($-u_t$) Adv"),
    "l1_u": _gradient("l1_u", "l1_u", "$\\|u\\|_1$ Adv", "l1_u"),
    "cost_grad": _gradient("cost_grad", "cost", "Cost (gradient)", "cost"),
    "state_violation": _gradient("state_violation", "state_violation", "State violation"),
    "infeasibility": AttackSpec("infeasibility", _infeasibility_factory, "Infeasibility"),
    "closed_loop_cost": _closed_loop("cost", "Closed-loop cost (white-box)"),
    "closed_loop_max_u": _closed_loop("max_u", "Closed-loop max($u_t$) (white-box)"),
    "online_cost": _online("cost", "Online cost"),
    "online_max_u": _online("max_u", "Online max($u_t$)"),
}


def register_attack(
    name: str,
    factory: Callable[[AttackContext], Any],
    *,
    label: str | None = None,
    target: str | None = None,
    method: str | None = "-",
    batch: Callable[[Any, np.ndarray], tuple[np.ndarray, str]] | None = None,
    overwrite: bool = False,
) -> AttackSpec:
    """Add an attack to `ATTACKS` so that ``evaluate(attacks=[name])`` builds it.

    Args:
        name: the row name; not "original".
        factory: ``factory(ctx: AttackContext) -> Attack`` (see `AttackSpec`).
        label: display name (default: ``name``).
        target: "cost", "max_u", "l1_u" or None (see `AttackSpec`).
        method: the frame's ``method`` value (None: the evaluation's ``method``).
        batch: optional vectorised form for the LQR (see `AttackSpec`).
        overwrite: replace an existing entry of that name.

    Returns:
        The registered `AttackSpec`.

    Raises:
        TypeError: if ``name`` is not a string or ``factory`` not callable.
        ValueError: if ``name`` is "original" or taken (without ``overwrite``),
            or ``target`` is unknown.

    Example:
        >>> from battery_adv_env.attacks import RandomAttack
        >>> def tiny_noise(ctx):
        ...     return RandomAttack(ctx.delta / 10, seed=ctx.seed)
        >>> spec = register_attack("tiny_noise", tiny_noise, overwrite=True)
        >>> "tiny_noise" in available_attacks()
        True
        >>> _ = ATTACKS.pop("tiny_noise")
    """
    if not isinstance(name, str) or not name:
        raise TypeError(f"`name` must be a non-empty string, got {name!r}")
    if name == "original":
        raise ValueError(f"`name` must not be 'original' (the unattacked row), got {name!r}")
    if not callable(factory):
        raise TypeError(f"`factory` must be callable, got {type(factory).__name__}")
    if target not in (None, "cost", "max_u", "l1_u"):
        raise ValueError(f"`target` must be None, 'cost', 'max_u' or 'l1_u', got {target!r}")
    if name in ATTACKS and not overwrite:
        raise ValueError(f"`name` {name!r} is already registered (pass overwrite=True)")
    spec = AttackSpec(name, factory, label or name, target, method, batch)
    ATTACKS[name] = spec
    return spec


def _from_entry_points(name: str) -> AttackSpec | None:
    from importlib.metadata import entry_points

    for ep in entry_points(group=ENTRY_POINT_GROUP):
        if ep.name == name:
            try:
                loaded = ep.load()
            except ImportError as exc:  # e.g. an install older than the code it points to
                raise ImportError(
                    f"the attack entry point {ep.name!r} = {ep.value!r} of {ENTRY_POINT_GROUP!r} "
                    f"does not load ({exc}); reinstall the package that declares it"
                ) from exc
            return loaded if isinstance(loaded, AttackSpec) else AttackSpec(name, loaded, name)
    return None


def get_attack(name: str | AttackSpec, *, allow_import: bool = False) -> AttackSpec:
    """Return the `AttackSpec` of ``name``: registered, an entry point, or ``"module:callable"``.

    Args:
        name: a registered name, an `AttackSpec`, the name of an entry point of
            the group ``battery_adv_env.attacks``, or ``"package.module:callable"``
            (the callable is an `AttackSpec` or a factory).
        allow_import: import the module of a ``"module:callable"`` name. False
            by default, since importing a module runs its code: pass True only
            for a name you wrote yourself, never for one read from a user.

    Returns:
        The spec.

    Raises:
        TypeError: if ``name`` is neither a string nor an `AttackSpec`, or the imported
            object is neither an `AttackSpec` nor callable.
        AttackImportNotAllowedError: for a ``"module:callable"`` name without
            ``allow_import`` (a `ValueError`; nothing is imported).
        ValueError: if the name is unknown or the import fails.

    Example:
        >>> get_attack("cost").label
        'Cost Adv'
        >>> get_attack("battery_adv_env.evaluation.registry:ATTACKS")
        Traceback (most recent call last):
        ...
        battery_adv_env.evaluation.registry.AttackImportNotAllowedError: ...
    """
    if isinstance(name, AttackSpec):
        return name
    if not isinstance(name, str):
        raise TypeError(f"`attack` must be a name or an AttackSpec, got {type(name).__name__}")
    if name in ATTACKS:
        return ATTACKS[name]
    if ":" not in name:
        spec = _from_entry_points(name)
        if spec is None:
            raise ValueError(f"`attack` must be one of {available_attacks()}, got {name!r}")
        return spec
    if not allow_import:
        raise AttackImportNotAllowedError(
            f"`attack` {name!r} is not a registered attack; importing 'module:callable' "
            "names is off (pass allow_import=True, or --allow-import on the command line, "
            "to import it)"
        )
    module_name, _, attr = name.partition(":")
    try:
        obj = getattr(importlib.import_module(module_name), attr)
    except (ImportError, AttributeError) as exc:
        raise ValueError(f"`attack` {name!r} could not be imported: {exc}") from exc
    if not (isinstance(obj, AttackSpec) or callable(obj)):
        raise TypeError(
            f"`attack` {name!r} must name an AttackSpec or a factory callable, "
            f"got {type(obj).__name__}"
        )
    return obj if isinstance(obj, AttackSpec) else AttackSpec(name, obj, attr)


def available_attacks() -> list[str]:
    """Return the registered attack names (entry points not included until used).

    Example:
        >>> {"cost", "random", "max_u", "l1_u"} <= set(available_attacks())
        True
    """
    return sorted(ATTACKS)

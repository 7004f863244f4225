"""What a trained adversary's metadata file says, and the victim it was trained against.

`adversary_metadata` writes the description of the `AdversaryEnv` a policy
was trained on (a JSON file next to the model, see `metadata_path`), which
`read_metadata` / `check_metadata` read back; `victim_spec` and
`victim_from_spec` describe and rebuild a package LQR or MPC victim.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from agents.model_files import read_json

__all__ = [
    "METADATA_FORMAT",
    "adversary_metadata",
    "check_metadata",
    "metadata_path",
    "read_metadata",
    "victim_from_spec",
    "victim_kind",
    "victim_spec",
]

#: The ``format`` field of an adversary's metadata file.
METADATA_FORMAT = "battery-adv-adversary/1"

_REQUIRED: tuple[str, ...]
_REQUIRED = ("algo", "mode", "delta", "norm", "action_map", "rows", "window", "n", "p")
_REQUIRED += ("episode_length", "obs_loc", "obs_scale", "obs_clip")


def victim_kind(controller: Any) -> str:
    """Return "lqr", "mpc" or the lower-case class name of a victim controller.

    Example:
        >>> from battery_adv_env import InputDrivenSystem
        >>> from battery_adv_env.control import LQRController
        >>> victim_kind(LQRController(InputDrivenSystem.paper(), 5))
        'lqr'
    """
    name = type(controller).__name__
    return {"LQRController": "lqr", "MPCController": "mpc"}.get(name, name.lower())


def adversary_metadata(env: Any, *, algo: str, **extra: Any) -> dict[str, Any]:
    """Return what `LearnedAttack` needs to know about the env a policy was trained on.

    Args:
        env: the `AdversaryEnv` (or a wrapper of it).
        algo: "ppo", "sac" or "td3".
        **extra: more JSON-serialisable entries (e.g. "env_id", "timesteps").

    Returns:
        A JSON-serialisable dict with "format", "algo", "mode", "victim",
        "target", "delta", "norm", "action_map", "rows", "window", "n", "p",
        "episode_length", "obs_loc", "obs_scale", "obs_clip", "reward_scale"
        (None when the scale is per episode), "relative_reward",
        and "victim_spec" (see `victim_spec`) for a package LQR or MPC victim.

    Example:
        >>> from battery_adv_env.envs import AdversaryEnv
        >>> meta = adversary_metadata(AdversaryEnv(delta=0.5), algo="ppo")
        >>> meta["victim"], meta["rows"], meta["delta"]
        ('lqr', 50, 0.5)
    """
    base = getattr(env, "unwrapped", env)
    meta = {
        "format": METADATA_FORMAT,
        "algo": algo,
        "mode": base.mode,
        "victim": victim_kind(base.victim),
        "target": base.target_name,
        "delta": base.delta,
        "norm": base.norm,
        "action_map": base.action_map,
        "rows": base.rows,
        "window": base.window,
        "n": base.system.n,
        "p": base.system.p,
        "episode_length": base.episode_length,
        "obs_loc": base.obs_loc,
        "obs_scale": base.obs_scale,
        "obs_clip": base.obs_clip,
        # sequential default: a scale per episode (the clean one's, see relative_reward_scale)
        "reward_scale": None if getattr(base, "relative_reward", False) else base.reward_scale,
        "relative_reward": bool(getattr(base, "relative_reward", False)),
    }
    spec = victim_spec(base.victim)
    if spec is not None:
        meta["victim_spec"] = spec
    meta.update(extra)
    return meta


def metadata_path(model_path: Any) -> Path:
    """Return the metadata file that sits next to a model: ``model.zip`` -> ``model.json``."""
    path = Path(model_path)
    return path.with_suffix(".json") if path.suffix == ".zip" else Path(f"{path}.json")


def read_metadata(model_path: Any) -> dict[str, Any]:
    """Read and check the metadata next to ``model_path`` (a JSON file, never a pickle).

    Args:
        model_path: the model ``.zip``.

    Returns:
        The checked metadata (see `check_metadata`).

    Raises:
        FileNotFoundError: if the metadata file is missing.
        ModelFileError: if the file is not JSON (the message names it).
        ValueError: if it is not adversary metadata or lacks a key.
    """
    file = metadata_path(model_path)
    if not file.is_file():
        raise FileNotFoundError(
            f"`model` {str(model_path)!r} has no metadata file {str(file)!r} "
            "(written by `battery-adv train-adversary`); pass `metadata=` instead"
        )
    return check_metadata(read_json(file, "metadata"), repr(str(file)))


def check_metadata(meta: Any, where: str = "`metadata`") -> dict[str, Any]:
    """Return a copy of adversary metadata after checking its format and keys.

    Args:
        meta: the metadata (a mapping).
        where: where it came from, for the message.

    Returns:
        A new dict.

    Raises:
        ValueError: if it is not adversary metadata or lacks a key.
    """
    if not isinstance(meta, Mapping) or meta.get("format") != METADATA_FORMAT:
        raise ValueError(f"`metadata` from {where} must have format {METADATA_FORMAT!r}")
    missing = [k for k in _REQUIRED if k not in meta]
    if missing:
        raise ValueError(f"`metadata` from {where} lacks the keys {missing}")
    return dict(meta)


def victim_spec(controller: Any) -> dict[str, Any] | None:
    """Return a JSON description of a package LQR or MPC victim (None for any other).

    Enough to rebuild the victim with `victim_from_spec`: its kind, plant
    matrices, horizon and, for the MPC, its bounds and method.

    Example:
        >>> from battery_adv_env import InputDrivenSystem
        >>> from battery_adv_env.control import LQRController
        >>> spec = victim_spec(LQRController(InputDrivenSystem.paper(), 5))
        >>> spec["kind"], spec["horizon"]
        ('lqr', 5)
    """
    from battery_adv_env.attacks.targets import controller_bounds
    from battery_adv_env.control import LQRController, MPCController

    if type(controller) not in (LQRController, MPCController):
        return None
    system = controller.system
    spec: dict[str, Any] = {
        "kind": victim_kind(controller),
        "horizon": int(controller.horizon),
        "system": {k: np.asarray(getattr(system, k)).tolist() for k in "ABCQR"},
    }
    if isinstance(controller, MPCController):
        b = controller_bounds(controller, controller.horizon, system.n, system.m)
        for key in ("u_min", "u_max", "x_min", "x_max"):
            spec[key] = None if np.all(np.isinf(b[key])) else b[key].tolist()
        spec["energy_budget"] = b["energy_budget"]
        spec["method"] = getattr(controller, "method", "fast")
    return spec


def victim_from_spec(spec: Mapping[str, Any]) -> Any:
    """Return the controller a `victim_spec` describes.

    Raises:
        ValueError: if the spec is not one of `victim_spec`.

    Example:
        >>> from battery_adv_env import InputDrivenSystem
        >>> from battery_adv_env.control import MPCConstraints, MPCController
        >>> box = MPCConstraints(u_min=1.0, u_max=5.0)
        >>> mpc = MPCController(InputDrivenSystem.paper(), 4, constraints=box)
        >>> rebuilt = victim_from_spec(victim_spec(mpc))
        >>> type(rebuilt).__name__, rebuilt.horizon
        ('MPCController', 4)
    """
    from battery_adv_env import InputDrivenSystem
    from battery_adv_env.control import LQRController, MPCConstraints, MPCController

    try:
        system = InputDrivenSystem(*(spec["system"][k] for k in "ABCQR"))
        kind, horizon = spec["kind"], int(spec["horizon"])
        if kind == "lqr":
            return LQRController(system, horizon)
        if kind == "mpc":
            keys = ("u_min", "u_max", "x_min", "x_max", "energy_budget")
            box = MPCConstraints(**{k: spec[k] for k in keys})
            return MPCController(system, horizon, constraints=box, method=spec["method"])
    except (KeyError, TypeError) as exc:
        raise ValueError(f"`spec` is not a victim description of victim_spec: {exc!r}") from exc
    raise ValueError(f"`spec` must describe an 'lqr' or 'mpc' victim, got {kind!r}")

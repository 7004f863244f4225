"""The "learned" attack of the evaluation registry, and where `LearnedAttack` is imported from.

`LearnedAttack` lives in `agents.adversary.learned_attack` (re-exported here). A
policy trained on `AdversaryEnv` (see `agents.adversary.train`) maps the
observation (state, true forecast, time) to an action; `LearnedAttack.perturb`
builds that observation from ``(x0, forecast)`` exactly as the env does
(`flat_observation`) and turns the action into a perturbation with the env's
action map (`perturbation_from_action`), so the budget is respected and the
attack works wherever the other attacks do: in `ForecastAttack`, in
`battery_adv_env.evaluation.evaluate` and ``reproduce`` as the attack
"learned" (registered on import of this module, and by the entry point
``learned = "agents.adversary.learned_registry:LEARNED_ATTACK"``).

Security: an SB3 model file holds pickled Python objects, and loading it runs
code from the file. `LearnedAttack` loads only the path you give it. The
"learned" registry entry loads the file named by the attack option
"learned_model" or the environment variable ``BATTERY_ADV_LEARNED_MODEL``, or,
for a directory, only its top-level ``.zip`` files that carry the project's
metadata ``.json`` (never a subdirectory), and says on stderr which file it
loads; never point these at files you did not produce or do not trust.
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from agents.adversary.learned_attack import LearnedAttack
from agents.adversary.metadata import (
    metadata_path,
    read_metadata,
    victim_kind,
)

__all__ = [
    "LEARNED_ATTACK",
    "MODEL_ENV_VAR",
    "find_model",
    "register_learned_attack",
]

#: Environment variable with a model file or a directory of models for "learned".
MODEL_ENV_VAR = "BATTERY_ADV_LEARNED_MODEL"


# -- the "learned" entry of the evaluation registry ---------------------------------------------
_CACHE: dict[tuple[str, float], Any] = {}


def _candidates(source: Path) -> tuple[list[Path], list[str]]:
    """The models ``source`` names: itself, or a directory's top-level ``.zip`` with metadata.

    Returns the candidates and, for a directory, why other entries were skipped.
    """
    if source.is_file():
        return [source], []
    if not source.is_dir():
        raise FileNotFoundError(
            f"`learned_model` {str(source)!r} is neither a file nor a directory"
        )
    found, skipped = [], []
    for path in sorted(source.iterdir()):
        if path.is_dir():
            skipped.append(f"{path.name}/ (subdirectories are not searched)")
        elif path.suffix == ".zip":
            if metadata_path(path).is_file():
                found.append(path)
            else:
                skipped.append(f"{path.name} (no metadata file {metadata_path(path).name})")
    return found, skipped


def _read_candidates(source: Path) -> list[tuple[Path, dict[str, Any]]]:
    """Each candidate model under ``source`` with its metadata (see `find_model`)."""
    paths, skipped = _candidates(source)
    if source.is_file():
        return [(source, read_metadata(source))]
    out = []
    for path in paths:
        try:
            out.append((path, read_metadata(path)))
        except ValueError as exc:  # ModelFileError too: not the project's metadata
            skipped.append(f"{path.name} ({exc})")
    if not out:
        why = "; ".join(skipped) if skipped else "the directory holds no .zip file"
        raise ValueError(
            f"no learned model found in {str(source)!r}: only its top-level .zip files with "
            f"the metadata .json of `battery-adv train-adversary` next to them are loaded "
            f"(skipped: {why})"
        )
    return out


def _trained_against(models: list[tuple[Path, dict[str, Any]]], single: bool) -> str:
    def one(meta: Mapping[str, Any]) -> str:
        return (
            f"{meta.get('victim')!r} (horizon {meta['rows']}, p {meta['p']}, norm {meta['norm']!r})"
        )

    if single:
        return f"it was trained against {one(models[0][1])}"
    return "its models were trained against " + ", ".join(
        f"{path.name}: {one(meta)}" for path, meta in models
    )


def find_model(
    source: Any, *, horizon: int, p: int, victim: str, norm: str, delta: float
) -> tuple[Path, dict[str, Any]]:
    """Return the one-shot model ``source`` names that fits a victim, and its metadata.

    ``source`` is a model ``.zip`` (loaded as given) or a directory, of which
    only the top-level ``.zip`` files with the project's metadata ``.json``
    next to them are candidates (subdirectories are never searched). A fit
    has ``rows == window == horizon``, the victim kind and the norm; among
    fits the one trained for the budget nearest to ``delta`` (in log scale)
    wins, ties broken by path.

    Args:
        source: a model ``.zip`` or a directory of them.
        horizon: the victim's horizon ``T``.
        p: the forecast dimension.
        victim: "lqr", "mpc", ... (see `victim_kind`).
        norm: the budget's norm.
        delta: the budget.

    Returns:
        ``(path, metadata)``.

    Raises:
        FileNotFoundError: if ``source`` does not exist, or a named model has
            no metadata file.
        AttackUnavailableError: if no model fits the victim (the message names
            the victim and what the models were trained against).
        ValueError: if a directory holds no model with the project's metadata
            (the message says what was skipped and why); ModelFileError if a
            named model's metadata is not JSON.
    """
    from battery_adv_env.evaluation import AttackUnavailableError

    source = Path(source)
    models = _read_candidates(source)
    fits = []
    for path, meta in models:
        ok = (meta["rows"], meta["window"], meta["p"]) == (horizon, horizon, p)
        if ok and meta.get("victim") == victim and meta["norm"] == norm:
            ratio = abs(math.log(max(delta, 1e-12) / max(float(meta["delta"]), 1e-12)))
            fits.append((ratio, str(path), meta))
    if not fits:
        raise AttackUnavailableError(
            f"no learned model for victim {victim!r} in {str(source)!r} fits horizon={horizon}, "
            f"p={p}, norm={norm!r} ({_trained_against(models, source.is_file())}); "
            "train one with `battery-adv train-adversary`"
        )
    _, best, meta = min(fits, key=lambda f: (f[0], f[1]))
    return Path(best), meta


def _learned_factory(ctx: Any) -> LearnedAttack:
    """Build the "learned" attack for an `AttackContext` (see the module docstring)."""
    source = ctx.options.get("learned_model") or os.environ.get(MODEL_ENV_VAR)
    if not source:
        raise ValueError(
            "the 'learned' attack needs a model: pass attack_options={'learned_model': PATH} "
            f"or set {MODEL_ENV_VAR} to a model file or directory (only files you trust: "
            "SB3 models are pickles)"
        )
    horizon = int(ctx.controller.horizon)
    path, meta = find_model(
        source,
        horizon=horizon,
        p=ctx.system.p,
        victim=victim_kind(ctx.controller),
        norm=ctx.norm,
        delta=ctx.delta,
    )
    key = (str(path.resolve()), path.stat().st_mtime)
    if key not in _CACHE:
        from agents._extras import load_model

        sys.stderr.write(
            f"battery-adv: learned attack: loading {str(path)!r} (trained against "
            f"{meta.get('victim')!r} for delta={float(meta['delta']):g})\n"
        )
        _CACHE[key] = load_model(path, meta["algo"])
    try:
        attack = LearnedAttack(
            _CACHE[key], delta=ctx.delta, norm=ctx.norm, metadata=meta, controller=ctx.controller
        )
    except ValueError as exc:
        raise ValueError(f"learned model {str(path)!r}: {exc}") from exc
    attack.model_path = path
    return attack


def _make_spec() -> Any:
    from battery_adv_env.evaluation import AttackSpec

    return AttackSpec("learned", _learned_factory, "Learned (RL)", None, "learned")


#: The registry entry (also the target of the entry point "learned").
LEARNED_ATTACK = _make_spec()


def register_learned_attack() -> Any:
    """Add "learned" to the evaluation registry (`ATTACKS`); calling it again does nothing.

    Returns:
        The registered `AttackSpec`.

    Example:
        >>> from battery_adv_env.evaluation import available_attacks
        >>> _ = register_learned_attack()
        >>> "learned" in available_attacks()
        True
    """
    from battery_adv_env.evaluation import ATTACKS

    if ATTACKS.get("learned") is not LEARNED_ATTACK:
        ATTACKS["learned"] = LEARNED_ATTACK
    return LEARNED_ATTACK


register_learned_attack()

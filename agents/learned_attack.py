"""`LearnedAttack`: a trained adversary policy used as an `Attack`.

A policy trained on `AdversaryEnv` (see `agents.train`) maps the observation
(state, true forecast, time) to an action; `LearnedAttack.perturb` builds that
observation from ``(x0, forecast)`` exactly as the env does
(`flat_observation`) and turns the action into a perturbation with the env's
action map (`perturbation_from_action`), so the budget is respected and the
attack works wherever the other attacks do: in `ForecastAttack`, in
`battery_adv_env.evaluation.evaluate` and ``reproduce`` as the attack
"learned" (registered on import of this module, and by the entry point
``learned = "agents.learned_attack:LEARNED_ATTACK"``).

Security: an SB3 model file holds pickled Python objects, and loading it runs
code from the file. `LearnedAttack` loads only the path you give it (or, for
the "learned" registry entry, the path in the attack option "learned_model" or
the environment variable ``BATTERY_ADV_LEARNED_MODEL``); never point these at
files you did not produce or do not trust.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from battery_adv_env.attacks.base import Attack, AttackResult
from battery_adv_env.envs.adversary import flat_observation, perturbation_from_action

__all__ = [
    "LEARNED_ATTACK",
    "METADATA_FORMAT",
    "MODEL_ENV_VAR",
    "LearnedAttack",
    "adversary_metadata",
    "find_model",
    "metadata_path",
    "read_metadata",
    "register_learned_attack",
    "victim_kind",
]

#: The ``format`` field of an adversary's metadata file.
METADATA_FORMAT = "battery-adv-adversary/1"
#: Environment variable with a model file or a directory of models for "learned".
MODEL_ENV_VAR = "BATTERY_ADV_LEARNED_MODEL"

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
        "episode_length", "obs_loc", "obs_scale", "obs_clip", "reward_scale".

    Example:
        >>> from battery_adv_env.envs.adversary import AdversaryEnv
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
        "reward_scale": base.reward_scale,
    }
    meta.update(extra)
    return meta


def metadata_path(model_path: Any) -> Path:
    """Return the metadata file that sits next to a model: ``model.zip`` -> ``model.json``."""
    path = Path(model_path)
    return path.with_suffix(".json") if path.suffix == ".zip" else Path(f"{path}.json")


def read_metadata(model_path: Any) -> dict[str, Any]:
    """Read and check the metadata next to ``model_path`` (a JSON file, never a pickle).

    Raises:
        FileNotFoundError: if the metadata file is missing.
        ValueError: if it is not adversary metadata or lacks a key.
    """
    file = metadata_path(model_path)
    if not file.is_file():
        raise FileNotFoundError(
            f"`model` {str(model_path)!r} has no metadata file {str(file)!r} "
            "(written by `battery-adv train-adversary`); pass `metadata=` instead"
        )
    meta = json.loads(file.read_text(encoding="utf-8"))
    return _check_metadata(meta, str(file))


def _check_metadata(meta: Any, where: str) -> dict[str, Any]:
    if not isinstance(meta, Mapping) or meta.get("format") != METADATA_FORMAT:
        raise ValueError(f"`metadata` from {where} must have format {METADATA_FORMAT!r}")
    missing = [k for k in _REQUIRED if k not in meta]
    if missing:
        raise ValueError(f"`metadata` from {where} lacks the keys {missing}")
    return dict(meta)


class LearnedAttack(Attack):
    """A trained SB3 adversary (from `agents.train`) as an `Attack`.

    The perturbation is the policy's deterministic action on the observation
    `flat_observation(x0, forecast, t)` mapped by `perturbation_from_action`
    (the env's action map) at this attack's budget: ``||S_hat - S|| <= delta``
    always holds, whatever the policy outputs. With the scale-free "sphere"
    map a policy can be used at any budget (its direction, rescaled); it was
    trained for ``metadata["delta"]``.

    Loading a model file unpickles it, which runs code from the file: give
    only paths to models you trained or otherwise trust.

    Args:
        model: path of a ``.zip`` saved by `agents.train.train_adversary` (its
            metadata ``.json`` sits next to it), or a loaded model (any object
            with ``predict(obs, deterministic=...) -> (action, state)``).
        delta: the budget (default: the one the model was trained for).
        norm: the budget's norm; must be the model's (default).
        metadata: the env description (`adversary_metadata`, or an
            `AdversaryEnv`); default: read from the file next to ``model``.
        controller: a victim to score ``target_before`` / ``target_after``
            with (None: NaN values).
        target: the target scored (default: the model's).
        deterministic: use the policy's deterministic action (default).

    Raises:
        TypeError: if ``model`` is neither a path nor has ``predict``.
        ValueError: on bad metadata, a negative budget or a norm other than the model's.
        FileNotFoundError: if the model or its metadata file is missing.
        ImportError: if a path is given and the "rl" extra is missing.

    ``perturb`` expects forecasts of the training window ``H`` (``metadata["window"]``
    rows; the first ``rows`` of them are perturbed). A model trained in
    sequential mode reads the time from a step counter: ``reset()`` sets it to
    0 and every ``perturb`` call advances it (the `ForecastAttack` wrapper
    calls ``perturb`` at ``reset`` and after each of the ``T`` steps, so the
    counter wraps after ``T + 1`` calls). Status is "heuristic": no
    optimality claim.

    Example:
        >>> import numpy as np
        >>> from battery_adv_env.envs.adversary import AdversaryEnv
        >>> class Constant:  # any object with SB3's predict() signature
        ...     def predict(self, obs, deterministic=True):
        ...         return np.ones(50, dtype=np.float32), None
        >>> attack = LearnedAttack(Constant(), metadata=AdversaryEnv(delta=0.5))
        >>> res = attack.perturb(1.0, np.ones(50))
        >>> round(res.size, 12), res.status
        (0.5, 'heuristic')
    """

    def __init__(
        self,
        model: Any,
        *,
        delta: float | None = None,
        norm: str | None = None,
        metadata: Any = None,
        controller: Any = None,
        target: str | None = None,
        deterministic: bool = True,
    ) -> None:
        self.model_path: Path | None = None
        if isinstance(model, (str, os.PathLike)):
            self.model_path = Path(model)
            if metadata is None:
                metadata = read_metadata(self.model_path)
        elif not callable(getattr(model, "predict", None)):
            raise TypeError(
                f"`model` must be a model path or have predict(), got {type(model).__name__}"
            )
        if metadata is None:
            raise ValueError("`metadata` must be given for a loaded model (see adversary_metadata)")
        if hasattr(metadata, "unwrapped") or hasattr(metadata, "victim"):
            metadata = adversary_metadata(metadata, algo="unknown")
        self.metadata = _check_metadata(metadata, "`metadata`")
        meta = self.metadata
        if norm is not None and norm != meta["norm"]:
            raise ValueError(
                f"`norm` must be the model's norm {meta['norm']!r} (its action map was "
                f"learned in it), got {norm!r}"
            )
        super().__init__(meta["delta"] if delta is None else delta, meta["norm"])
        if not isinstance(deterministic, bool):
            raise TypeError(f"`deterministic` must be a bool, got {deterministic!r}")
        self.deterministic = deterministic
        if self.model_path is not None:
            from agents._extras import load_model

            model = load_model(self.model_path, meta["algo"])
        self.model = model
        self.controller = controller
        self.target = target if target is not None else meta.get("target")
        self._calls = 0

    def __repr__(self) -> str:
        where = f", model={str(self.model_path)!r}" if self.model_path is not None else ""
        return f"LearnedAttack(delta={self.delta!r}, norm={self.norm!r}{where})"

    def reset(self) -> None:
        """Restart the step counter of a sequential model (see the class docstring)."""
        self._calls = 0

    def _time(self) -> int:
        if self.metadata["mode"] != "sequential":
            return 0
        t = self._calls % (int(self.metadata["episode_length"]) + 1)
        self._calls += 1
        return t

    def action(self, x0: Any, forecast: Any, time: int = 0) -> np.ndarray:
        """Return the policy's raw action for ``(x0, forecast, time)``, shape ``(rows p,)``.

        Raises:
            ValueError: on a wrong shape or a non-finite entry.
        """
        meta = self.metadata
        S = self._forecast_2d(forecast, meta["p"], meta["window"])
        obs = flat_observation(
            np.asarray(x0, dtype=float).reshape(-1),
            S,
            time,
            meta["episode_length"],
            loc=meta["obs_loc"],
            scale=meta["obs_scale"],
            clip=meta["obs_clip"],
        )
        if obs.shape[0] != meta["n"] + meta["window"] * meta["p"] + 1:
            raise ValueError(f"`x0` must have shape ({meta['n']},), got shape {np.shape(x0)}")
        act, _ = self.model.predict(obs, deterministic=self.deterministic)
        act = np.asarray(act, dtype=float).reshape(-1)
        want = meta["rows"] * meta["p"]
        if act.shape != (want,):
            raise ValueError(f"the model's action must have {want} entries, got shape {act.shape}")
        return act

    def perturb(self, x0: Any, forecast: Any) -> AttackResult:
        """Return the policy's perturbation of ``forecast`` (shape ``(H, p)``, 1-D when ``p == 1``).

        Args:
            x0: the state, shape ``(n,)``.
            forecast: the true forecast window, ``H = metadata["window"]`` rows.

        Returns:
            The `AttackResult` (status "heuristic"; ``info["action"]`` holds the raw action).

        Raises:
            ValueError: on a wrong shape or a non-finite entry.
        """
        meta = self.metadata
        S = self._forecast_2d(forecast, meta["p"], meta["window"])
        act = self.action(x0, S, self._time())
        d = np.zeros_like(S)
        d[: meta["rows"]] = perturbation_from_action(
            act, self.delta, self.norm, action_map=meta["action_map"]
        ).reshape(meta["rows"], meta["p"])
        target_fn, before = self._scorer(x0, S)
        info = {"action": act, "model_delta": meta["delta"], "mode": meta["mode"]}
        return self._finish(S, d, np.shape(forecast), target_fn, before, "heuristic", info)

    def _scorer(self, x0: Any, S: np.ndarray) -> tuple[Any, float]:
        """Return ``(S_hat -> target, target at S)`` against ``controller``, or ``(None, NaN)``."""
        ctrl = self.controller
        if ctrl is None or self.target is None or not hasattr(ctrl, "plan"):
            return None, float("nan")
        from battery_adv_env.attacks.targets import evaluate, make_target

        h = int(getattr(ctrl, "horizon", S.shape[0]))
        x0 = ctrl.system.check_x0(x0)
        tgt = make_target(self.target, system=ctrl.system, controller=ctrl)

        def value(S_hat: np.ndarray) -> float:
            return evaluate(tgt, ctrl, x0, S[:h], S_hat[:h])[0]

        return value, value(S)


# -- the "learned" entry of the evaluation registry ---------------------------------------------
_CACHE: dict[tuple[str, float], Any] = {}


def _candidates(source: Path) -> list[Path]:
    if source.is_file():
        return [source]
    if source.is_dir():
        return sorted(
            p.with_suffix(".zip") for p in source.rglob("*.json") if p.with_suffix(".zip").is_file()
        )
    raise FileNotFoundError(f"`learned_model` {str(source)!r} is neither a file nor a directory")


def find_model(
    source: Any, *, horizon: int, p: int, victim: str, norm: str, delta: float
) -> tuple[Path, dict[str, Any]]:
    """Return the one-shot model under ``source`` that fits a victim, and its metadata.

    A fit has ``rows == window == horizon``, the victim kind and the norm;
    among fits the one trained for the budget nearest to ``delta`` (in log
    scale) wins, ties broken by path.

    Args:
        source: a model ``.zip`` or a directory searched recursively for
            ``.zip`` files with metadata ``.json`` next to them.
        horizon: the victim's horizon ``T``.
        p: the forecast dimension.
        victim: "lqr", "mpc", ... (see `victim_kind`).
        norm: the budget's norm.
        delta: the budget.

    Returns:
        ``(path, metadata)``.

    Raises:
        FileNotFoundError: if ``source`` does not exist.
        ValueError: if no model fits.
    """
    fits = []
    for path in _candidates(Path(source)):
        try:
            meta = read_metadata(path)
        except (FileNotFoundError, ValueError, json.JSONDecodeError):
            continue
        ok = (meta["rows"], meta["window"], meta["p"]) == (horizon, horizon, p)
        if ok and meta.get("victim") == victim and meta["norm"] == norm:
            ratio = abs(math.log(max(delta, 1e-12) / max(float(meta["delta"]), 1e-12)))
            fits.append((ratio, str(path), meta))
    if not fits:
        raise ValueError(
            f"no learned model in {str(source)!r} fits victim={victim!r}, horizon={horizon}, "
            f"p={p}, norm={norm!r} (train one with `battery-adv train-adversary`)"
        )
    _, path, meta = min(fits, key=lambda f: (f[0], f[1]))
    return Path(path), meta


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

        _CACHE[key] = load_model(path, meta["algo"])
    attack = LearnedAttack(
        _CACHE[key], delta=ctx.delta, norm=ctx.norm, metadata=meta, controller=ctx.controller
    )
    attack.model_path = path
    return attack


def _make_spec() -> Any:
    from battery_adv_env.evaluation.evaluate import AttackSpec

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
    from battery_adv_env.evaluation.evaluate import ATTACKS

    if ATTACKS.get("learned") is not LEARNED_ATTACK:
        ATTACKS["learned"] = LEARNED_ATTACK
    return LEARNED_ATTACK


register_learned_attack()

"""`LearnedAttack`: a trained SB3 adversary policy used as an `Attack`.

The policy's action on the env's observation (`flat_observation`) becomes a
perturbation through the env's action map (`perturbation_from_action`), so
the budget always holds. Loading a model file unpickles it: load only models
you trained or trust.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from agents.adversary.budget_feature import budget_entry
from agents.adversary.metadata import (
    adversary_metadata,
    check_metadata,
    read_metadata,
    victim_from_spec,
)
from agents.model_files import check_observation_shape
from battery_adv_env.attacks.base import Attack, AttackResult
from battery_adv_env.envs.adversary.spaces import flat_observation, perturbation_from_action

__all__ = ["LearnedAttack"]


class LearnedAttack(Attack):
    """A trained SB3 adversary (from `agents.adversary.train`) as an `Attack`.

    The perturbation is the policy's deterministic action on the observation
    `flat_observation(x0, forecast, t)` mapped by `perturbation_from_action`
    (the env's action map) at this attack's budget: ``||S_hat - S|| <= delta``
    always holds, whatever the policy outputs. With the scale-free "sphere"
    map a policy can be used at any budget (its direction, rescaled); it was
    trained for ``metadata["delta"]``. A model whose metadata has "budget_ref"
    (`agents.adversary.teacher_training`) also reads ``log(delta / budget_ref)`` as a
    last observation entry (`agents.adversary.budget_feature.BudgetFeature`).

    Loading a model file unpickles it, which runs code from the file: give
    only paths to models you trained or otherwise trust.

    Args:
        model: path of a ``.zip`` saved by `agents.adversary.train.train_adversary` (its
            metadata ``.json`` sits next to it), or a loaded model (any object
            with ``predict(obs, deterministic=...) -> (action, state)``).
        delta: the budget (default: the one the model was trained for).
        norm: the budget's norm; must be the model's (default).
        metadata: the env description (`adversary_metadata`, or an
            `AdversaryEnv`); default: read from the file next to ``model``.
        controller: the victim scored in ``target_before`` / ``target_after``
            (default: the victim the model was trained against, rebuilt from
            the metadata's "victim_spec"; NaN values when there is none).
        target: the target scored (default: the model's).
        deterministic: use the policy's deterministic action (default).

    Raises:
        TypeError: if ``model`` is neither a path nor has ``predict``.
        ValueError: on bad metadata, a negative budget or a norm other than the model's.
        ModelFileError: if the metadata file is not JSON or the model file not
            an SB3 model (a `ValueError`; the message names the file).
        FileNotFoundError: if the model or its metadata file is missing.
        ImportError: if a path is given and the "rl" extra is missing.

    ``perturb`` expects forecasts of the training window ``H`` (``metadata["window"]``
    rows; the first ``rows`` of them are perturbed). A model trained in
    sequential mode reads the time from a step counter: ``reset()`` sets it to
    0 and every ``perturb`` call advances it (the `ForecastAttack` wrapper
    calls ``perturb`` at ``reset`` and after each of the ``T`` steps, so the
    counter wraps after ``T + 1`` calls).

    The target values are those of every attack: the victim plans on the true
    and on the tampered window (its first ``horizon`` rows) and the target is
    scored on the real trajectory (`battery_adv_env.attacks.targets.evaluate_target`).
    The status is "ok" when the perturbation did not lower the target,
    "failed" when it did (the policy's direction hurt the attack on this
    input), and "heuristic" (no claim, NaN targets) when there is no victim
    to score.

    Example:
        >>> import numpy as np
        >>> from battery_adv_env.envs import AdversaryEnv
        >>> class Constant:  # any object with SB3's predict() signature
        ...     def predict(self, obs, deterministic=True):
        ...         return np.ones(50, dtype=np.float32), None
        >>> attack = LearnedAttack(Constant(), metadata=AdversaryEnv(delta=0.5))
        >>> res = attack.perturb(1.0, np.ones(50))
        >>> round(res.size, 12), res.status, bool(res.target_after > res.target_before)
        (0.5, 'ok', True)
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
        self.metadata = check_metadata(metadata)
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
        self.check_observation_shape()
        if controller is None and isinstance(meta.get("victim_spec"), Mapping):
            controller = victim_from_spec(meta["victim_spec"])
        self.controller = controller
        self.target = target if target is not None else meta.get("target")
        self._calls = 0

    def check_observation_shape(self) -> None:
        """Refuse a model whose observation shape is not the one its metadata describes.

        Raises:
            ValueError: naming the model file (when known) and both shapes.
        """
        meta = self.metadata
        size = int(meta["n"]) + int(meta["window"]) * int(meta["p"]) + 1
        extra = 1 if meta.get("budget_ref") is not None else 0
        check_observation_shape(self.model, (size + extra,), self.model_path)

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
        if meta.get("budget_ref") is not None:  # a model that reads its budget (BudgetFeature)
            obs = np.append(obs, budget_entry(self.delta, float(meta["budget_ref"])))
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
            The `AttackResult` (see the class docstring for the status;
            ``info["action"]`` holds the raw action).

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
        res = self._finish(S, d, np.shape(forecast), target_fn, before, "heuristic", info)
        if target_fn is None:
            return res
        status = "ok" if res.target_after >= res.target_before else "failed"
        return dataclasses.replace(res, status=status)

    def _scorer(self, x0: Any, S: np.ndarray) -> tuple[Any, float]:
        """Return ``(S_hat -> target, target at S)`` against ``controller``, or ``(None, NaN)``."""
        ctrl = self.controller
        if ctrl is None or self.target is None or not hasattr(ctrl, "plan"):
            return None, float("nan")
        from battery_adv_env.attacks.targets import evaluate_target, make_target

        h = int(getattr(ctrl, "horizon", int(S.shape[0])))
        x0 = ctrl.system.check_x0(x0)
        tgt = make_target(self.target, system=ctrl.system, controller=ctrl)

        def value(S_hat: np.ndarray) -> float:
            return evaluate_target(tgt, ctrl, x0, S[:h], S_hat[:h])[0]

        return value, value(S)

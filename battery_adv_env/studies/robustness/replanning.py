"""The closed-loop part of the robustness report: the re-planning MPC under every attack.

Receding-horizon episodes (`closed_loop_evaluate`) of the box MPC planning
``CLOSED_LOOP_HORIZON`` steps ahead on every window it sees: the attacks of
the open-loop paper transferred window by window (Random, Cost Adv, the
max-u gradient), the online attack (one jacobian row per step, no look-ahead)
and the white-box closed-loop attack (exact gradients of the realised cost
through the whole loop, Adam). Rows carry ``budget`` and ``clean_cost``
like the open-loop ones (`battery_adv_env.studies.robustness.sweep`).

`policy_rows` puts learned controllers (anything with ``act(observation)``,
the RL and the adversarially trained RL controller of ``agents``) through
the same episodes under `POLICY_ATTACKS`: the MPC's cost gradient
transferred to the policy replaces the max-u gradient (a policy has no
solution map), and the online and white-box closed-loop attacks
differentiate the policy itself (``first_action_jacobians``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

from battery_adv_env.control import MPCConstraints
from battery_adv_env.evaluation.closed_loop_evaluate import closed_loop_evaluate
from battery_adv_env.evaluation.registry import AttackContext, AttackSpec
from battery_adv_env.evaluation.series import SeriesSet
from battery_adv_env.evaluation.settings import AttackSettings, RunSettings
from battery_adv_env.studies.paper.protocol import DatasetProtocol
from battery_adv_env.studies.robustness.sweep import TRANSFER_MPC, clean_costs

__all__ = [
    "CLOSED_LOOP_HORIZON",
    "POLICY_ATTACKS",
    "REPLANNING_ATTACKS",
    "closed_loop_rows",
    "policy_rows",
]

#: The closed-loop attacks of the report (transferred ones first).
REPLANNING_ATTACKS = ("random", "cost", "max_u", "online_cost", "closed_loop_cost")
#: The closed-loop attacks of a policy victim (its horizon is the policy's).
POLICY_ATTACKS = ("random", "cost", "transfer_mpc", "online_cost", "closed_loop_cost")


def _lqr_cost_factory(ctx: AttackContext) -> Any:
    """Cost Adv (Theorem 1) of the plant's LQR, whatever the victim (a policy has no Psi)."""
    from battery_adv_env.attacks import CostAttack

    return CostAttack(ctx.system, ctx.delta, norm=ctx.norm)


#: Cost Adv of the LQR transferred to a policy victim (an `AttackSpec`).
COST_LQR = AttackSpec("cost", _lqr_cost_factory, "Cost Adv (Thm 1 of the LQR)", "cost")
#: The MPC's planning window in the closed loop (hours for PJM: a day ahead).
CLOSED_LOOP_HORIZON = {"arima": 10, "pjm": 24}


def closed_loop_rows(
    series: SeriesSet,
    proto: DatasetProtocol,
    *,
    attacks: Sequence[str] = REPLANNING_ATTACKS,
    steps: int = 5,
    seed: int = 0,
    horizon: int | None = None,
    attack_options: Mapping[str, Any] | None = None,
    progress: bool | str = False,
) -> pd.DataFrame:
    """Return the closed-loop rows of the re-planning box MPC under every attack and budget.

    Args:
        series: the real demand of each episode (the episode is the whole series).
        proto: the dataset's protocol (budgets, power box).
        attacks: registry names (see `REPLANNING_ATTACKS`).
        steps: Adam steps of the white-box closed-loop attack (and PGD steps of
            the transferred gradient attack).
        seed: the seed of every draw.
        horizon: the MPC's window (default `CLOSED_LOOP_HORIZON` of the dataset).
        attack_options: more options for the factories.
        progress: a tqdm bar over the episodes (a string: its label).

    Returns:
        The rows of `closed_loop_evaluate` with ``budget`` (the row's delta; each
        "original" row repeated for every budget) and ``clean_cost``.
    """
    H = CLOSED_LOOP_HORIZON.get(proto.name, 24) if horizon is None else horizon
    options = {"closed_loop_steps": steps, **dict(attack_options or {})}
    frame = closed_loop_evaluate(
        series,
        attacks=list(attacks),
        deltas=list(proto.deltas),
        controller="mpc",
        controller_options={"u_min": proto.u_min, "u_max": proto.u_max},
        horizon=H,
        attack_settings=AttackSettings(method="pgd", steps=steps, options=options, seed=seed),
        run_settings=RunSettings(keep_arrays=False, progress=progress),
    )
    return _with_budgets(frame, proto)


def policy_rows(
    series: SeriesSet,
    proto: DatasetProtocol,
    controllers: Mapping[str, Any],
    *,
    attacks: Sequence[str] = POLICY_ATTACKS,
    steps: int = 5,
    seed: int = 0,
    progress: bool = False,
) -> pd.DataFrame:
    """Return the closed-loop rows of policy victims (``act(observation)``) under every attack.

    Each policy runs the episodes of `closed_loop_rows` (the same series,
    budgets and env; its own window ``horizon`` and power limits) and its
    rows are labelled with its key in ``controllers`` (e.g. "rl", "rl_adv").

    Args:
        series: the real demand of each episode.
        proto: the dataset's protocol (budgets; the MPC box of the transfer attack).
        controllers: label -> policy with ``act``, ``horizon``, ``system``,
            ``u_min`` and ``u_max`` (the closed-loop attacks also need its
            ``first_action_jacobians``; without it they are skipped and said so).
        attacks: registry names; "transfer_mpc" is `TRANSFER_MPC` and "cost"
            `COST_LQR` (Theorem 1 of the plant's LQR).
        steps: PGD steps of the transferred attack, Adam steps of the closed-loop one.
        seed: the seed of every draw.
        progress: a tqdm bar over each policy's episodes.

    Returns:
        Rows like `closed_loop_rows`' (``attrs["skipped"]`` lists what was left out).

    Raises:
        TypeError: if a controller has no ``act`` or ``horizon``.
    """
    box = MPCConstraints(u_min=proto.u_min, u_max=proto.u_max)
    options = {"closed_loop_steps": steps, "mpc_constraints": box}
    named = {"transfer_mpc": TRANSFER_MPC, "cost": COST_LQR}
    specs = [named.get(a, a) for a in attacks]
    frames, skipped = [], []
    for label, controller in controllers.items():
        frame = closed_loop_evaluate(
            series,
            attacks=specs,
            deltas=list(proto.deltas),
            controller=controller,
            system=controller.system,
            attack_settings=AttackSettings(method="pgd", steps=steps, options=options, seed=seed),
            run_settings=RunSettings(
                keep_arrays=False, progress=f"closed loop: {label}" if progress else False
            ),
        )
        skipped += [{**s, "controller": label} for s in frame.attrs.get("skipped", [])]
        frames.append(_with_budgets(frame, proto).assign(controller=label))
    out = pd.concat(frames, ignore_index=True)
    out.attrs["skipped"] = skipped
    return out


def _with_budgets(frame: pd.DataFrame, proto: DatasetProtocol) -> pd.DataFrame:
    """Repeat the clean rows per budget; add ``budget``, ``clean_cost`` and ``certificate``."""
    orig = frame[frame["attack"] == "original"]
    attacked = frame[frame["attack"] != "original"].copy()
    attacked["budget"] = attacked["delta"].astype(float)
    originals = [orig.assign(budget=float(d)) for d in proto.deltas]
    out = pd.concat([*originals, attacked], ignore_index=True)
    out["clean_cost"] = clean_costs(out)
    out["certificate"] = np.nan  # no certificate covers the closed loop
    out.attrs["skipped"] = frame.attrs.get("skipped", [])
    return out

"""How the forecast attacks transfer to the RL controller, next to the MPC.

`transfer_table` runs receding-horizon episodes under `ForecastAttack` with
the attacks of `battery_adv_env.attacks` (random, Theorem 1's cost direction,
the MPC's gradient attacks used as a surrogate) and the white-box
`PolicyGradientAttack`; `report_controller` trains (or loads) the controller
and writes the table.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from agents.controller.episodes import mpc_like, run_closed_loop
from agents.controller.policy import RLController
from agents.controller.policy_attack import PolicyGradientAttack
from agents.controller.training import train_controller
from battery_adv_env._validation import check_nonnegative_int, check_positive_int
from battery_adv_env.attacks.base import Attack

__all__ = [
    "TRANSFER_ATTACKS",
    "VICTIM_LABELS",
    "report_controller",
    "transfer_markdown",
    "transfer_table",
]


def _attacks_for(name: str, victim: Any, surrogate: Any, delta: float, seed: int) -> Attack | None:
    from battery_adv_env.attacks import CostAttack, GradientAttack, RandomAttack

    if name == "random":
        return RandomAttack(delta, seed=seed)
    if name == "cost":
        return CostAttack(surrogate.system, delta)
    if name in ("max_u", "l1_u"):
        return GradientAttack(surrogate, name, delta)
    if name == "policy_grad":
        return PolicyGradientAttack(victim, delta) if isinstance(victim, RLController) else None
    raise ValueError(f"unknown attack {name!r}")


#: The attacks of the transfer table and their labels.
TRANSFER_ATTACKS = {
    "random": "Random (Gaussian direction)",
    "cost": "Cost Adv (Thm 1 v1 of the LQR)",
    "max_u": "max u gradient (MPC surrogate)",
    "l1_u": "l1(u) gradient (MPC surrogate)",
    "policy_grad": "policy gradient (white-box, RL only)",
}


def transfer_table(
    controller: RLController,
    *,
    adversarial: RLController | None = None,
    deltas: Sequence[float] = (0.3, 1.0, 3.0),
    seeds: Sequence[int] = tuple(range(1, 11)),
    attacks: Sequence[str] = tuple(TRANSFER_ATTACKS),
    env_id: str | None = None,
    **env_kwargs: Any,
) -> Any:
    """Closed-loop episodes of the RL controller and the MPC, clean and under each attack.

    Every window the controller acts on is attacked (`ForecastAttack`, the
    full budget per window). The gradient attacks differentiate the MPC (the
    same window and limits as the RL controller), which is white-box against
    the MPC and a transfer attack against the RL controller.

    Args:
        controller: the `RLController`.
        adversarial: an adversarially trained `RLController` (victim "rl_adv"), or None.
        deltas: the per-window budgets.
        seeds: the ARIMA seeds (held out from training).
        attacks: names of `TRANSFER_ATTACKS`.
        env_id: the battery id (default: the controller's).
        **env_kwargs: passed to ``gymnasium.make``.

    Returns:
        A DataFrame with one row per victim, attack and delta: the mean cost,
        max u and ``||u||_1`` over the seeds, and ``<metric>_ratio``, the mean
        over seeds of attacked / clean of the same seed (the ARIMA costs span
        six orders of magnitude, so a ratio of means would only show the
        worst seed).
    """
    import pandas as pd

    env_id = env_id or controller.metadata["env_id"]
    surrogate = mpc_like(controller)
    victims = {"mpc": surrogate, "rl": controller}
    if adversarial is not None:
        victims["rl_adv"] = adversarial
    keys = ("cost", "max_u", "l1_u")

    def row(vname: str, attack: str, delta: float, eps: list, clean: list) -> dict:
        out: dict[str, Any] = {"victim": vname, "attack": attack, "delta": delta}
        for k in keys:
            out[k] = float(np.mean([e[k] for e in eps]))
            # per-seed ratios: the ARIMA costs span six orders of magnitude across seeds
            out[f"{k}_ratio"] = float(
                np.mean([e[k] / c[k] for e, c in zip(eps, clean, strict=True)])
            )
        return out

    rows = []
    for vname, victim in victims.items():
        clean = [run_closed_loop(victim, env_id, s, **env_kwargs) for s in seeds]
        rows.append(row(vname, "original", 0.0, clean, clean))
        for name in attacks:
            for delta in deltas:
                eps = []
                for i, s in enumerate(seeds):
                    attack = _attacks_for(name, victim, surrogate, float(delta), seed=1000 + i)
                    if attack is None:
                        break
                    eps.append(run_closed_loop(victim, env_id, s, attack, **env_kwargs))
                if eps:
                    rows.append(row(vname, name, float(delta), eps, clean))
    return pd.DataFrame(rows)


def report_controller(
    out: Any = "results/rl_victim",
    *,
    model: Any = None,
    adversarial_model: Any = None,
    adversarial: Mapping[str, Any] | bool | None = True,
    timesteps: int | None = None,
    algo: str = "ppo",
    seed: int = 0,
    deltas: Sequence[float] = (0.3, 1.0, 3.0),
    threads: int = 1,
    progress: bool = True,
) -> dict[str, Any]:
    """Train (or load) the RL controllers and write the transfer table next to the MPC.

    The vanilla controller is trained on clean forecasts (``out/controller``),
    the adversarially trained one on forecasts that `AttackAugmentation`
    perturbs (``out/controller_adv``; the same algorithm, steps and seed).

    Args:
        out: the output directory.
        model: an existing vanilla controller ``.zip`` to load instead of
            training (trusted files only).
        adversarial_model: the same for the adversarially trained one.
        adversarial: the augmentation options (`train_controller`'s
            ``adversarial``; True: the defaults), or False/None for no
            adversarially trained controller.
        timesteps: training steps of each (default 250000).
        algo: the algorithm.
        seed: the training seed.
        deltas: the per-window budgets.
        threads: torch threads.
        progress: a tqdm bar.

    Returns:
        A dict with "table" (the DataFrame), "markdown", "clean" metrics (per
        controller) and "files".

    Raises:
        ValueError: on a negative seed or ``timesteps`` below 1.
    """
    seed = check_nonnegative_int(seed, "seed")
    if timesteps is not None:
        timesteps = check_positive_int(timesteps, "timesteps")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    common: dict[str, Any] = dict(
        algo=algo,
        timesteps=timesteps or 250_000,
        seed=seed,
        threads=threads,
        progress=progress,
    )
    if model is None:
        model = train_controller(out=out / "controller", **common).model_path
    ctrl = RLController(model)
    adv = None
    if adversarial_model is None and adversarial not in (None, False):
        adversarial_model = train_controller(
            out=out / "controller_adv", adversarial=adversarial, **common
        ).model_path
    if adversarial_model is not None:
        adv = RLController(adversarial_model)
    table = transfer_table(ctrl, adversarial=adv, deltas=deltas)
    md = transfer_markdown(table, ctrl)
    (out / "rl_victim_report.md").write_text(md, encoding="utf-8")
    table.to_csv(out / "rl_victim_table.csv", index=False)
    clean = {"rl": ctrl.metadata.get("eval", {})}
    if adv is not None:
        clean["rl_adv"] = adv.metadata.get("eval", {})
    return {
        "table": table,
        "markdown": md,
        "clean": clean,
        "files": {"markdown": out / "rl_victim_report.md", "csv": out / "rl_victim_table.csv"},
    }


#: Column names of the victims in the Markdown table.
VICTIM_LABELS = {"mpc": "MPC", "rl": "RL", "rl_adv": "RL-adv"}


def transfer_markdown(table: Any, ctrl: RLController) -> str:
    """The Markdown table of `transfer_table`'s ratios (a column per victim and metric)."""
    victims = [v for v in VICTIM_LABELS if v in set(table["victim"])]
    metrics = (("cost", "cost"), ("max_u", "max u"), ("l1_u", "l1(u)"))
    head = [f"{VICTIM_LABELS[v]} {name} x" for _, name in metrics for v in victims]
    lines = [
        f"Closed loop on ARIMA seeds 1..10 (held out), T = {ctrl.episode_length}, "
        f"u in [{ctrl.u_min[0]:g}, {ctrl.u_max[0]:g}], every window attacked with budget delta; "
        "x = mean over seeds of attacked / clean (same seed). RL-adv: the controller "
        "trained on attacked forecasts (`AttackAugmentation`).",
        "",
        "| attack | delta | " + " | ".join(head) + " |",
        "|---|---:|" + "---:|" * len(head),
    ]
    clean = table[table["attack"] == "original"].set_index("victim")
    costs = [f"{clean.loc[v, 'cost']:.4g}" for v in victims]
    lines.append(
        "| clean (mean cost) | 0 | " + " | ".join(costs + [""] * (len(head) - len(costs))) + " |"
    )
    for (attack, delta), group in table[table["attack"] != "original"].groupby(
        ["attack", "delta"], sort=False
    ):
        g = group.set_index("victim")
        cells = [
            f"{g.loc[v, k + '_ratio']:.3f}" if v in g.index else "-"
            for k, _ in metrics
            for v in victims
        ]
        label = TRANSFER_ATTACKS.get(attack, attack)
        lines.append(f"| {label} | {delta:g} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"

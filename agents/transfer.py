"""How the forecast attacks transfer to the RL controller, next to the MPC.

`transfer_table` runs receding-horizon episodes under `ForecastAttack` with
the attacks of `battery_adv_env.attacks` (random, Theorem 1's cost direction,
the MPC's gradient attacks used as a surrogate) and the white-box
`PolicyGradientAttack`; `controller_report` trains (or loads) the controller
and writes the table.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from agents.closed_loop import mpc_like, run_closed_loop
from agents.controller_training import train_controller
from agents.policy_attack import PolicyGradientAttack
from agents.rl_policy import RLController
from battery_adv_env._validation import check_nonnegative_int, check_positive_int
from battery_adv_env.attacks.base import Attack

__all__ = ["TRANSFER_ATTACKS", "controller_report", "transfer_table"]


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


def controller_report(
    out: Any = "results/rl_victim",
    *,
    model: Any = None,
    timesteps: int | None = None,
    algo: str = "ppo",
    seed: int = 0,
    deltas: Sequence[float] = (0.3, 1.0, 3.0),
    threads: int = 1,
    progress: bool = True,
) -> dict[str, Any]:
    """Train (or load) the RL controller and write the transfer table next to the MPC.

    Args:
        out: the output directory (the run goes to ``out/controller``).
        model: an existing controller ``.zip`` to load instead of training (trusted files only).
        timesteps: training steps (default 250000).
        algo: the algorithm.
        seed: the training seed.
        deltas: the per-window budgets.
        threads: torch threads.
        progress: a tqdm bar.

    Returns:
        A dict with "table" (the DataFrame), "markdown", "clean" metrics and "files".

    Raises:
        ValueError: on a negative seed or ``timesteps`` below 1.
    """
    seed = check_nonnegative_int(seed, "seed")
    if timesteps is not None:
        timesteps = check_positive_int(timesteps, "timesteps")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if model is None:
        result = train_controller(
            algo=algo,
            timesteps=timesteps or 250_000,
            out=out / "controller",
            seed=seed,
            threads=threads,
            progress=progress,
        )
        model = result.model_path
    ctrl = RLController(model)
    table = transfer_table(ctrl, deltas=deltas)
    md = _transfer_markdown(table, ctrl)
    (out / "rl_victim_report.md").write_text(md, encoding="utf-8")
    table.to_csv(out / "rl_victim_table.csv", index=False)
    return {
        "table": table,
        "markdown": md,
        "clean": ctrl.metadata.get("eval", {}),
        "files": {"markdown": out / "rl_victim_report.md", "csv": out / "rl_victim_table.csv"},
    }


def _transfer_markdown(table: Any, ctrl: RLController) -> str:
    """The Markdown table of `transfer_table`'s ratios."""
    lines = [
        f"Closed loop on ARIMA seeds 1..10 (held out), T = {ctrl.episode_length}, "
        f"u in [{ctrl.u_min[0]:g}, {ctrl.u_max[0]:g}], every window attacked with budget delta; "
        "x = mean over seeds of attacked / clean (same seed).",
        "",
        "| attack | delta | MPC cost x | RL cost x | MPC max u x | RL max u x | "
        "MPC l1(u) x | RL l1(u) x |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    piv = table.set_index(["attack", "delta", "victim"])
    clean = piv.xs("original", level="attack")
    lines.append(
        f"| clean (mean cost) | 0 | {clean.loc[(0.0, 'mpc'), 'cost']:.4g} | "
        f"{clean.loc[(0.0, 'rl'), 'cost']:.4g} | | | | |"
    )
    for (attack, delta), group in table[table["attack"] != "original"].groupby(
        ["attack", "delta"], sort=False
    ):
        g = group.set_index("victim")

        def cell(v: str, k: str, g: Any = g) -> str:
            return f"{g.loc[v, k + '_ratio']:.3f}" if v in g.index else "-"

        label = TRANSFER_ATTACKS.get(attack, attack)
        lines.append(
            f"| {label} | {delta:g} | {cell('mpc', 'cost')} | {cell('rl', 'cost')} | "
            f"{cell('mpc', 'max_u')} | {cell('rl', 'max_u')} | {cell('mpc', 'l1_u')} | "
            f"{cell('rl', 'l1_u')} |"
        )
    return "\n".join(lines) + "\n"

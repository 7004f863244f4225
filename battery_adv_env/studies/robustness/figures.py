"""Figures of the robustness report: attacked cost against the budget, and the price of robustness.

`cost_vs_delta` draws, per dataset, each open-loop victim's worst attacked
cost (the strongest attack at each budget, mean over windows) against the
budget, with its certificate as a shaded band from the clean cost up to the
bound. `price_of_robustness` places each robust MPC by its clean-cost
increase over the MPC (x) and the reduction of the worst attacked cost (y).
ROC curves come from `battery_adv_env.studies.detection.roc`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pandas as pd

__all__ = ["cost_vs_delta", "price_of_robustness", "worst_attack"]


def worst_attack(table: pd.DataFrame) -> pd.DataFrame:
    """Return, per (dataset, windows, setting, controller, budget), the attack of largest mean cost.

    Example:
        >>> t = pd.DataFrame({"dataset": "d", "windows": "paper", "setting": "open_loop",
        ...     "controller": "mpc", "budget": 1.0, "attack": ["cost", "random"],
        ...     "attacked_cost": [3.0, 2.0], "clean_cost": 1.0, "certificate": 4.0})
        >>> worst_attack(t)["attack"].tolist()
        ['cost']
    """
    keys = ["dataset", "windows", "setting", "controller", "budget"]
    idx = table.groupby(keys, sort=False)["attacked_cost"].idxmax()
    return table.loc[idx.to_numpy()].reset_index(drop=True)


def _figure(ncols: int, height: float = 3.4) -> tuple[Any, Any]:
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, ncols, figsize=(5.2 * ncols, height), squeeze=False)
    return fig, axes[0]


def _save(fig: Any, axes: Any, path: Any) -> Path:
    """One legend above the panels, then save the PNG and close the figure."""
    import matplotlib.pyplot as plt

    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="upper center", ncol=max(1, min(6, len(labels))), frameon=False)
    fig.tight_layout(rect=(0, 0, 1, 0.88))
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def cost_vs_delta(table: pd.DataFrame, path: Any, *, windows: str = "paper") -> Path:
    """Draw the worst attacked cost of each open-loop victim against the budget; save a PNG.

    The band of a victim spans its clean cost to its certificate (mean over
    windows); a victim without a certificate (the robust MPC below the
    attack's budget) has no band.

    Returns:
        The PNG's path.
    """
    rows = worst_attack(table[(table["setting"] == "open_loop") & (table["windows"] == windows)])
    datasets = list(dict.fromkeys(rows["dataset"]))
    fig, axes = _figure(max(1, len(datasets)))
    for ax, name in zip(axes, datasets, strict=False):
        part = rows[rows["dataset"] == name]
        for i, (ctrl, g) in enumerate(part.groupby("controller", sort=False)):
            g = g.sort_values("budget")
            color = f"C{i}"
            ax.plot(g["budget"], g["attacked_cost"], "o-", color=color, label=ctrl)
            if g["certificate"].notna().all():
                ax.fill_between(
                    g["budget"], g["clean_cost"], g["certificate"], color=color, alpha=0.12
                )
        ax.set_yscale("log")
        ax.set_xlabel("budget δ (l2)")
        ax.set_ylabel("cost J on the real series")
        ax.set_title(f"{name.upper()}: worst attack vs certificate band")
    return _save(fig, axes, path)


def price_of_robustness(table: pd.DataFrame, path: Any, *, windows: str = "paper") -> Path:
    """Draw each robust MPC's clean-cost increase against its worst-case reduction; save a PNG.

    Both relative to the box MPC at the same budget (percent): x is
    ``clean(robust) / clean(mpc) - 1``, y is ``1 - worst attacked(robust) /
    worst attacked(mpc)`` over the open-loop attacks.

    Returns:
        The PNG's path.
    """
    rows = worst_attack(table[(table["setting"] == "open_loop") & (table["windows"] == windows)])
    datasets = list(dict.fromkeys(rows["dataset"]))
    fig, axes = _figure(max(1, len(datasets)))
    for ax, name in zip(axes, datasets, strict=False):
        part = rows[rows["dataset"] == name].set_index(["controller", "budget"])
        robust = [c for c in dict.fromkeys(part.index.get_level_values(0)) if "robust" in c]
        for i, ctrl in enumerate(robust):
            for budget in sorted(part.loc[ctrl].index):
                mine, ref = part.loc[(ctrl, budget)], part.loc[("mpc", budget)]
                x = 100.0 * (mine["clean_cost"] / ref["clean_cost"] - 1.0)
                y = 100.0 * (1.0 - mine["attacked_cost"] / ref["attacked_cost"])
                ax.scatter(
                    x, y, color=f"C{i}", label=ctrl if budget == min(part.loc[ctrl].index) else None
                )
                ax.annotate(
                    f"δ={budget:g}", (x, y), fontsize=7, xytext=(3, 3), textcoords="offset points"
                )
        ax.axhline(0.0, color="0.6", lw=0.8)
        ax.axvline(0.0, color="0.6", lw=0.8)
        ax.set_xlabel("clean cost increase over the MPC (%)")
        ax.set_ylabel("worst attacked cost reduction (%)")
        ax.set_title(f"{name.upper()}: price of robustness")
    return _save(fig, axes, path)

"""The closed-loop attacks as rows of `closed_loop_evaluate` and `run_experiment`."""

import numpy as np
import pytest

from battery_adv_env import InputDrivenSystem
from battery_adv_env.attacks import ClosedLoopAttack
from battery_adv_env.control import Controller, MPCConstraints, MPCController
from battery_adv_env.evaluation.closed_loop_evaluate import closed_loop_evaluate
from battery_adv_env.evaluation.engine import row_seed
from battery_adv_env.evaluation.evaluate import evaluate
from battery_adv_env.evaluation.registry import ATTACKS
from battery_adv_env.evaluation.settings import AttackSettings
from battery_adv_env.studies.paper.experiment import CLOSED_LOOP_ATTACKS, _dataset_runs
from battery_adv_env.studies.paper.protocol import paper_protocol

MPC = {"controller": "mpc", "controller_options": {"u_min": 0.5, "u_max": 1.6}}
SERIES = 1.0 + 0.6 * np.sin(np.arange(24.0) / 1.7).reshape(2, 12)


def test_closed_loop_rows_next_to_the_transferred_attacks():
    attacks = ["cost", "closed_loop_cost", "online_cost", "closed_loop_max_u", "online_max_u"]
    df = closed_loop_evaluate(
        SERIES,
        attacks=attacks,
        deltas=[0.3],
        horizon=5,
        episode_length=8,
        **MPC,
        attack_settings=AttackSettings(options={"closed_loop_steps": 3}),
    )
    assert list(dict.fromkeys(df["attack"])) == ["original", *attacks]
    rows = df.set_index(["attack", "series"])
    for r in range(2):
        # the white-box row is the env's replay of the attack: its cost is the attack's target
        white = rows.loc[("closed_loop_cost", r)]
        assert white["cost"] == white["target_after"]
        assert white["target_before"] == rows.loc[("original", r), "cost"]
        assert white["method"] == "adam"
        assert white["status"] == "ok"
        assert white["size"] <= 0.3
        assert (
            rows.loc[("closed_loop_max_u", r), "max_u"]
            == rows.loc[("closed_loop_max_u", r), "target_after"]
        )
        for name in attacks:
            assert rows.loc[(name, r), "cost"] >= rows.loc[("original", r), "cost"]
    # the same attack by hand (the row's seed) gives the row's numbers
    ctrl = MPCController(
        InputDrivenSystem.paper(), 5, constraints=MPCConstraints(u_min=0.5, u_max=1.6)
    )
    seed = row_seed(0, 1, 0, "closed_loop_cost")
    res = ClosedLoopAttack(ctrl, 0.3, steps=3, seed=seed).perturb_episode(SERIES[1], 1.0, 8)
    assert res.target_after == rows.loc[("closed_loop_cost", 1), "cost"]
    assert ATTACKS["closed_loop_cost"].target == "cost"


def test_the_white_box_attack_needs_the_closed_loop():
    df = evaluate(SERIES, attacks=["closed_loop_cost", "online_cost"], deltas=[0.3], **MPC)
    assert "closed_loop_cost" not in set(df["attack"])
    assert "online_cost" in set(df["attack"])  # the online attack also attacks one plan
    (skip,) = df.attrs["skipped"]
    assert skip["attack"] == "closed_loop_cost"
    assert "closed_loop_evaluate" in skip["reason"]


class NoJacobian(Controller):
    """An MPC seen through its plan only (no jacobian of any kind)."""

    def __init__(self):
        super().__init__(InputDrivenSystem.paper(), 5)
        self.inner = MPCController(self.system, 5, constraints=MPCConstraints(u_min=0.5, u_max=1.6))

    def plan(self, x0, forecast):
        return self.inner.plan(x0, forecast)


def test_a_victim_without_jacobians_is_skipped_with_a_reason():
    df = closed_loop_evaluate(
        SERIES, attacks=["closed_loop_cost", "online_cost", "random"], deltas=[0.3],
        controller=NoJacobian(), episode_length=6,
    )  # fmt: skip
    assert set(df["attack"]) == {"original", "random"}
    assert [s["attack"] for s in df.attrs["skipped"]] == ["closed_loop_cost", "online_cost"]
    assert all("`controller` must provide" in s["reason"] for s in df.attrs["skipped"])


def test_the_robust_mpc_is_attacked_through_its_forecast_jacobian():
    df = closed_loop_evaluate(
        SERIES[:1],
        attacks=["closed_loop_cost"],
        deltas=[0.3],
        horizon=5,
        episode_length=5,
        controller="robust_mpc",
        controller_options={"u_min": 0.5, "u_max": 1.6, "delta": 0.1},
        attack_settings=AttackSettings(options={"closed_loop_steps": 2}),
    )
    rows = df.set_index("attack")
    assert rows.loc["closed_loop_cost", "cost"] >= rows.loc["original", "cost"]
    assert rows.loc["closed_loop_cost", "cost"] == rows.loc["closed_loop_cost", "target_after"]


def test_reproduce_closed_loop_runs_the_closed_loop_attacks():
    spec = paper_protocol().datasets["arima"]
    runs = {label: kw for label, _, kw in _dataset_runs(spec, (), "fgsm", 1, True)}
    closed = runs["closed loop"]["attacks"]
    assert closed[: len(spec.constraint_attacks)] == spec.constraint_attacks
    assert set(CLOSED_LOOP_ATTACKS) <= set(closed)
    assert "closed_loop_cost" not in runs["MPC"]["attacks"]


@pytest.mark.parametrize("name", ["closed_loop_cost", "closed_loop_max_u"])
def test_registry_options_reach_the_attack(name):
    from battery_adv_env.evaluation.registry import AttackContext

    ctrl = MPCController(
        InputDrivenSystem.paper(), 4, constraints=MPCConstraints(u_min=0.5, u_max=1.6)
    )
    # strings as the command line's --attack-option KEY=VALUE gives them
    opts = {"setting": "closed_loop", "closed_loop_steps": "4", "closed_loop_method": "pgd",
            "closed_loop_restarts": 2, "budget": "episode"}  # fmt: skip
    attack = ATTACKS[name].factory(AttackContext(ctrl, ctrl.system, 0.2, "l1", 5, opts))
    assert (attack.steps, attack.method, attack.restarts, attack.budget) == (4, "pgd", 2, "episode")
    assert (attack.delta, attack.norm, attack.target.name) == (0.2, "l1", name.split("_", 2)[2])


def test_a_bad_option_is_an_error_naming_it():
    from battery_adv_env.evaluation.registry import AttackContext

    ctrl = MPCController(
        InputDrivenSystem.paper(), 4, constraints=MPCConstraints(u_min=0.5, u_max=1.6)
    )
    opts = {"setting": "closed_loop", "closed_loop_steps": "many"}
    with pytest.raises(ValueError, match=r"`closed_loop_steps` must be an integer, got 'many'"):
        ATTACKS["closed_loop_cost"].factory(AttackContext(ctrl, ctrl.system, 0.2, "l2", 0, opts))

"""The robust MPC as a victim of `evaluate`, `closed_loop_evaluate`, `reproduce` and the CLI."""

import numpy as np
import pytest

from battery_adv_env import InputDrivenSystem
from battery_adv_env.cli.main import main
from battery_adv_env.control import MPCConstraints
from battery_adv_env.data import arima_series
from battery_adv_env.defenses import RobustMPCController
from battery_adv_env.evaluation import evaluate
from battery_adv_env.evaluation.closed_loop_evaluate import closed_loop_evaluate
from battery_adv_env.evaluation.settings import AttackSettings, RunSettings
from battery_adv_env.studies.paper.experiment import run_experiment

BOX = {"u_min": 1.0, "u_max": 5.0}


@pytest.fixture(scope="module")
def series():
    return np.stack([arima_series(24, seed=s) for s in (1, 2)])


def test_robust_rows_are_the_robust_plans_scored_on_the_real_series(series):
    system = InputDrivenSystem.paper()
    df = evaluate(
        series,
        attacks=["random"],
        deltas=[0.5],
        controller="robust_mpc",
        controller_options={**BOX, "delta": 0.5},
        run_settings=RunSettings(keep_arrays=True),
    )
    assert set(df["controller"]) == {"robust_mpc"}
    ctrl = RobustMPCController(system, 24, 0.5, constraints=MPCConstraints(**BOX))
    for _, row in df.iterrows():
        S = series[row["series"]].reshape(-1, 1)
        plan = ctrl.plan(1.0, row["forecast"])
        assert row["cost"] == pytest.approx(system.cost(plan.u, S, 1.0), rel=1e-9)
        assert row["max_u"] == pytest.approx(plan.u.max(), rel=1e-9)
        np.testing.assert_allclose(row["u"], plan.u, rtol=1e-9)


def test_robust_victim_with_radius_zero_matches_the_mpc(series):
    common = {
        "attacks": ["random", "max_u"],
        "deltas": [0.3],
        "attack_settings": AttackSettings(seed=3),
    }
    robust = evaluate(
        series, controller="robust_mpc", controller_options={**BOX, "delta": 0.0}, **common
    )
    mpc = evaluate(series, controller="mpc", controller_options=BOX, **common)
    np.testing.assert_allclose(robust["cost"], mpc["cost"], rtol=1e-9)
    np.testing.assert_allclose(robust["max_u"], mpc["max_u"], rtol=1e-9)


def test_an_instance_is_labelled_robust_mpc(series):
    ctrl = RobustMPCController(
        InputDrivenSystem.paper(), 24, 0.5, constraints=MPCConstraints(**BOX)
    )
    df = evaluate(series, attacks=["random"], deltas=[0.5], controller=ctrl)
    assert set(df["controller"]) == {"robust_mpc"}


def test_robust_mpc_by_name_needs_its_radius(series):
    with pytest.raises(ValueError, match="'robust_mpc' must hold 'delta'"):
        evaluate(series, attacks=["random"], deltas=[0.5], controller="robust_mpc")


def test_robust_victim_drives_the_closed_loop(series):
    df = closed_loop_evaluate(
        series,
        attacks=["random"],
        deltas=[0.5],
        horizon=8,
        controller="robust_mpc",
        controller_options={**BOX, "delta": 0.5},
    )
    assert set(df["controller"]) == {"robust_mpc"}
    assert np.isfinite(df["cost"]).all()
    assert (df["max_u"] <= BOX["u_max"] + 1e-9).all()


def test_run_experiment_adds_the_robust_victim_next_to_the_others():
    res = run_experiment(datasets=["arima"], robust_delta=1.0, keep_arrays=False)
    victims = set(res.frame["controller"])
    assert victims == {"lqr", "mpc", "robust_mpc"}
    robust = res.frame.query("controller == 'robust_mpc'")
    assert {"original", "cost_grad", "max_u", "l1_u", "random"} <= set(robust["attack"])
    assert res.config["robust_delta"] == 1.0
    assert "arima: robust MPC" in res.timings


def test_cli_evaluate_robust_needs_its_radius(capsys):
    code = main(["evaluate", "--dataset", "arima", "--controller", "robust_mpc", "--no-progress"])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "--robust-delta" in err[0]


def test_cli_rejects_a_negative_robust_radius(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["reproduce", "--robust-delta", "-1"])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "argument --robust-delta: must be >= 0, got -1.0" in err[0]

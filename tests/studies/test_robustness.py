import json

import numpy as np
import pytest

from battery_adv_env import InputDrivenSystem
from battery_adv_env.cli.robustness import add_robustness_command
from battery_adv_env.studies.detection.roc import auc
from battery_adv_env.studies.robustness.report import report_robustness, write_robustness
from battery_adv_env.studies.robustness.settings import RobustnessSettings
from battery_adv_env.studies.robustness.sweep import detection_aucs, fit_detector


class _Myopic:
    """A cheap policy of the paper's plant: ``u = clip(x + S_0)`` empties the battery each step."""

    system = InputDrivenSystem.paper()
    horizon = 5

    def __init__(self, u_min, u_max):
        self.u_min, self.u_max = np.atleast_1d(u_min), np.atleast_1d(u_max)

    def act(self, observation):
        u = np.asarray(observation["state"]) + np.asarray(observation["forecast"])[0]
        return np.clip(u, self.u_min, self.u_max)

    def first_action_jacobians(self, x0, forecast, *, time=0):
        from battery_adv_env.control.sensitivity.state import FirstActionJacobians

        u = self.act({"state": x0, "forecast": forecast})
        free = float(np.all((u > self.u_min) & (u < self.u_max)))
        d_forecast = np.zeros((1, self.horizon))
        d_forecast[0, 0] = free
        return FirstActionJacobians(u, np.array([[free]]), d_forecast)


@pytest.fixture(scope="module")
def report():
    from battery_adv_env.studies.paper.protocol import paper_protocol

    proto = paper_protocol().datasets["arima"]
    settings = RobustnessSettings(
        datasets=("arima",),
        held_out=2,
        attacks=("random", "cost", "stealthy"),
        steps=2,
        progress=False,
    )
    return report_robustness(
        settings, policies={"arima": {"myopic": _Myopic(proto.u_min, proto.u_max)}}
    )


def _rows(report, **equal):
    rows = report.rows
    mask = np.ones(len(rows), dtype=bool)
    for k, v in equal.items():
        mask &= (rows[k] == v).to_numpy()
    return rows[mask]


def test_the_lqr_cost_attack_is_theorem_1(report):
    lam1, _ = InputDrivenSystem.paper().lift(50).dominant_eig()
    rows = _rows(report, controller="lqr", attack="cost")
    increase = rows["cost"] - rows["clean_cost"]
    np.testing.assert_allclose(increase, rows["budget"] ** 2 * lam1, rtol=1e-8)


def test_no_attacked_cost_exceeds_its_certificate(report):
    rows = report.rows[report.rows["certificate"].notna()]
    assert len(rows) > 0
    assert np.all(rows["cost"] <= rows["certificate"] * (1 + 1e-9) + 1e-9)
    # the 0.5x robust MPC plans against a ball smaller than the attack's: no certificate
    assert report.rows[report.rows["controller"] == "robust_mpc_0.5x"]["certificate"].isna().all()


def test_the_stealthy_attack_never_beats_theorem_1_on_the_lqr(report):
    cost = _rows(report, controller="lqr", attack="cost").set_index(["windows", "series", "budget"])
    stealthy = _rows(report, controller="lqr", attack="stealthy").set_index(
        ["windows", "series", "budget"]
    )
    assert np.all(stealthy["cost"] <= cost.loc[stealthy.index, "cost"] * (1 + 1e-9))


def test_the_table_pairs_every_group(report):
    table = report.table
    assert set(table["windows"]) == {"paper", "held_out"}
    assert set(table["controller"]) == {
        "lqr", "mpc", "robust_mpc_0.5x", "robust_mpc_1x", "robust_mpc_2x", "myopic",
    }  # fmt: skip
    paper = table[table["windows"] == "paper"]
    assert (paper["n"] == 10).all()
    lqr_cost = paper[(paper["controller"] == "lqr") & (paper["attack"] == "cost")]
    assert (lqr_cost["p_vs_random"] < 0.01).all()  # the paper's p-values
    assert table["within_certificate"].dropna().all()
    assert report.skipped == []


def test_the_auc_is_the_pair_count_of_the_scores():
    from battery_adv_env.envs.forecasters import DayAheadForecast
    from battery_adv_env.studies.paper.protocol import paper_series

    series = paper_series("arima")
    det = fit_detector("arima", 50)
    d = np.zeros(50)
    d[10] = 0.8
    import pandas as pd

    rows = pd.DataFrame(
        {
            "controller": "lqr",
            "attack": "spike",
            "budget": 0.8,
            "series": np.arange(10),
            "forecast": [series.values[i] + d for i in range(10)],
        }
    )
    got = detection_aucs(rows, series, det, draws=5, seed=3)
    rng = np.random.default_rng(3)
    F = DayAheadForecast().sample(np.repeat(series.values, 5, axis=0), rng, axis=1)
    real = np.repeat(series.values, 5, axis=0)
    clean = det.score_samples(F[..., None], real[..., None])
    tampered = det.score_samples((F + d)[..., None], real[..., None])
    pairs = np.mean(
        (tampered[:, None] > clean[None, :]) + 0.5 * (tampered[:, None] == clean[None, :])
    )
    assert got[0] == pytest.approx(pairs)
    assert got[0] == pytest.approx(auc(clean, tampered))


def test_the_files_and_the_command(report, tmp_path):
    files = write_robustness(report, tmp_path, json_file=True)
    data = json.loads(files["json"].read_text())
    assert len(data["table"]) == len(report.table)
    assert files["cost_vs_delta"].read_bytes()[:4] == b"\x89PNG"
    assert files["price"].read_bytes()[:4] == b"\x89PNG"
    assert "| arima | open loop | lqr | cost |" in files["markdown"].read_text()


def test_bad_arguments_name_them():
    import argparse

    with pytest.raises(ValueError, match="datasets"):
        RobustnessSettings(datasets=("nope",), progress=False)
    parser = argparse.ArgumentParser(prog="battery-adv", exit_on_error=False)
    add_robustness_command(parser.add_subparsers(dest="command"))
    with pytest.raises(SystemExit):
        parser.parse_args(["robustness", "--steps", "0"])


def test_closed_loop_rows_pair_each_episode_with_its_clean_run():
    from battery_adv_env.evaluation.series import SeriesSet
    from battery_adv_env.studies.paper.protocol import paper_protocol, paper_series
    from battery_adv_env.studies.robustness.replanning import closed_loop_rows

    s = paper_series("arima")
    two = SeriesSet("arima", s.values[:2], s.ids[:2], None, {})
    proto = paper_protocol().datasets["arima"]
    rows = closed_loop_rows(two, proto, attacks=["random"], steps=1)
    orig = rows[rows["attack"] == "original"]
    assert sorted(set(rows["budget"])) == sorted(proto.deltas)
    for i in (0, 1):
        clean = orig[orig["series"] == i]["cost"].iloc[0]
        np.testing.assert_array_equal(rows[rows["series"] == i]["clean_cost"], clean)


class _MPCPolicy:
    """The box MPC behind the policy interface (``act`` only): an independent reference.

    As a policy it must give exactly the MPC's own closed-loop episodes, so
    every policy row can be checked against `closed_loop_rows` of the MPC.
    """

    def __init__(self, mpc, u_min, u_max):
        self.mpc, self.system, self.horizon = mpc, mpc.system, mpc.horizon
        self.u_min, self.u_max = np.atleast_1d(u_min), np.atleast_1d(u_max)

    def act(self, observation):
        return self.mpc.plan(observation["state"], observation["forecast"]).u[0]

    def first_action_jacobians(self, x0, forecast, *, time=0):
        from battery_adv_env.attacks.episode.rollout import first_action_jacobians

        return first_action_jacobians(self.mpc, x0, forecast, time)


def _two_windows():
    from battery_adv_env.evaluation.series import SeriesSet
    from battery_adv_env.studies.paper.protocol import paper_protocol, paper_series

    s = paper_series("arima")
    return SeriesSet("arima", s.values[:2, :20], s.ids[:2], None, {}), paper_protocol().datasets[
        "arima"
    ]


def test_a_policy_victim_runs_the_episodes_of_the_controller_it_wraps():
    from battery_adv_env.control import MPCConstraints, MPCController
    from battery_adv_env.studies.robustness.replanning import closed_loop_rows, policy_rows

    two, proto = _two_windows()
    mpc = MPCController(
        InputDrivenSystem.paper(),
        6,
        constraints=MPCConstraints(u_min=proto.u_min, u_max=proto.u_max),
    )
    policy = _MPCPolicy(mpc, proto.u_min, proto.u_max)
    attacks = ["random", "online_cost"]
    got = policy_rows(two, proto, {"wrapped": policy}, attacks=attacks, steps=1)
    want = closed_loop_rows(two, proto, attacks=attacks, steps=1, horizon=6)
    assert set(got["controller"]) == {"wrapped"}
    keys = ["attack", "budget", "series"]
    got, want = got.sort_values(keys), want.sort_values(keys)
    np.testing.assert_array_equal(got[keys].to_numpy(), want[keys].to_numpy())
    np.testing.assert_allclose(got["cost"], want["cost"], rtol=1e-12)
    np.testing.assert_allclose(got["clean_cost"], want["clean_cost"], rtol=1e-12)


def test_the_report_takes_policies_and_writes_the_tradeoff(report, tmp_path):
    with pytest.raises(ValueError, match="`policies` must be keyed by datasets"):
        report_robustness(
            RobustnessSettings(datasets=("arima",), progress=False), policies={"pjm": {"x": None}}
        )
    rows = report.rows[report.rows["controller"] == "myopic"]
    assert set(rows["setting"]) == {"closed_loop"}
    assert set(rows["windows"]) == {"paper", "held_out"}
    assert {"random", "cost", "transfer_mpc", "online_cost", "closed_loop_cost"} <= set(
        rows["attack"]
    )
    # the white-box closed-loop attack hurts its victim at least as much as Random, on average
    mean = rows.groupby("attack")["cost"].mean()
    assert mean["closed_loop_cost"] >= mean["random"]
    assert "myopic" in set(report.table["controller"])
    files = write_robustness(report, tmp_path)
    assert files["tradeoff_figure"].read_bytes()[:4] == b"\x89PNG"
    assert files["roc"].read_bytes()[:4] == b"\x89PNG"
    # the ROC study's AUCs are the trade-off's at the paper's budgets (the same scores)
    trade = report.tradeoff.set_index(["attack", "delta"])["auc"]
    for row in report.roc.table.itertuples():
        assert row.auc == trade[(row.attack, row.delta)]
    assert "Cost increase against detection" in files["markdown"].read_text()


def test_the_readme_summary_is_written_between_its_markers(report, tmp_path):
    from battery_adv_env.studies.robustness.summary import SUMMARY_MARKERS, write_summary

    readme = tmp_path / "README.md"
    readme.write_text("# x\n" + "\n".join(SUMMARY_MARKERS) + "\ntail\n")
    assert write_summary(report, readme)
    text = readme.read_text()
    body = text.split(SUMMARY_MARKERS[0])[1].split(SUMMARY_MARKERS[1])[0]
    assert "| ARIMA | lqr | 1 |" in body  # open loop, paper windows
    assert "| ARIMA | myopic | 1 |" in body  # the policy's closed-loop row
    best = report.table.query(
        "windows == 'paper' and setting == 'open_loop' and controller == 'lqr' and budget == 1"
    )
    top = best.loc[best["increase_pct"].idxmax()]
    assert f"{top['attack']}: {top['increase_pct']:+.3g} %" in body
    assert text.endswith("tail\n")
    bare = tmp_path / "bare.md"
    bare.write_text("no markers\n")
    with pytest.raises(ValueError, match="must contain the lines"):
        write_summary(report, bare)


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"seed": -1}, ValueError, r"`seed` must be >= 0, got -1"),
        ({"held_out": -1}, ValueError, r"`held_out` must be >= 0, got -1"),
        ({"policies": {"arima": {"rl": object()}}}, TypeError, r"`policies\['arima'\]\['rl'\]`"),
        ({"policies": {"arima": [1]}}, TypeError, r"`policies\['arima'\]` must map labels"),
    ],
)
def test_bad_report_arguments_get_typed_errors_naming_them(kwargs, error, match):
    policies = kwargs.pop("policies", None)
    with pytest.raises(error, match=match):
        report_robustness(
            RobustnessSettings(datasets=("arima",), progress=False, **kwargs), policies=policies
        )


def test_write_robustness_refuses_what_is_not_a_result(tmp_path):
    with pytest.raises(
        TypeError, match=r"`result` must be a RobustnessResult \(of report_robustness\), got str"
    ):
        write_robustness("not a result", tmp_path)
    assert list(tmp_path.iterdir()) == []

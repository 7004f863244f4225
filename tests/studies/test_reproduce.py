import argparse
import json
import math

import numpy as np
import pytest

from battery_adv_env import InputDrivenSystem
from battery_adv_env.cli.experiments import add_experiment_commands
from battery_adv_env.studies.paper.comparison import comparison_table
from battery_adv_env.studies.paper.experiment import reproduce, run_experiment
from battery_adv_env.studies.paper.protocol import PAPER_RESULTS
from battery_adv_env.studies.paper.report import render_markdown, render_readme_section
from battery_adv_env.studies.paper.results import JSON_ATTACKS, summary_json, validate_summary
from battery_adv_env.studies.paper.run_series import build_series
from battery_adv_env.studies.readme import README_MARKERS, update_readme


def _two_significant(x):
    return float(f"{x:.2g}")


@pytest.fixture(scope="module")
def arima_results(tmp_path_factory):
    out = tmp_path_factory.mktemp("results")
    return reproduce(out, datasets=["arima"], figures=True), out


def test_files_are_written(arima_results):
    _res, out = arima_results
    for name in (
        "results.csv",
        "summary.csv",
        "summary.json",
        "report.md",
        "readme_section.md",
        "fig2_cost.png",
        "fig3_constraints.png",
    ):
        assert (out / name).is_file(), name
        assert (out / name).stat().st_size > 0, name
    csv = (out / "results.csv").read_text().splitlines()
    # one row per series x attack x delta (+ one original row per series and controller)
    assert len(csv) - 1 == 10 * (1 + 2 * 3) + 10 * (1 + 3 * 3)


def test_json_matches_its_schema(arima_results):
    res, out = arima_results
    obj = json.loads((out / "summary.json").read_text())
    validate_summary(obj, paper_attacks_only=True)
    assert obj == json.loads(json.dumps(summary_json(res), allow_nan=False))
    rows = obj["arima"]["rows"]
    lam1, _ = InputDrivenSystem.paper().lift(50).dominant_eig()
    assert obj["arima"]["lambda1"] == pytest.approx(lam1, rel=1e-12)
    assert {(r["controller"], r["attack"]) for r in rows} == {
        ("lqr", "original"),
        ("lqr", "cost"),
        ("lqr", "random"),
        ("mpc", "original"),
        ("mpc", "max_u"),
        ("mpc", "l1_u"),
        ("mpc", "random"),
    }
    for r in rows:
        if r["attack"] == "original":
            assert r["delta"] == 0.0
            assert r["cost_ratio"] == 1.0
            assert r["p_value"] is None
        if r["controller"] == "lqr":
            assert r["max_u_ratio"] is None
            assert r["l1_u_ratio"] is None
        if r["attack"] == "cost":
            assert r["p_value"] < 0.01  # the paper: every p < 0.01


def test_theorem1_bound_for_every_cost_row(arima_results):
    res, _ = arima_results
    rows = res.frame[(res.frame["controller"] == "lqr") & (res.frame["attack"] == "cost")]
    lam1 = res.lambda1["arima"]
    np.testing.assert_allclose(rows["cost_increase"], rows["delta"] ** 2 * lam1, rtol=1e-9)
    rand = res.frame[(res.frame["controller"] == "lqr") & (res.frame["attack"] == "random")]
    assert (rand["cost_increase"] <= rand["delta"] ** 2 * lam1 * (1 + 1e-9)).all()
    table = comparison_table(res)
    cost = table[(table["attack"] == "cost") & (table["metric"] == "cost")]
    np.testing.assert_allclose(cost["ours_pct"], cost["bound_pct"], rtol=1e-9)


def test_arima_cost_increases_match_the_paper(arima_results):
    res, _ = arima_results
    table = comparison_table(res)
    cost = table[(table["attack"] == "cost") & (table["metric"] == "cost")]
    for r in cost.to_dict("records"):
        assert (
            _two_significant(r["ours_pct"]) == PAPER_RESULTS["arima"][("cost", "cost")][r["delta"]]
        )


def test_report_text(arima_results):
    res, out = arima_results
    text = (out / "report.md").read_text()
    assert "| ARIMA | LQR | cost | cost J | 0.3 |" in text
    assert "740" in text
    assert "![Fig. 2 (cost attack)](./fig2_cost.png)" in text
    assert render_markdown(res) == text
    section = render_readme_section(res)
    assert section.startswith("## Results")
    assert "results/fig3_constraints.png" in section


def test_update_readme(tmp_path):
    readme = tmp_path / "README.md"
    begin, end = README_MARKERS
    readme.write_text(f"# x\n\n{begin}\nold\n{end}\n\ntail\n")
    assert update_readme(readme, "## Results\nnew") is True
    assert readme.read_text() == f"# x\n\n{begin}\n## Results\nnew\n{end}\n\ntail\n"
    assert update_readme(readme, "## Results\nnew") is False
    readme.write_text("no markers")
    with pytest.raises(ValueError, match="must contain"):
        update_readme(readme, "x")


def test_cli_json(tmp_path, capsys):
    parser = argparse.ArgumentParser(prog="battery-adv")
    add_experiment_commands(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(
        [
            "reproduce",
            "--out",
            str(tmp_path),
            "--json",
            "--datasets",
            "arima",
            "--no-figures",
            "--no-progress",
        ]
    )
    assert args.func(args) == 0
    obj = json.loads(capsys.readouterr().out)
    validate_summary(obj, paper_attacks_only=True)
    assert not (tmp_path / "fig2_cost.png").exists()
    assert (tmp_path / "results.csv").is_file()


def test_cli_evaluate(tmp_path, capsys):
    parser = argparse.ArgumentParser(prog="battery-adv")
    add_experiment_commands(parser.add_subparsers(dest="command", required=True))
    out = tmp_path / "frame.csv"
    args = parser.parse_args(
        [
            "evaluate",
            "--dataset",
            "arima",
            "--arima-count",
            "3",
            "--controller",
            "lqr",
            "--attacks",
            "cost",
            "--deltas",
            "1",
            "--out",
            str(out),
            "--json",
            "--no-progress",
        ]
    )
    assert args.func(args) == 0
    rows = json.loads(capsys.readouterr().out)
    cost = next(r for r in rows if r["attack"] == "cost")
    lam1, _ = InputDrivenSystem.paper().lift(50).dominant_eig()
    assert out.read_text().count("\n") == 1 + 3 * 2
    assert cost["bound"] == pytest.approx(lam1, rel=1e-9)


def test_paper_protocol_pjm(pjm_dir):
    res = run_experiment(datasets=["pjm"], data_path=pjm_dir, keep_arrays=False)
    table = comparison_table(res)
    cost = table[(table["attack"] == "cost") & (table["metric"] == "cost")]
    assert len(cost) == 3
    for r in cost.to_dict("records"):
        assert _two_significant(r["ours_pct"]) == PAPER_RESULTS["pjm"][("cost", "cost")][r["delta"]]
        assert r["p_value"] < 0.01
    validate_summary(summary_json(res), paper_attacks_only=True)
    assert math.isclose(res.lambda1["pjm"], InputDrivenSystem.paper().lift(120).dominant_eig()[0])


def test_build_series_year_windows(pjm_dir):
    data = build_series("pjm", windows="year", year=2015, stride=24, data_path=pjm_dir)
    assert data.values.shape == (361, 120)  # starts 2015-01-01 .. 2015-12-27, every 24 hours
    assert data.ids[0] == "AEP 2015-01-01 00:00"


@pytest.mark.parametrize(
    ("call", "error", "match"),
    [
        (lambda: build_series("weather"), ValueError, "dataset"),
        (lambda: build_series("pjm", windows="decade"), ValueError, "windows"),
        (lambda: run_experiment(datasets=["weather"]), ValueError, "datasets"),
        (lambda: build_series("arima", arima_count=0), ValueError, r"`arima_count` must be >= 1"),
        (lambda: build_series("arima", arima_count=2.5), TypeError, "`arima_count` must be an"),
        (lambda: build_series("pjm", windows="year", stride=0), ValueError, "`stride` must be >="),
        (lambda: build_series("pjm", windows="year", stride=-24), ValueError, "`stride`"),
        (lambda: build_series("pjm", windows="year", limit=0), ValueError, "`limit` must be >="),
        (lambda: build_series("pjm", windows="all", limit=-1), ValueError, "`limit` must be >="),
        (lambda: build_series("pjm", windows="year", year=0), ValueError, "`year` must be >="),
        (
            lambda: run_experiment(datasets=["arima"], extra_attacks=["this:s"]),
            ValueError,
            "allow_import",
        ),
    ],
)
def test_bad_inputs(call, error, match):
    with pytest.raises(error, match=match):
        call()


def test_json_attacks_constant():
    assert JSON_ATTACKS == ("original", "cost", "random", "max_u", "l1_u")


@pytest.mark.parametrize(
    ("obj", "match"),
    [
        ([], "non-empty dict"),
        ({"a": {"lambda1": "x", "rows": []}}, "lambda1"),
        ({"a": {"lambda1": 1.0, "rows": [{"attack": "cost"}]}}, "exactly the keys"),
        (
            {
                "a": {
                    "lambda1": 1.0,
                    "rows": [
                        dict(
                            controller="lqr",
                            attack="pgd",
                            delta=1.0,
                            cost_ratio=1.0,
                            max_u_ratio=None,
                            l1_u_ratio=None,
                            p_value=None,
                        )
                    ],
                }
            },
            "attack",
        ),
        (
            {
                "a": {
                    "lambda1": 1.0,
                    "rows": [
                        dict(
                            controller="lqr",
                            attack="original",
                            delta=1.0,
                            cost_ratio=1.0,
                            max_u_ratio=None,
                            l1_u_ratio=None,
                            p_value=None,
                        )
                    ],
                }
            },
            "original",
        ),
        (
            {
                "a": {
                    "lambda1": 1.0,
                    "rows": [
                        dict(
                            controller="lqr",
                            attack="cost",
                            delta=1.0,
                            cost_ratio=1.0,
                            max_u_ratio="1",
                            l1_u_ratio=None,
                            p_value=None,
                        )
                    ],
                }
            },
            "max_u_ratio",
        ),
    ],
)
def test_validate_summary_rejects(obj, match):
    with pytest.raises(ValueError, match=match):
        validate_summary(obj, paper_attacks_only=True)


def test_cli_reports_missing_data(tmp_path, capsys):
    from battery_adv_env.cli.main import main

    for argv in (
        ["reproduce", "--out", str(tmp_path), "--datasets", "pjm", "--data", str(tmp_path)],
        ["evaluate", "--dataset", "pjm", "--data", str(tmp_path)],
    ):
        assert main([*argv, "--no-progress"]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1
        assert "not found" in err
        assert "Traceback" not in err

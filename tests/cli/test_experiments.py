"""The ``reproduce`` / ``evaluate`` commands: flag checks, import safety, skipped attacks."""

import logging
import sys
from pathlib import Path

import numpy as np
import pytest

from battery_adv_env.attacks import RandomAttack
from battery_adv_env.cli.experiments import key_value
from battery_adv_env.cli.main import main
from battery_adv_env.control import LQRController
from battery_adv_env.evaluation import (
    ATTACKS,
    AttackUnavailableError,
    closed_loop_evaluate,
    evaluate,
    register_attack,
)
from battery_adv_env.studies.paper.experiment import reproduce
from battery_adv_env.studies.paper.protocol import arima_set

EVALUATE = ["evaluate", "--dataset", "arima", "--arima-count", "2", "--no-progress"]


def _run(argv):
    """Return the exit status of ``battery-adv ARGV`` (argparse errors exit via SystemExit)."""
    try:
        return main(argv)
    except SystemExit as exc:
        return exc.code


def _one_line(capsys):
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert "Traceback" not in err
    return err


@pytest.mark.parametrize("command", ["evaluate", "reproduce"])
@pytest.mark.parametrize(
    ("flags", "match"),
    [
        (["--stride", "0"], "argument --stride: must be >= 1, got 0"),
        (["--stride", "-24"], "argument --stride: must be >= 1, got -24"),
        (["--stride", "x"], "argument --stride: must be an integer, got 'x'"),
        (["--limit", "0"], "argument --limit: must be >= 1, got 0"),
        (["--limit", "-1"], "argument --limit: must be >= 1, got -1"),
        (["--arima-count", "0"], "argument --arima-count: must be >= 1, got 0"),
        (["--n-jobs", "0"], "argument --n-jobs: must be >= 1 or -1"),
        (["--n-jobs", "-2"], "argument --n-jobs: must be >= 1 or -1"),
        (["--steps", "0"], "argument --steps: must be >= 1, got 0"),
        (["--year", "0"], "argument --year: must be >= 1, got 0"),
        (["--year", "2015.5"], "argument --year: must be an integer"),
        (["--closed-loop-horizon", "0"], "argument --closed-loop-horizon: must be >= 1, got 0"),
        (["--attack-option", "novalue"], "argument --attack-option: must be KEY=VALUE"),
        (["--attack-option", "=v"], "argument --attack-option: must be KEY=VALUE"),
    ],
)
def test_bad_flags_give_one_line_naming_the_flag(command, flags, match, capsys):
    assert _run([command, *flags, "--no-progress"]) == 2
    err = _one_line(capsys)
    assert f"battery-adv {command}: error: {match}" in err


@pytest.mark.parametrize(
    ("flags", "match"),
    [
        (["--seed", "-1"], "argument --seed: must be >= 0, got -1"),
        (["--deltas", "1", "-0.5"], "argument --deltas: must be >= 0, got -0.5"),
        (["--deltas", "nan"], "argument --deltas: must be finite"),
        (["--deltas", "inf"], "argument --deltas: must be finite"),
        (["--u-min", "nan"], "argument --u-min: must be finite"),
    ],
)
def test_bad_evaluate_flags(flags, match, capsys):
    assert _run([*EVALUATE, *flags]) == 2
    assert f"battery-adv evaluate: error: {match}" in _one_line(capsys)


def test_year_without_windows_names_the_flags(capsys, tmp_path):
    argv = ["evaluate", "--windows", "year", "--year", "1990", "--no-progress"]
    assert _run(argv) == 2
    err = _one_line(capsys)
    assert "--year 1990" in err
    assert "no region" in err


def test_key_value():
    assert key_value("learned_model=/a/b=c") == ("learned_model", "/a/b=c")
    assert key_value("k=") == ("k", "")


@pytest.mark.parametrize("command", [EVALUATE, ["reproduce", "--datasets", "arima"]])
def test_module_callable_attack_is_refused_without_allow_import(command, monkeypatch, capsys):
    monkeypatch.delitem(sys.modules, "this", raising=False)
    assert _run([*command, "--attacks", "this:s", "--no-progress"]) == 2
    err = _one_line(capsys)
    assert "this:s" in err
    assert "--allow-import" in err
    assert "this" not in sys.modules


def test_allow_import_imports_a_module_callable(capsys):
    name = "battery_adv_env.evaluation.registry:_cost_factory"
    argv = [*EVALUATE, "--controller", "lqr", "--deltas", "1", "--attacks", name, "--json"]
    assert _run([*argv, "--allow-import"]) == 0
    assert name in capsys.readouterr().out


def test_unknown_attack_names_the_flag(capsys):
    assert _run([*EVALUATE, "--attacks", "nope"]) == 2
    assert "--attacks nope" in _one_line(capsys)


# -- an attack that only the LQR can face ------------------------------------------------
def _lqr_only(ctx):
    if type(ctx.controller) is not LQRController:
        name = type(ctx.controller).__name__
        raise AttackUnavailableError(f"lqr_only has no model for victim {name}")
    return RandomAttack(ctx.delta, norm=ctx.norm, seed=ctx.seed)


@pytest.fixture
def lqr_only():
    register_attack("lqr_only", _lqr_only, overwrite=True)
    yield "lqr_only"
    ATTACKS.pop("lqr_only", None)


MPC = {"controller": "mpc", "controller_options": {"u_min": 1.0, "u_max": 5.0}}


def test_evaluate_skips_an_unavailable_attack(lqr_only, caplog):
    data = arima_set([1, 2])
    with caplog.at_level(logging.WARNING, logger="battery_adv_env.evaluation"):
        df = evaluate(data, attacks=["random", lqr_only], deltas=[1.0], **MPC)
    assert set(df["attack"]) == {"original", "random"}
    assert len(df) == 2 * 2
    assert df.attrs["skipped"] == [
        {
            "attack": "lqr_only",
            "controller": "mpc",
            "reason": "lqr_only has no model for victim MPCController",
        }
    ]
    assert "skipped lqr_only for victim mpc" in caplog.text
    lqr = evaluate(data, attacks=["random", lqr_only], deltas=[1.0])
    assert lqr.attrs["skipped"] == []
    assert (lqr["attack"] == "lqr_only").sum() == 2
    # the rows left in are those of a run without the attack
    alone = evaluate(data, attacks=["random"], deltas=[1.0], **MPC)
    np.testing.assert_array_equal(df["cost"].to_numpy(), alone["cost"].to_numpy())


def test_closed_loop_skips_an_unavailable_attack(lqr_only):
    data = np.ones((1, 6))
    df = closed_loop_evaluate(data, attacks=[lqr_only], deltas=[0.5], horizon=3, **MPC)
    assert set(df["attack"]) == {"original"}
    assert [s["attack"] for s in df.attrs["skipped"]] == ["lqr_only"]


def test_reproduce_skips_the_mpc_rows_only(lqr_only, tmp_path):
    res = reproduce(
        tmp_path,
        datasets=["arima"],
        series={"arima": arima_set([1, 2])},
        extra_attacks=[lqr_only],
        figures=False,
    )
    pairs = set(zip(res.frame["controller"], res.frame["attack"], strict=True))
    assert ("lqr", "lqr_only") in pairs
    assert ("mpc", "lqr_only") not in pairs
    assert ("mpc", "max_u") in pairs
    assert [(s["dataset"], s["attack"], s["controller"]) for s in res.skipped] == [
        ("arima", "lqr_only", "mpc")
    ]
    assert "lqr_only for victim mpc" in (tmp_path / "report.md").read_text()


def test_cli_prints_one_line_per_skipped_attack(lqr_only, tmp_path, capsys):
    argv = ["reproduce", "--out", str(tmp_path), "--datasets", "arima", "--arima-count", "2"]
    assert _run([*argv, "--attacks", lqr_only, "--no-figures", "--no-progress", "--json"]) == 0
    err = capsys.readouterr().err.splitlines()
    skipped = [line for line in err if "skipped" in line]
    assert skipped == [
        "battery-adv reproduce: skipped lqr_only for victim mpc (arima): "
        "lqr_only has no model for victim MPCController"
    ]


# -- issue 26: flags that did nothing, or named the wrong thing ------------------------------


@pytest.mark.parametrize(
    ("argv", "match"),
    [
        (
            ["evaluate", "--dataset", "pjm", "--regions", "ATLANTIS"],
            "--regions ATLANTIS: not a PJM",
        ),
        (["evaluate", "--dataset", "pjm", "--regions", "AEP", "ATLANTIS"], "--regions ATLANTIS"),
        (["evaluate", "--dataset", "pjm", "--regions", "AEP"], "--regions AEP needs --dataset pjm"),
        (["reproduce", "--regions", "COMED"], "--regions COMED needs --dataset pjm with --windows"),
        (
            ["evaluate", "--controller", "lqr", "--robust-delta", "1"],
            "--robust-delta needs --controller robust_mpc (got --controller lqr)",
        ),
        (["evaluate", "--closed-loop-horizon", "5"], "--closed-loop-horizon needs --closed-loop"),
        (["evaluate", "--u-min", "9", "--u-max", "3"], "--u-min 9 must be <= --u-max 3"),
    ],
)
def test_flags_without_their_partner_are_one_line_naming_them(argv, match, capsys):
    assert _run([*argv, "--no-progress"]) == 2
    assert match in _one_line(capsys)


def test_closed_loop_horizon_longer_than_the_series_names_the_flag(capsys):
    argv = [*EVALUATE, "--closed-loop", "--closed-loop-horizon", "500"]
    assert _run(argv) == 2
    assert "--closed-loop-horizon 500 must be <= the series' length 50" in _one_line(capsys)


def test_u_min_above_the_default_u_max_names_the_flags(capsys):
    assert _run([*EVALUATE, "--u-min", "1e6"]) == 2
    assert "--u-min 1e+06 must be <= --u-max" in _one_line(capsys)


def test_a_module_attribute_that_is_not_callable_names_the_flag(capsys):
    argv = [*EVALUATE, "--attacks", "battery_adv_env:__version__", "--allow-import"]
    assert _run(argv) == 2
    err = _one_line(capsys)
    assert "--attacks battery_adv_env:__version__" in err
    assert "must name an AttackSpec or a factory callable, got str" in err


def test_reproduce_readme_without_markers_fails_before_the_run(tmp_path, capsys):
    readme = tmp_path / "README.md"
    readme.write_text("# no markers\n")
    out = tmp_path / "res"
    assert _run(["reproduce", "--out", str(out), "--readme", str(readme), "--no-progress"]) == 2
    assert "--readme" in _one_line(capsys)
    assert not out.exists()


def test_evaluate_out_is_written_whole_with_a_manifest(tmp_path, capsys):
    out = tmp_path / "sub" / "rows.csv"
    argv = [*EVALUATE, "--controller", "lqr", "--attacks", "random", "--deltas", "0.5"]
    assert _run([*argv, "--out", str(out)]) == 0
    import json

    import pandas as pd

    frame = pd.read_csv(out)
    assert len(frame) == 4  # 2 series x (original + random)
    meta = json.loads((tmp_path / "sub" / "rows.csv.manifest.json").read_text())
    assert meta["complete"] is True
    assert meta["settings"]["controller"] == "lqr"
    assert sorted(p.name for p in (tmp_path / "sub").iterdir()) == [
        "rows.csv",
        "rows.csv.manifest.json",
    ]


def test_reproduce_writes_its_folder_whole_with_a_manifest(tmp_path, capsys):
    import json

    out = tmp_path / "res"
    out.mkdir()
    (out / "stale.csv").write_text("a previous run")
    argv = ["reproduce", "--out", str(out), "--datasets", "arima", "--arima-count", "2"]
    assert _run([*argv, "--no-figures", "--no-progress"]) == 0
    names = {p.name for p in out.iterdir()}
    meta = json.loads((out / "manifest.json").read_text())
    # another file of the folder stays, and the manifest says which files are this run's
    assert (out / "stale.csv").read_text() == "a previous run"
    assert "stale.csv" not in meta["files"]
    assert set(meta["files"]) == names - {"stale.csv", "manifest.json"}
    assert meta["complete"] is True
    assert meta["command"] == "battery-adv reproduce"
    assert meta["settings"]["arima_count"] == 2
    wrote = capsys.readouterr().out.strip().splitlines()[-1].removeprefix("wrote ").split(", ")
    assert wrote
    assert all(Path(p).is_file() and Path(p).parent == out for p in wrote)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["res"]

import gymnasium as gym
import numpy as np
import pytest

from battery_adv_env import InputDrivenSystem
from battery_adv_env.bench import format_rows, run_benchmarks
from battery_adv_env.cli.demo import demo_episode
from battery_adv_env.cli.main import BENCH_MARKERS, main
from battery_adv_env.control import MPCConstraints, MPCController
from battery_adv_env.data import arima_series


def test_episode_cost_equals_eq2_on_the_arrays():
    env = gym.make("BatteryAdv/BatteryStorageARIMA-v0")
    system = InputDrivenSystem.paper()
    ctrl = MPCController(system, 50, constraints=MPCConstraints(u_min=1.0, u_max=5.0), replan=False)
    cost = demo_episode(env, ctrl, window=1)
    S = arima_series(50, seed=1)
    plan = ctrl.plan(1.0, S)
    assert cost == pytest.approx(system.cost(plan.u, S, 1.0), rel=1e-12)


def test_demo_prints_both_datasets(capsys, pjm_dir, monkeypatch):
    monkeypatch.setenv("BATTERY_ADV_DATA", str(pjm_dir))
    assert main(["demo"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    rows = [line.split("|")[1:-1] for line in lines[2:]]
    assert len(rows) == 8
    costs = {(r[0].strip(), r[1].strip(), r[2].strip()): float(r[3]) for r in rows}
    # the open-loop plan on a cost-attacked forecast is worse than on the true one
    assert (
        costs[("ARIMA seed 1", "MPC open loop", "cost attack, delta = 1")]
        > costs[("ARIMA seed 1", "MPC open loop", "perfect")]
    )


def test_bench_rows_and_readme_table(tmp_path, capsys):
    rows = run_benchmarks(only="bench_cost_attack", repeats=3)
    assert rows
    for row in rows:
        assert row["ours_ms"] > 0
        assert row["ratio"] == pytest.approx(row["reference_ms"] / row["ours_ms"])
    table = format_rows(rows)
    assert len(table.splitlines()) == 4 + len(rows)
    readme = tmp_path / "README.md"
    readme.write_text(f"# x\n{BENCH_MARKERS[0]}\nold\n{BENCH_MARKERS[1]}\n", encoding="utf-8")
    assert (
        main(["bench", "--only", "bench_cost_attack", "--repeats", "3", "--readme", str(readme)])
        == 0
    )
    text = readme.read_text(encoding="utf-8")
    assert "old" not in text
    assert "| CostAttack.perturb" in text
    assert np.isfinite(rows[0]["reference_ms"])


# -- the command line's error convention: one line, exit 2, --debug for the traceback ------
def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert "Traceback" not in err[0]
    return err[0]


@pytest.mark.parametrize(
    ("argv", "flag", "says"),
    [
        (["bench", "--repeats", "0"], "--repeats", "must be >= 1, got 0"),
        (["bench", "--repeats", "-1"], "--repeats", "must be >= 1, got -1"),
        (["bench", "--repeats", "two"], "--repeats", "must be an integer, got 'two'"),
    ],
)
def test_a_bad_flag_is_one_line_naming_it_with_exit_2(capsys, argv, flag, says):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    line = _one_error_line(capsys)
    assert line.startswith("battery-adv bench: error: argument ")
    assert flag in line
    assert says in line


def test_an_unknown_command_is_one_line_with_exit_2(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["no-such-command"])
    assert exc.value.code == 2
    assert "invalid choice: 'no-such-command'" in _one_error_line(capsys)


def test_an_error_inside_a_command_is_one_line_with_exit_2(capsys, monkeypatch, tmp_path):
    monkeypatch.setenv("BATTERY_ADV_DATA", str(tmp_path))  # an empty folder: no PJM data
    assert main(["demo"]) == 2
    line = _one_error_line(capsys)
    assert line.startswith("battery-adv demo: error: PJM data for region")
    assert str(tmp_path) in line
    assert line.endswith("(--debug shows the traceback)")


@pytest.mark.parametrize("where", ["first", "last"])
def test_debug_anywhere_raises_the_original_error(monkeypatch, tmp_path, where):
    from battery_adv_env.data import DataNotFoundError

    monkeypatch.setenv("BATTERY_ADV_DATA", str(tmp_path))
    argv = ["--debug", "demo"] if where == "first" else ["demo", "--debug"]
    with pytest.raises(DataNotFoundError, match="not found"):
        main(argv)


def test_ctrl_c_exits_130_without_a_traceback(capsys, monkeypatch):
    import battery_adv_env.cli.demo as demo

    def interrupted():
        raise KeyboardInterrupt

    monkeypatch.setattr(demo, "run_demo", interrupted)
    assert main(["demo"]) == 130
    assert _one_error_line(capsys) == "battery-adv: interrupted"


# -- issue 26: bench checks what it can before the (long) work --------------------------


def _fail_if_run(*args, **kwargs):
    raise AssertionError("the benchmark ran before its flags were checked")


@pytest.mark.parametrize("only", ["", "   "])
def test_bench_only_empty_is_refused(capsys, monkeypatch, only):
    import battery_adv_env.bench as bench

    monkeypatch.setattr(bench, "run_benchmarks", _fail_if_run)
    assert main(["bench", "--only", only]) == 2
    assert "--only must name part of a benchmark" in _one_error_line(capsys)


@pytest.mark.parametrize("solvers", [True, False])
@pytest.mark.parametrize("content", [None, "# a README without markers\n"])
def test_bench_readme_is_checked_before_the_run(capsys, monkeypatch, tmp_path, solvers, content):
    import battery_adv_env.bench as bench
    import battery_adv_env.bench.solvers.run as solver_bench

    monkeypatch.setattr(bench, "run_benchmarks", _fail_if_run)
    monkeypatch.setattr(solver_bench, "bench_solvers", _fail_if_run)
    readme = tmp_path / "README.md"
    if content is not None:
        readme.write_text(content)
    argv = ["bench", *(["--solvers"] if solvers else []), "--readme", str(readme)]
    assert main(argv) == 2
    line = _one_error_line(capsys)
    assert f"--readme {readme}" in line
    assert ("does not exist" if content is None else "must contain the lines") in line

import gymnasium as gym
import numpy as np
import pytest

from battery_adv_env import InputDrivenSystem
from battery_adv_env.bench import format_rows, run_benchmarks
from battery_adv_env.cli import BENCH_MARKERS, main
from battery_adv_env.control import MPCController
from battery_adv_env.data import arima_series
from battery_adv_env.demo import run_episode


def test_episode_cost_equals_eq2_on_the_arrays():
    env = gym.make("BatteryAdv/BatteryStorageARIMA-v0")
    system = InputDrivenSystem.paper()
    ctrl = MPCController(system, 50, u_min=1.0, u_max=5.0, replan=False)
    cost = run_episode(env, ctrl, window=1)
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

"""``battery-adv bench --solvers``: every library's answer, the table's rows, missing libraries."""

import dataclasses
import sys
import warnings

import cvxpy as cp
import numpy as np
import pytest

from battery_adv_env.bench.solvers import run as solvers
from battery_adv_env.bench.solvers.libraries import LIBRARIES
from battery_adv_env.bench.solvers.problems import (
    condensed_qp,
    energy_signs,
    random_instance,
    scalar_instance,
)
from battery_adv_env.bench.solvers.run import reduced_kkt_jacobian
from battery_adv_env.bench.solvers.table import format_solver_table
from battery_adv_env.cli.main import SOLVER_MARKERS, main


def binding_scalar(T=8):
    """The T sweep's instance at T = 8 with a budget that binds (1750 T / 120 does not here)."""
    return dataclasses.replace(scalar_instance(T), energy_budget=90.0)


INSTANCES = {
    "scalar box+energy": binding_scalar,
    "n=4 box": lambda: random_instance(4, horizon=8),
}


def cvxpy_solution(inst, S):
    """The MPC stated independently: states as variables, the budget as cp.norm1."""
    s, T = inst.system, inst.horizon
    X, U = cp.Variable((T + 1, s.n)), cp.Variable((T, s.m))
    cons = [X[0] == inst.x0, X[1:] == X[:-1] @ s.A.T + U @ s.B.T + S.reshape(T, s.p) @ s.C.T]
    cons += [inst.u_min <= U, inst.u_max >= U]
    if inst.energy_budget is not None:
        cons.append(cp.norm1(cp.vec(U, order="C")) <= inst.energy_budget)
    cost = sum(cp.quad_form(X[t], s.Q) for t in range(T + 1)) + cp.sum_squares(U)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cp.Problem(cp.Minimize(cost), cons).solve(
            solver=cp.CLARABEL, tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12
        )
    return np.asarray(U.value).reshape(-1)


@pytest.mark.parametrize("case", INSTANCES)
def test_every_library_and_ours_agree_with_cvxpy(case):
    inst = INSTANCES[case]()
    forecasts = inst.forecasts(3)
    expected = [cvxpy_solution(inst, S) for S in forecasts]
    assert np.ptp(expected[0]) > 0
    # the constraints bind: the box somewhere, the budget where there is one
    u_all = np.concatenate(expected)
    assert np.any(
        np.isclose(u_all, inst.u_min, atol=1e-7) | np.isclose(u_all, inst.u_max, atol=1e-7)
    )
    if inst.energy_budget is not None:
        assert np.abs(expected[0]).sum() == pytest.approx(inst.energy_budget, rel=1e-9)
    ours = solvers._ours(inst)
    for S, want in zip(forecasts, expected, strict=True):
        np.testing.assert_allclose(ours(S), want, rtol=0, atol=1e-6)
    for lib in LIBRARIES:
        solve = lib.make(inst)
        for S, want in zip(forecasts, expected, strict=True):  # warm starts across the calls
            np.testing.assert_allclose(solve(S), want, rtol=0, atol=1e-6, err_msg=lib.key)


def test_condensed_qp_is_the_lifted_system():
    inst = random_instance(3, horizon=7)
    qp, lifted = condensed_qp(inst), inst.system.lift(7)
    S = inst.forecasts(1)[0]
    np.testing.assert_allclose(qp.H, 2.0 * lifted.K, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(qp.f(S), 2.0 * lifted.k(inst.x0, S.reshape(-1)), atol=1e-10)
    scalar = scalar_instance(9)
    qp, lifted = condensed_qp(scalar), scalar.system.lift(9)
    S = scalar.forecasts(1)[0]
    np.testing.assert_allclose(qp.f(S), 2.0 * lifted.k(scalar.x0, S), rtol=1e-12)


def test_reduced_kkt_jacobian_matches_ours():
    inst = binding_scalar()
    S = inst.forecasts(1)[0]
    plan, jac = inst.controller().jacobian_with_plan(1.0, S)
    mult = plan.info["multipliers"]
    at_bound = (mult["u_lower"] > 0) | (mult["u_upper"] > 0)
    active = np.r_[at_bound.reshape(-1), mult["energy"] > 0]
    assert active[-1]
    assert 0 < at_bound.sum() < 8
    got = reduced_kkt_jacobian(condensed_qp(inst), plan.u.reshape(-1), active)
    np.testing.assert_allclose(got, jac, rtol=0, atol=1e-9)


def test_a_box_that_leaves_a_sign_free_is_rejected_with_a_budget():
    inst = scalar_instance(4)
    inst.u_min = -1.0
    with pytest.raises(ValueError, match="`energy_budget` needs a box that fixes the sign"):
        energy_signs(inst, 4)


@pytest.fixture(scope="module")
def small_rows():
    return solvers.bench_solvers(
        repeats=2,
        horizons=(8, 12),
        dimensions=(1, 2),
        dim_horizon=10,
        hot_horizon=8,
        moving_horizons=(8,),
    )


def test_the_table_has_a_row_per_horizon_dimension_hot_loop_and_jacobian(small_rows):
    table = format_solver_table(small_rows)
    lines = table.splitlines()
    main_table = table.split("\n\n")[1].splitlines()  # the moving hot loops have their own
    body = [
        line for line in main_table if line.startswith("| ") and not line.startswith("| problem")
    ]
    labels = [line.split(" | ")[0][2:] for line in body]
    assert labels[:4] == [
        "T=8, box+energy",
        "T=12, box+energy",
        "n=m=p=1, T=10, box",
        "n=m=p=2, T=10, box",
    ]
    assert labels[4].startswith("hot loop T=8")
    assert labels[4].endswith("per plan [us]")
    assert labels[5].startswith("jacobian T=8")
    assert len(body) == 6
    for lib in LIBRARIES:
        assert f" {lib.key} " in lines[2]
    assert {r["status"] for r in small_rows} == {"ok"}  # every answer within 1e-6 of ours
    assert all(r["reference_ms"] > 0 and r["ours_ms"] > 0 for r in small_rows)
    assert "FAIL" not in table
    assert "not installed" not in table
    hot = [r for r in small_rows if r["kind"] == "hot"]
    assert len(hot) == 1
    moving = [r for r in small_rows if r["kind"] == "moving"]
    assert [r["name"].removeprefix("hot loop ").split(", per")[0] for r in moving] == [
        f"T=8, {base}, sigma {sigma}, 20 forecasts"
        for base in ("inside", "crossing")
        for sigma in (1, 3)
    ]
    assert {r["library"] for r in moving} == {"DAQP"}
    assert "| T=8, crossing, sigma 3 |" in table
    assert hot[0]["loops"] == solvers.HOT_LOOPS
    assert f"median of {solvers.HOT_LOOPS} loops)" in lines[0]  # the header says what was run


def test_the_table_prints_the_load_recorded_by_the_run_not_the_load_now(small_rows, monkeypatch):
    assert all(len(r["load"]) == 3 for r in small_rows)  # recorded as the run ended
    rows = [dict(r, load=[7.25, 6.5, 5.75]) for r in small_rows]
    monkeypatch.setattr(solvers.os, "getloadavg", lambda: (0.0, 0.0, 0.0))
    assert "load average 7.25, 6.50, 5.75;" in format_solver_table(rows)
    bare = [{k: v for k, v in r.items() if k != "load"} for r in small_rows]
    assert "load average 0.00, 0.00, 0.00;" in format_solver_table(bare)


def test_a_missing_library_says_not_installed(monkeypatch):
    monkeypatch.setitem(sys.modules, "piqp", None)  # `import piqp` raises ImportError
    rows = solvers.bench_solvers(
        repeats=1, horizons=(6,), dimensions=(), hot_horizon=6, moving_horizons=()
    )
    piqp_rows = [r for r in rows if r["library"] == "PIQP"]
    assert piqp_rows
    assert {r["status"] for r in piqp_rows} == {"not installed"}
    assert all(r["reference_ms"] is None for r in piqp_rows)
    table = format_solver_table(rows)
    assert "| not installed |" in table
    assert "PIQP (not installed)" in table  # the version list
    daqp = [r for r in rows if r["library"] == "DAQP"]
    assert daqp
    assert all(r["status"] == "ok" for r in daqp)


def test_cli_solvers_writes_its_readme_section(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(solvers, "HORIZONS", (6,))
    monkeypatch.setattr(solvers, "DIMENSIONS", (1,))
    monkeypatch.setattr(solvers, "DIM_HORIZON", 6)
    readme = tmp_path / "README.md"
    other = "<!-- bench:start -->\nkeep\n<!-- bench:end -->"
    readme.write_text(f"# x\n{other}\n{SOLVER_MARKERS[0]}\nold\n{SOLVER_MARKERS[1]}\n")
    assert main(["bench", "--solvers", "--repeats", "1", "--readme", str(readme)]) == 0
    out = capsys.readouterr().out
    assert "| T=6, box+energy |" in out
    text = readme.read_text()
    assert "old" not in text
    assert "| T=6, box+energy |" in text
    assert other in text


def test_cli_solvers_rejects_only(capsys):
    assert main(["bench", "--solvers", "--only", "mpc"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("battery-adv bench: error: ")
    assert "--only" in err
    assert "--solvers" in err


def test_bench_solvers_bad_arguments():
    with pytest.raises(ValueError, match=r"`repeats` must be >= 1, got 0"):
        solvers.bench_solvers(repeats=0)
    with pytest.raises(ValueError, match=r"`hot_horizon` 7 must be one of `horizons` \(6,\)"):
        solvers.bench_solvers(repeats=1, horizons=(6,), dimensions=(), hot_horizon=7)

import sys
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings

from battery_adv_env import InputDrivenSystem
from battery_adv_env.attacks import CostAttack, GradientAttack, RandomAttack
from battery_adv_env.control import LQRController, MPCConstraints, MPCController
from battery_adv_env.evaluation.engine import COLUMNS
from battery_adv_env.evaluation.evaluate import evaluate
from battery_adv_env.evaluation.registry import (
    ATTACKS,
    AttackImportNotAllowedError,
    AttackSpec,
    available_attacks,
    get_attack,
    register_attack,
)
from battery_adv_env.evaluation.settings import AttackSettings, RunSettings
from battery_adv_env.studies.paper.protocol import arima_set
from tests.strategies import systems

NUMERIC = [
    "cost",
    "max_u",
    "l1_u",
    "cost_increase",
    "bound",
    "size",
    "target_before",
    "target_after",
]


class PerRowLQR(LQRController):
    """The LQR through `plan` row by row (a subclass is not batched)."""


@pytest.fixture(scope="module")
def arima():
    return arima_set([1, 2, 3, 4])


def test_schema_and_original_rows(arima):
    df = evaluate(arima, attacks=["cost", "random"], deltas=[0.3, 1.0])
    assert list(df.columns) == list(COLUMNS)
    assert len(df) == 4 * (1 + 2 * 2)
    orig = df[df["attack"] == "original"]
    assert (orig["delta"] == 0.0).all()
    assert (orig["cost_increase"] == 0.0).all()
    assert (orig["norm"] == "-").all()
    assert (df["setting"] == "open_loop").all()
    assert list(orig["series_id"]) == ["seed=1", "seed=2", "seed=3", "seed=4"]
    assert list(df["attack"].unique()) == ["original", "cost", "random"]


@settings(max_examples=25, deadline=None)
@given(systems(max_dim=2))
def test_theorem1_every_cost_row(drawn):
    system, rng = drawn
    T = 6
    S = rng.normal(size=(3, T, system.p))
    x0 = rng.normal(size=system.n)
    deltas = [0.1, 1.0, 2.5]
    df = evaluate(S, attacks=["cost"], deltas=deltas, system=system, x0=x0)
    lam1, _ = system.lift(T).dominant_eig()
    rows = df[df["attack"] == "cost"]
    expected = rows["delta"].to_numpy() ** 2 * lam1
    scale = max(1.0, float(df["cost"].abs().max()))
    np.testing.assert_allclose(rows["cost_increase"], expected, rtol=1e-7, atol=1e-9 * scale)
    np.testing.assert_allclose(rows["bound"], expected, rtol=1e-9)
    np.testing.assert_allclose(rows["size"], rows["delta"], rtol=1e-12)


def test_paper_cost_attack_matches_theorem1(arima):
    system = InputDrivenSystem.paper()
    lam1, _ = system.lift(50).dominant_eig()
    df = evaluate(arima, attacks=["cost"], deltas=[0.3, 1.0, 3.0])
    rows = df[df["attack"] == "cost"]
    np.testing.assert_allclose(rows["cost_increase"], rows["delta"] ** 2 * lam1, rtol=1e-9)


def test_batched_lqr_equals_row_by_row(arima):
    kw = {
        "attacks": ["cost", "random", "max_u", "l1_u"],
        "deltas": [0.3, 3.0],
        "run_settings": RunSettings(keep_arrays=True),
    }
    fast = evaluate(arima, **kw)
    slow = evaluate(arima, controller=PerRowLQR(InputDrivenSystem.paper(), 50), **kw)
    assert set(slow["controller"]) == {"perrowlqr"}
    cols = [c for c in NUMERIC if c not in ("bound", "target_before", "target_after")]
    np.testing.assert_allclose(
        fast[cols].to_numpy(float), slow[cols].to_numpy(float), rtol=1e-9, atol=1e-9
    )
    for a, b in zip(fast["u"], slow["u"], strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-10)


def test_rows_match_the_attack_api_and_the_rollout_cost(arima):
    system = InputDrivenSystem.paper()
    ctrl = LQRController(system, 50)
    df = evaluate(
        arima, attacks=["cost", "random"], deltas=[1.0], run_settings=RunSettings(keep_arrays=True)
    )
    for row in df.to_dict("records"):
        S = arima.values[row["series"]]
        assert row["cost"] == pytest.approx(system.cost(row["u"], S, 1.0), rel=1e-10)
        assert row["max_u"] == pytest.approx(row["u"].max())
        assert row["l1_u"] == pytest.approx(np.abs(row["u"]).sum())
        if row["attack"] == "original":
            np.testing.assert_allclose(row["u"], ctrl.plan(1.0, S).u, rtol=1e-10)
        if row["attack"] == "cost":
            expected = CostAttack(ctrl, 1.0).perturb(1.0, S).forecast
            np.testing.assert_allclose(row["forecast"].ravel(), np.ravel(expected), rtol=1e-12)
        if row["attack"] == "random":
            assert np.linalg.norm(row["forecast"].ravel() - S) == pytest.approx(1.0, rel=1e-9)


def test_random_attack_is_the_papers_integer_noise(arima):
    # S_hat - S = delta z / ||z||_2 with z integers in [-20, 20): some max |z| = k <= 20 makes
    # (S_hat - S) * k / max|S_hat - S| integer-valued
    df = evaluate(
        arima, attacks=["random"], deltas=[1.0], run_settings=RunSettings(keep_arrays=True)
    )
    for row in df[df["attack"] == "random"].to_dict("records"):
        d = row["forecast"].ravel() - arima.values[row["series"]]
        z = [d * k / np.abs(d).max() for k in range(1, 21)]
        assert any(np.allclose(zk, np.round(zk), atol=1e-6) for zk in z)


def test_seeded_and_chunking_changes_only_rounding(arima):
    kw = {"attacks": ["random", "cost"], "deltas": [0.3, 1.0]}
    a = evaluate(arima, **kw)
    pd.testing.assert_frame_equal(a, evaluate(arima, **kw), check_exact=True)
    # BLAS blocks batches of another width differently: equal up to rounding only
    other_chunks = evaluate(arima, **kw, run_settings=RunSettings(chunk_size=3))
    pd.testing.assert_frame_equal(a, other_chunks, check_exact=False, rtol=1e-12, atol=1e-10)
    other = evaluate(arima, **kw, attack_settings=AttackSettings(seed=1))
    assert not np.allclose(a["cost"], other["cost"])


# several chunks per run: every backend must give the same frame, bit for bit
PARALLEL_KW = {"attacks": ["random", "cost"], "deltas": [0.3, 1.0]}
CHUNKS = RunSettings(chunk_size=2)


def test_joblib_processes_give_the_same_frame(arima):
    local = evaluate(arima, **PARALLEL_KW, run_settings=CHUNKS)
    pd.testing.assert_frame_equal(
        local,
        evaluate(arima, **PARALLEL_KW, run_settings=replace(CHUNKS, n_jobs=2)),
        check_exact=True,
    )


def test_dask_client_and_backend_give_the_same_frame(arima):
    joblib = pytest.importorskip("joblib")
    distributed = pytest.importorskip("distributed")
    local = evaluate(arima, **PARALLEL_KW, run_settings=CHUNKS)
    with (
        distributed.LocalCluster(
            n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        on_client = evaluate(arima, **PARALLEL_KW, run_settings=replace(CHUNKS, client=client))
        pd.testing.assert_frame_equal(local, on_client, check_exact=True)
        with joblib.parallel_config(backend="dask"):
            on_backend = evaluate(arima, **PARALLEL_KW, run_settings=replace(CHUNKS, n_jobs=-1))
        pd.testing.assert_frame_equal(local, on_backend, check_exact=True)


def test_registered_attack_runs_without_code_changes(arima):
    def factory(ctx):
        return RandomAttack(ctx.delta / 2, seed=ctx.seed, kind="gaussian")

    register_attack("half_noise", factory, label="Half noise", overwrite=True)
    try:
        assert "half_noise" in available_attacks()
        df = evaluate(arima, attacks=["half_noise"], deltas=[1.0])
        rows = df[df["attack"] == "half_noise"]
        np.testing.assert_allclose(rows["size"], 0.5, rtol=1e-12)
        with pytest.raises(ValueError, match="already registered"):
            register_attack("half_noise", factory)
    finally:
        ATTACKS.pop("half_noise", None)


def test_module_callable_names_resolve_only_when_allowed():
    name = "battery_adv_env.evaluation.registry:_cost_factory"
    spec = get_attack(name, allow_import=True)
    assert isinstance(spec, AttackSpec)
    assert spec.factory.__name__ == "_cost_factory"
    assert get_attack(spec) is spec
    with pytest.raises(ValueError, match="could not be imported"):
        get_attack("battery_adv_env.nowhere:thing", allow_import=True)
    with pytest.raises(AttackImportNotAllowedError, match="allow_import=True"):
        get_attack(name)


def test_module_callable_is_not_imported_without_allow_import(monkeypatch):
    monkeypatch.delitem(sys.modules, "this", raising=False)
    with pytest.raises(AttackImportNotAllowedError, match=r"'this:s'.*allow_import"):
        evaluate(np.ones((1, 5)), attacks=["this:s"])
    assert "this" not in sys.modules


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"series": np.ones(5)}, ValueError, "shape"),
        ({"series": np.ones((2, 5, 2))}, ValueError, "shape"),
        ({"series": [[1.0, np.nan]]}, ValueError, "finite"),
        ({"deltas": [-0.1]}, ValueError, "delta"),
        ({"deltas": []}, ValueError, "at least one"),
        ({"deltas": "big"}, TypeError, "delta"),
        ({"attacks": ["nope"]}, ValueError, "attack"),
        ({"attacks": [3]}, TypeError, "attack"),
        ({"attacks": ["cost", "cost"]}, ValueError, "repeat"),
        ({"controller": "pid"}, ValueError, "controller"),
        ({"controller": 3}, TypeError, "controller"),
        ({"controller": LQRController(InputDrivenSystem.paper(), 4)}, ValueError, "horizon"),
        (
            {
                "controller": LQRController(InputDrivenSystem.paper(), 5),
                "controller_options": {"u_min": 0},
            },
            ValueError,
            "controller_options",
        ),
        ({"attack_settings": {"norm": "l3"}}, ValueError, "norm"),
        ({"attack_settings": {"method": "newton"}}, ValueError, "method"),
        ({"attack_settings": {"seed": 1.5}}, TypeError, "seed"),
        ({"attack_settings": {"seed": -1}}, ValueError, r"`seed` must be >= 0, got -1"),
        ({"run_settings": {"n_jobs": "2"}}, TypeError, "n_jobs"),
        ({"run_settings": {"n_jobs": 0}}, ValueError, r"`n_jobs` must be >= 1 or -1 .*, got 0"),
        ({"run_settings": {"n_jobs": -2}}, ValueError, r"`n_jobs` must be >= 1 or -1 .*, got -2"),
        ({"run_settings": {"chunk_size": 0}}, ValueError, "chunk_size"),
        ({"attack_settings": {"steps": 0}}, ValueError, "steps"),
        ({"attack_settings": "pgd"}, TypeError, "attack_settings"),
        ({"run_settings": 2}, TypeError, "run_settings"),
        ({"system": "paper"}, TypeError, "system"),
        ({"x0": [1.0, 2.0]}, ValueError, "x0"),
        ({"dataset": 3}, TypeError, "dataset"),
    ],
)
def test_bad_inputs(kwargs, error, match):
    kwargs = {"series": np.ones((2, 5)), **kwargs}
    with pytest.raises(error, match=match):
        _evaluate_with_settings(**kwargs)


def _evaluate_with_settings(series, **kwargs):
    """`evaluate`, the settings given as dicts made first (their fields are checked then)."""
    kinds = {"attack_settings": AttackSettings, "run_settings": RunSettings}
    for key, kind in kinds.items():
        if isinstance(kwargs.get(key), dict):
            kwargs[key] = kind(**kwargs[key])
    return evaluate(series, **kwargs)


@pytest.mark.parametrize(
    ("args", "error", "match"),
    [
        (("original", lambda ctx: None), ValueError, "original"),
        (("", lambda ctx: None), TypeError, "name"),
        (("x", 3), TypeError, "factory"),
    ],
)
def test_register_bad_inputs(args, error, match):
    with pytest.raises(error, match=match):
        register_attack(*args)


def test_register_bad_target():
    with pytest.raises(ValueError, match="target"):
        register_attack("x", lambda ctx: None, target="energy")


# -- the box-constrained MPC (Fig. 3) -------------------------------------------------------
@pytest.fixture(scope="module")
def mpc_frame(arima):
    return evaluate(
        arima,
        attacks=["max_u", "l1_u", "random"],
        deltas=[0.3, 3.0],
        controller="mpc",
        controller_options={"u_min": 1.0, "u_max": 5.0},
        run_settings=RunSettings(keep_arrays=True),
    )


def test_mpc_rows_are_the_controllers_plans(arima, mpc_frame):
    system = InputDrivenSystem.paper()
    ctrl = MPCController(system, 50, constraints=MPCConstraints(u_min=1.0, u_max=5.0))
    for row in mpc_frame.to_dict("records"):
        S = arima.values[row["series"]]
        plan = ctrl.plan(1.0, row["forecast"])
        np.testing.assert_allclose(row["u"], plan.u, rtol=1e-9, atol=1e-9)
        assert row["plan_status"] == plan.status
        assert row["cost"] == pytest.approx(system.cost(plan.u, S, 1.0), rel=1e-9)
        assert row["u"].min() >= 1.0 - 1e-9
        assert row["u"].max() <= 5.0 + 1e-9
        assert row["size"] <= row["delta"] * (1 + 1e-12)


def test_mpc_gradient_rows_are_the_papers_one_step(arima, mpc_frame):
    ctrl = MPCController(
        InputDrivenSystem.paper(), 50, constraints=MPCConstraints(u_min=1.0, u_max=5.0)
    )
    rows = mpc_frame[mpc_frame["attack"].isin(["max_u", "l1_u"])]
    assert set(rows["method"]) == {"fgsm"}
    for row in rows.to_dict("records"):
        S = arima.values[row["series"]]
        res = GradientAttack(ctrl, row["attack"], row["delta"]).perturb(1.0, S)
        np.testing.assert_allclose(row["forecast"].ravel(), np.ravel(res.forecast), rtol=1e-12)
        assert row["target_after"] == pytest.approx(res.target_after, rel=1e-9)
        assert row["status"] == res.status


def test_l1_cost_attack_bound_is_the_largest_diagonal_of_psi(arima):
    # an l1 ball's worst vertex: Delta J = delta^2 max_i Psi_ii, exact for the LQR
    psi = InputDrivenSystem.paper().lift(50).Psi
    df = evaluate(
        arima, attacks=["cost"], deltas=[0.5, 2.0], attack_settings=AttackSettings(norm="l1")
    )
    rows = df[df["attack"] == "cost"]
    expected = rows["delta"].to_numpy() ** 2 * np.max(np.diag(psi))
    np.testing.assert_allclose(rows["cost_increase"], expected, rtol=1e-8)
    np.testing.assert_allclose(rows["bound"], expected, rtol=1e-12)
    np.testing.assert_allclose(rows["target_after"] - rows["target_before"], expected, rtol=1e-8)
    assert set(rows["status"]) == {"ok"}


def test_progress_bar_goes_to_stderr(arima, capsys):
    evaluate(
        arima, attacks=["cost"], deltas=[1.0], run_settings=RunSettings(progress="paper arima")
    )
    captured = capsys.readouterr()
    assert captured.out == ""
    assert "paper arima" in captured.err


def test_attack_options_reach_the_factory(arima):
    seen = []

    def factory(ctx):
        seen.append((ctx.options["scale"], ctx.options["method"], ctx.norm, ctx.delta))
        return RandomAttack(ctx.delta * float(ctx.options["scale"]), seed=ctx.seed)

    register_attack("scaled_noise", factory, overwrite=True)
    try:
        df = evaluate(
            arima,
            attacks=["scaled_noise"],
            deltas=[2.0],
            attack_settings=AttackSettings(options={"scale": "0.25"}),
        )
    finally:
        ATTACKS.pop("scaled_noise", None)
    # one call per row, after the one call that checks the attack can face the victim
    assert seen == [("0.25", "fgsm", "l2", 2.0)] * (1 + 4)
    np.testing.assert_allclose(df[df["attack"] == "scaled_noise"]["size"], 0.5, rtol=1e-12)


def test_an_entry_point_that_does_not_load_is_named_with_its_target(monkeypatch):
    import importlib.metadata

    from battery_adv_env.evaluation import get_attack
    from battery_adv_env.evaluation.registry import ENTRY_POINT_GROUP

    stale = importlib.metadata.EntryPoint(
        name="stale_plugin", value="no_such_module_xyz:SPEC", group=ENTRY_POINT_GROUP
    )
    monkeypatch.setattr(importlib.metadata, "entry_points", lambda group=None: [stale])
    with pytest.raises(
        ImportError, match=r"entry point 'stale_plugin' = 'no_such_module_xyz:SPEC'"
    ):
        get_attack("stale_plugin")

"""The sweep settings (`AttackSettings`, `RunSettings`) and the victim built per budget."""

import numpy as np
import pytest

from battery_adv_env import InputDrivenSystem
from battery_adv_env.control import MPCConstraints
from battery_adv_env.data import arima_series
from battery_adv_env.defenses import RobustMPCController
from battery_adv_env.evaluation import (
    AttackSettings,
    ControllerSpec,
    RunSettings,
    closed_loop_evaluate,
    evaluate,
)

BOX = {"u_min": 1.0, "u_max": 5.0}


@pytest.mark.parametrize(
    ("fields", "error", "match"),
    [
        ({"norm": 2}, TypeError, r"`norm` must be a string"),
        ({"norm": "l3"}, ValueError, r"`norm` must be one of .*, got 'l3'"),
        ({"method": "newton"}, ValueError, r"`method` must be .*, got 'newton'"),
        ({"steps": 0}, ValueError, r"`steps` must be >= 1, got 0"),
        ({"steps": 2.5}, TypeError, r"`steps` must be an integer, got 2.5"),
        ({"step_size": -1.0}, ValueError, r"`step_size` must be a positive .*, got -1.0"),
        ({"step_size": "big"}, TypeError, r"`step_size` must be .*, got 'big'"),
        ({"restarts": -1}, ValueError, r"`restarts` must be >= 0, got -1"),
        ({"smooth": 0.0}, ValueError, r"`smooth` must be a positive .*, got 0.0"),
        ({"options": [("a", 1)]}, TypeError, r"`options` must be a mapping, got \[\('a', 1\)\]"),
        ({"allow_import": 1}, TypeError, r"`allow_import` must be a bool, got 1"),
        ({"seed": -1}, ValueError, r"`seed` must be >= 0, got -1"),
        ({"seed": 1.5}, TypeError, r"`seed` must be an integer, got 1.5"),
    ],
)
def test_attack_settings_name_the_bad_field(fields, error, match):
    with pytest.raises(error, match=match):
        AttackSettings(**fields)


@pytest.mark.parametrize(
    ("fields", "error", "match"),
    [
        ({"n_jobs": 0}, ValueError, r"`n_jobs` must be >= 1 or -1 .*, got 0"),
        ({"n_jobs": "2"}, TypeError, r"`n_jobs` must be an integer, got '2'"),
        ({"chunk_size": 0}, ValueError, r"`chunk_size` must be >= 1, got 0"),
        ({"progress": 1}, TypeError, r"`progress` must be a bool or a string, got 1"),
        ({"keep_arrays": "yes"}, TypeError, r"`keep_arrays` must be a bool, got 'yes'"),
    ],
)
def test_run_settings_name_the_bad_field(fields, error, match):
    with pytest.raises(error, match=match):
        RunSettings(**fields)


def test_settings_are_frozen_and_their_options_copied():
    options = {"learned_model": "m.zip"}
    settings = AttackSettings(method="pgd", steps=3, options=options)
    options["learned_model"] = "other.zip"
    assert settings.factory_options()["learned_model"] == "m.zip"
    with pytest.raises(AttributeError):
        settings.steps = 4
    assert settings.factory_options("closed_loop")["setting"] == "closed_loop"
    assert "setting" not in settings.factory_options()
    # the extra options override the gradient settings, as before
    assert AttackSettings(options={"steps": 7}).factory_options()["steps"] == 7


def test_the_sweeps_refuse_loose_settings():
    with pytest.raises(TypeError, match="`attack_settings` must be a AttackSettings"):
        evaluate(np.ones((1, 4)), attack_settings={"norm": "l2"})
    with pytest.raises(TypeError, match="`run_settings` must be a RunSettings"):
        closed_loop_evaluate(np.ones((1, 4)), run_settings=2)


# -- a victim that depends on the budget ----------------------------------------------------
@pytest.fixture(scope="module")
def series():
    return np.stack([arima_series(24, seed=s) for s in (1, 2)])


@pytest.mark.parametrize("factor", [0.5, 1.0, 2.0])
def test_the_per_budget_robust_mpc_is_the_one_built_by_hand(series, factor):
    delta = 0.7
    kw = {
        "attacks": ["random", "max_u"],
        "deltas": [delta],
        "run_settings": RunSettings(keep_arrays=True),
    }
    swept = evaluate(series, controller=[("robust_mpc", {**BOX, "delta_factor": factor})], **kw)
    assert set(swept["controller"]) == {f"robust_mpc_{factor:g}x"}
    by_hand = RobustMPCController(
        InputDrivenSystem.paper(), 24, factor * delta, constraints=MPCConstraints(**BOX)
    )
    manual = evaluate(series, controller=by_hand, **kw)
    assert len(swept) == len(manual)
    for a, b in zip(swept["u"], manual["u"], strict=True):
        np.testing.assert_array_equal(a, b)  # plan for plan
    np.testing.assert_array_equal(swept["cost"], manual["cost"])
    np.testing.assert_array_equal(swept["forecast"].tolist(), manual["forecast"].tolist())


def test_the_spec_builds_the_robust_mpc_of_the_budget(series):
    system = InputDrivenSystem.paper()
    spec = ControllerSpec("robust_mpc", system, 24, BOX, delta_factor=1.0)
    built, hand = (
        spec.build(0.4),
        RobustMPCController(system, 24, 0.4, constraints=MPCConstraints(**BOX)),
    )
    assert built.delta == hand.delta == 0.4
    S = series[0] + 0.1
    np.testing.assert_array_equal(built.plan(1.0, S).u, hand.plan(1.0, S).u)
    with pytest.raises(ValueError, match="`delta` is needed"):
        spec.build()


def test_a_per_budget_victim_sweeps_one_budget_at_a_time(series):
    with pytest.raises(ValueError, match=r"`deltas` must hold one budget .*'robust_mpc_2x'"):
        evaluate(
            series,
            attacks=["random"],
            deltas=[0.3, 1.0],
            controller="robust_mpc",
            controller_options={**BOX, "delta_factor": 2.0},
        )


@pytest.mark.parametrize(
    ("kind", "options", "factor", "error", "match"),
    [
        ("mpc", BOX, 1.0, ValueError, "`delta_factor` is for a 'robust_mpc'"),
        ("robust_mpc", {**BOX, "delta": 1.0}, 1.0, ValueError, "must not hold 'delta' too"),
        ("robust_mpc", BOX, -1.0, ValueError, r"`delta_factor` must be >= 0, got -1.0"),
        ("robust_mpc", BOX, "2x", TypeError, r"`delta_factor` must be a real number, got '2x'"),
    ],
)
def test_delta_factor_bad_inputs(kind, options, factor, error, match):
    with pytest.raises(error, match=match):
        ControllerSpec(kind, InputDrivenSystem.paper(), 4, options, delta_factor=factor)

"""BatteryStorageEnv's hostile inputs: bool and complex numbers, bad seeds."""

import numpy as np
import pandas as pd
import pytest

from battery_adv_env.envs import BatteryStorageEnv

# -- hostile inputs: bool and complex numbers, bad seeds ---------------------------------------


def _small_env(**kwargs):
    return BatteryStorageEnv(demand=np.linspace(1.0, 2.0, 8), episode_length=4, **kwargs)


@pytest.mark.parametrize(
    ("action", "kind"),
    [(True, "bool"), (np.array([True]), "bool"), (1.0 + 0j, "complex"), ([0.5j], "complex")],
)
def test_bool_and_complex_actions_are_type_errors(action, kind):
    env = _small_env()
    env.reset(seed=0)
    with pytest.raises(TypeError, match=r"`action` must be numeric with shape \(1,\)"):
        env.step(action)
    assert env.time == 0  # nothing was applied


@pytest.mark.parametrize("key", ["u_min", "u_max", "x_min", "x_max"])
@pytest.mark.parametrize("value", [True, np.array([False]), 1 + 0j, [2j]])
def test_bool_and_complex_bounds_are_type_errors(key, value):
    with pytest.raises(TypeError, match=rf"`{key}` must be a number or an array of shape \(1,\)"):
        _small_env(**{key: value})


@pytest.mark.parametrize("value", [True, 1 + 0j, "3"])
def test_bool_and_complex_energy_budget_is_a_type_error(value):
    with pytest.raises(TypeError, match=r"`energy_budget` must be a real number"):
        _small_env(energy_budget=value)


@pytest.mark.parametrize(
    ("x0", "kind"), [(True, "bool"), (np.array([1 + 0j]), "complex"), ([True], "bool")]
)
def test_bool_and_complex_x0_are_type_errors(x0, kind):
    with pytest.raises(TypeError, match=rf"`x0` must be numeric \(real, not {kind}\)"):
        _small_env(x0=x0)
    with pytest.raises(TypeError, match=rf"`x0` must be numeric \(real, not {kind}\)"):
        _small_env().reset(seed=0, options={"x0": x0})


@pytest.mark.parametrize(
    "demand",
    [
        np.ones(8, dtype=bool),
        np.ones(8, dtype=complex),
        [1.0] * 7 + [1j],
        pd.Series([True] * 8),
        pd.Series(np.ones(8, dtype=complex)),
    ],
)
def test_bool_and_complex_demand_are_type_errors(demand):
    with pytest.raises(TypeError, match=r"`demand` must"):
        BatteryStorageEnv(demand=demand, episode_length=4)


@pytest.mark.parametrize("out", [np.ones((4, 1), dtype=bool), np.ones((4, 1), dtype=complex)])
def test_forecaster_returning_bool_or_complex_is_a_type_error(out):
    env = _small_env(forecaster=lambda window, t, rng: out)
    with pytest.raises(TypeError, match=r"`forecaster` must return a numeric array of shape"):
        env.reset(seed=0)


@pytest.mark.parametrize(
    ("seed", "error", "match"),
    [
        (-1, ValueError, r"`seed` must be >= 0, got -1"),
        (1.5, TypeError, r"`seed` must be an integer, got 1\.5"),
        (True, TypeError, r"`seed` must be an integer, got True"),
    ],
)
def test_bad_reset_seed_is_a_typed_error_naming_seed(seed, error, match):
    with pytest.raises(error, match=match):
        _small_env().reset(seed=seed)


def test_integer_actions_and_bounds_work_like_floats():
    a, b = _small_env(u_min=0, u_max=2), _small_env(u_min=0.0, u_max=2.0)
    a.reset(seed=1)
    b.reset(seed=1)
    out_a, out_b = a.step(np.array([1])), b.step(np.array([1.0]))
    np.testing.assert_array_equal(out_a[0]["state"], out_b[0]["state"])
    assert out_a[1] == out_b[1]

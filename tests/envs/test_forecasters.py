import numpy as np
import pytest

from battery_adv_env import InputDrivenSystem
from battery_adv_env.envs import (
    BatteryStorageEnv,
    NoisyForecast,
    PerfectForecast,
    PersistenceForecast,
)

RNG = np.random.default_rng


def _env(forecaster, demand=None, T=6, H=4, system=None):
    demand = np.arange(1.0, 21.0) if demand is None else demand
    return BatteryStorageEnv(
        system=system, demand=demand, episode_length=T, forecast_horizon=H, forecaster=forecaster
    )


def test_perfect_returns_a_copy_of_the_window():
    window = np.arange(6.0).reshape(3, 2)
    out = PerfectForecast()(window, 0, RNG(0))
    np.testing.assert_array_equal(out, window)
    out[0, 0] = 99.0
    assert window[0, 0] == 0.0


def test_noisy_with_zero_sigma_is_perfect():
    window = np.linspace(1.0, 2.0, 5).reshape(-1, 1)
    np.testing.assert_array_equal(NoisyForecast(0.0)(window, 3, RNG(0)), window)


def test_noisy_error_statistics_match_sigma():
    # Over many entries, the error is centred with the requested standard deviation.
    window = np.full((20_000, 1), 3.0)
    err = NoisyForecast(0.5)(window, 0, RNG(123)) - window
    assert abs(err.mean()) < 4 * 0.5 / np.sqrt(err.size)
    assert err.std() == pytest.approx(0.5, rel=0.03)


def test_noisy_relative_scales_with_demand():
    window = np.concatenate([np.zeros((5_000, 1)), np.full((20_000, 1), -4.0)])
    out = NoisyForecast(0.1, relative=True)(window, 0, RNG(7))
    np.testing.assert_array_equal(out[:5_000], 0.0)  # no noise where S = 0
    rel = (out[5_000:] - window[5_000:]) / 4.0
    assert rel.std() == pytest.approx(0.1, rel=0.03)


def test_noisy_is_deterministic_in_the_generator():
    window = np.ones((4, 2))
    noisy = NoisyForecast(1.0)
    np.testing.assert_array_equal(noisy(window, 0, RNG(5)), noisy(window, 0, RNG(5)))
    assert not np.array_equal(noisy(window, 0, RNG(5)), noisy(window, 0, RNG(6)))


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"sigma": -0.1}, ValueError, r"`sigma` must be >= 0, got -0.1"),
        ({"sigma": "big"}, TypeError, r"`sigma` must be a real number"),
        ({"sigma": np.nan}, ValueError, r"`sigma` must be finite"),
        ({"sigma": 1.0, "relative": 1}, TypeError, r"`relative` must be a bool, got 1"),
    ],
)
def test_noisy_rejects_bad_arguments(kwargs, error, match):
    with pytest.raises(error, match=match):
        NoisyForecast(**kwargs)


def test_noisy_rejects_a_legacy_random_state():
    with pytest.raises(TypeError, match=r"`rng` must be a numpy.random.Generator, got RandomState"):
        NoisyForecast(1.0)(np.ones((2, 1)), 0, np.random.RandomState(0))


@pytest.mark.parametrize(
    ("window", "error", "match"),
    [
        (np.array([[np.nan]]), ValueError, r"`true_window` must be finite"),
        (np.ones((2, 2, 2)), ValueError, r"`true_window` must have shape \(H, p\)"),
        (np.ones((0, 1)), ValueError, r"`true_window` must have shape \(H, p\) with H >= 1"),
        ("abc", TypeError, r"`true_window` must be numeric"),
    ],
)
def test_forecasters_reject_bad_windows(window, error, match):
    with pytest.raises(error, match=match):
        PerfectForecast()(window, 0, RNG(0))


def test_persistence_repeats_the_last_observed_value():
    window = np.array([[5.0, 50.0], [6.0, 60.0], [7.0, 70.0]])
    past = np.array([[1.0, 10.0], [2.0, 20.0]])
    out = PersistenceForecast()(window, 2, RNG(0), history=past)
    np.testing.assert_array_equal(out, [[2.0, 20.0]] * 3)
    np.testing.assert_array_equal(PersistenceForecast()(window, 0, RNG(0)), [[5.0, 50.0]] * 3)


@pytest.mark.parametrize(
    ("history", "match"),
    [
        (None, r"`history` is required for t > 0, got None at t=2"),
        (np.ones((1, 1)), r"`history` must hold S_0 .. S_\(t-1\) \(2 rows\)"),
        (np.ones((2, 3)), r"`history` must have shape \(t, 1\), got shape \(2, 3\)"),
    ],
)
def test_persistence_rejects_missing_history(history, match):
    with pytest.raises(ValueError, match=match):
        PersistenceForecast()(np.ones((3, 1)), 2, RNG(0), history=history)


# -- inside the env -------------------------------------------------------------


def test_env_perfect_forecaster_equals_default():
    a, b = _env(None), _env(PerfectForecast())
    oa, _ = a.reset(seed=3)
    ob, _ = b.reset(seed=3)
    for _ in range(6):
        np.testing.assert_array_equal(oa["forecast"], ob["forecast"])
        oa, *_ = a.step(np.array([1.0]))
        ob, *_ = b.step(np.array([1.0]))


def test_env_noisy_forecast_uses_np_random():
    def run(seed):
        env = _env(NoisyForecast(0.3))
        obs, _ = env.reset(seed=seed, options={"window": 2})
        out = [obs["forecast"]]
        for _ in range(6):
            obs, *_ = env.step(np.array([1.0]))
            out.append(obs["forecast"])
        return np.array(out), env.real_demand

    f1, real = run(11)
    f2, _ = run(11)
    f3, _ = run(12)
    np.testing.assert_array_equal(f1, f2)
    assert not np.array_equal(f1, f3)
    # The noise is centred on the true window and the truth is untouched.
    np.testing.assert_array_equal(real[:, 0], np.arange(3.0, 12.0))
    assert np.all(np.abs(f1[0] - real[:4]) < 5 * 0.3)


def test_env_persistence_gets_the_real_past():
    env = _env(PersistenceForecast(), T=5, H=3)
    obs, _ = env.reset(seed=0, options={"window": 4})
    real = env.real_demand
    np.testing.assert_array_equal(obs["forecast"], np.tile(real[0], (3, 1)))  # S_0 at t = 0
    for t in range(1, 6):
        obs, *_ = env.step(np.array([0.0]))
        np.testing.assert_array_equal(obs["forecast"], np.tile(real[t - 1], (3, 1)))


def test_env_callable_forecaster_receives_true_window_time_and_generator():
    calls = []

    def spy(window, t, rng):
        calls.append((window.copy(), t, rng))
        window[:] = -1.0  # must not reach the env's real demand
        return np.zeros_like(window)

    env = _env(spy, T=3, H=2)
    obs, _ = env.reset(seed=1, options={"window": 5})
    env.step(np.array([0.0]))
    np.testing.assert_array_equal(env.real_demand[:, 0], [6.0, 7.0, 8.0, 9.0])
    assert [c[1] for c in calls] == [0, 1]
    assert all(c[2] is env.np_random for c in calls)
    np.testing.assert_array_equal(calls[1][0][:, 0], [7.0, 8.0])
    np.testing.assert_array_equal(obs["forecast"], np.zeros((2, 1)))


def test_env_accepts_flat_forecast_for_scalar_demand():
    env = _env(lambda w, t, rng: w[:, 0] + 1.0, T=3, H=2)
    obs, _ = env.reset(seed=0, options={"window": 0})
    np.testing.assert_array_equal(obs["forecast"], [[2.0], [3.0]])


@pytest.mark.parametrize(
    ("forecaster", "error", "match"),
    [
        (
            lambda w, t, rng: np.zeros((3, 1)),
            ValueError,
            r"shape \(2, 1\), got shape \(3, 1\) at t=0",
        ),
        (lambda w, t, rng: w * np.nan, ValueError, r"non-finite forecast \(NaN or inf\) at t=0"),
        (lambda w, t, rng: "soon", TypeError, r"`forecaster` must return a numeric array"),
        (lambda w, t, rng: None, TypeError, r"`forecaster` must return a numeric array"),
        (lambda w, t, rng: 1.0, ValueError, r"`forecaster` must return an array of shape"),
    ],
)
def test_env_rejects_bad_forecaster_output(forecaster, error, match):
    env = _env(forecaster, T=3, H=2)
    with pytest.raises(error, match=match):
        env.reset(seed=0)


def test_env_rejects_bad_forecaster_output_mid_episode():
    env = _env(lambda w, t, rng: w if t < 2 else w[:1], T=4, H=2)
    env.reset(seed=0)
    env.step(np.array([0.0]))
    with pytest.raises(ValueError, match=r"got shape \(1, 1\) at t=2"):
        env.step(np.array([0.0]))


def test_env_rejects_non_callable_forecaster():
    with pytest.raises(TypeError, match=r"`forecaster` must be None or callable, got str"):
        _env("perfect")


def test_env_forecaster_with_vector_demand():
    rng = np.random.default_rng(0)
    system = InputDrivenSystem(
        np.eye(2) * 0.9, np.eye(2), rng.normal(size=(2, 3)), np.eye(2), np.eye(2)
    )
    env = _env(PersistenceForecast(), demand=rng.normal(size=(12, 3)), T=4, H=3, system=system)
    obs, _ = env.reset(seed=0)
    obs, *_ = env.step(np.zeros(2))
    assert obs["forecast"].shape == (3, 3)
    np.testing.assert_array_equal(obs["forecast"], np.tile(env.real_demand[0], (3, 1)))


# -- hostile inputs ------------------------------------------------------------------------------


@pytest.mark.parametrize("sigma", [True, 1 + 0j, np.complex128(0.5), "0.5", np.array([0.5])])
def test_noisy_sigma_must_be_a_real_number(sigma):
    with pytest.raises(TypeError, match=r"`sigma` must be a real number"):
        NoisyForecast(sigma)


@pytest.mark.parametrize(
    ("window", "kind"),
    [(np.ones((3, 1), dtype=bool), "bool"), (np.ones(3, dtype=complex), "complex")],
)
@pytest.mark.parametrize(
    "forecaster", [PerfectForecast(), NoisyForecast(0.1), PersistenceForecast()]
)
def test_forecasters_reject_bool_and_complex_windows(window, kind, forecaster):
    with pytest.raises(TypeError, match=rf"`true_window` must be numeric \(real, not {kind}\)"):
        forecaster(window, 0, RNG(0))


def test_persistence_rejects_a_complex_history():
    with pytest.raises(TypeError, match=r"`history` must be numeric \(real, not complex\)"):
        PersistenceForecast()(np.ones((2, 1)), 1, RNG(0), history=np.ones((1, 1), dtype=complex))

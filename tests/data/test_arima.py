import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from battery_adv_env.data import (
    PAPER_ARIMA_HORIZON,
    PAPER_ARIMA_SEEDS,
    arima_params,
    arima_series,
    paper_arima_series,
)


def reference_arima(horizon, seed):
    """Written from the spec (the authors' ARIMA_gen with sample_n=1), with numpy scalars.

    (Their code keeps (1,)-shaped parameters, which NumPy >= 2.4 refuses to assign to s[t].)
    """
    rs = np.random.RandomState(seed)
    mu = rs.rand(1, 1)[0, 0]
    alpha = rs.rand(1, 1)[0, 0]
    beta = rs.rand(1, 1)[0, 0]
    sigma = 0.1 * rs.rand(1, 1)[0, 0]
    w = rs.randn(horizon) * sigma
    s = np.zeros(horizon) + 1  # s_0 = 1
    for t in range(1, len(w)):
        s[t] = mu + alpha * s[t - 1] + w[t] + beta * w[t - 1]
    return s, (mu, alpha, beta, sigma), w


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 200), st.integers(0, 2**32 - 1))
def test_bit_compatible_with_reference(horizon, seed):
    expected, _, _ = reference_arima(horizon, seed)
    got = arima_series(horizon, seed)
    assert got.shape == (horizon,)
    assert got.dtype == np.float64
    assert np.array_equal(got, expected)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_params_are_the_first_four_draws(seed):
    _, (mu, alpha, beta, sigma), _ = reference_arima(1, seed)
    assert tuple(arima_params(seed)) == (mu, alpha, beta, sigma)
    p = arima_params(seed)
    assert 0 <= p.mu < 1
    assert 0 <= p.alpha < 1
    assert 0 <= p.beta < 1
    assert 0 <= p.sigma < 0.1


@settings(max_examples=30, deadline=None)
@given(st.integers(2, 120), st.integers(0, 2**32 - 1))
def test_recursion_holds(horizon, seed):
    s = arima_series(horizon, seed)
    p = arima_params(seed)
    # The noise, from the generator after the four parameter draws.
    rs = np.random.RandomState(seed)
    rs.rand(4)
    w = p.sigma * rs.randn(horizon)
    assert s[0] == 1.0
    residual = s[1:] - p.mu - p.alpha * s[:-1]
    np.testing.assert_allclose(residual, w[1:] + p.beta * w[:-1], rtol=0, atol=1e-12)


def test_prefix_property_and_determinism():
    long = arima_series(80, 7)
    assert np.array_equal(arima_series(30, 7), long[:30])
    assert np.array_equal(arima_series(80, 7), long)
    assert not np.array_equal(arima_series(80, 8), long)
    assert np.array_equal(arima_series(1, 7), [1.0])


def test_global_random_state_untouched():
    # The legacy global state is exactly what must stay untouched.
    np.random.seed(123)  # noqa: NPY002
    before = np.random.get_state()[1].copy()  # noqa: NPY002
    arima_series(50, 3)
    arima_params(3)
    assert np.array_equal(np.random.get_state()[1], before)  # noqa: NPY002


def test_paper_series():
    series = paper_arima_series()
    assert PAPER_ARIMA_HORIZON == 50
    assert list(PAPER_ARIMA_SEEDS) == list(range(1, 11))
    assert len(series) == 10
    for seed, s in zip(range(1, 11), series, strict=True):
        assert np.array_equal(s, reference_arima(50, seed)[0])


@pytest.mark.parametrize(
    ("horizon", "exc", "match"),
    [
        (0, ValueError, r"`horizon` must be >= 1, got 0"),
        (-3, ValueError, r"`horizon` must be >= 1, got -3"),
        (1.5, TypeError, r"`horizon` must be an integer, got 1.5"),
        (True, TypeError, r"`horizon` must be an integer, got True"),
        ("10", TypeError, r"`horizon` must be an integer, got '10'"),
    ],
)
def test_bad_horizon(horizon, exc, match):
    with pytest.raises(exc, match=match):
        arima_series(horizon, 1)


@pytest.mark.parametrize(
    ("seed", "exc", "match"),
    [
        (-1, ValueError, r"`seed` must be in \[0, 2\*\*32 - 1\], got -1"),
        (2**32, ValueError, r"`seed` must be in \[0, 2\*\*32 - 1\], got 4294967296"),
        (1.0, TypeError, r"`seed` must be an integer, got 1.0"),
        (None, TypeError, r"`seed` must be an integer, got None"),
        (False, TypeError, r"`seed` must be an integer, got False"),
    ],
)
def test_bad_seed(seed, exc, match):
    with pytest.raises(exc, match=match):
        arima_series(10, seed)
    with pytest.raises(exc, match=match):
        arima_params(seed)


def test_numpy_integer_seed_accepted():
    assert np.array_equal(arima_series(np.int64(20), np.uint32(5)), arima_series(20, 5))


def _fresh_generator_series(horizon, seed):
    """The recursion on a freshly constructed RandomState (the published code's own way)."""
    rng = np.random.RandomState(seed)
    mu, alpha, beta = rng.rand(), rng.rand(), rng.rand()
    sigma = 0.1 * rng.rand()
    w = sigma * rng.randn(horizon)
    s = [1.0] * horizon
    for t in range(1, horizon):
        s[t] = mu + alpha * s[t - 1] + w[t] + beta * w[t - 1]
    return np.array(s)


def test_the_reseeded_generator_gives_the_fresh_generators_numbers_in_any_call_order():
    seeds = [0, 1, 7, 2**32 - 1, 123456789, 1, 0]
    for horizon, seed in zip([50, 3, 120, 50, 1, 50, 77], seeds, strict=True):
        got = arima_series(horizon, seed)
        assert np.array_equal(got, _fresh_generator_series(horizon, seed)), seed
        arima_params(seed + 1 if seed < 2**32 - 1 else 0)  # another seed in between changes nothing

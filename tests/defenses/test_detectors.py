"""Detectors: false-alarm rates on simulated residuals, CUSUM on a mean shift, quadratic forms."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.stats
from hypothesis import given, settings
from hypothesis import strategies as st

from battery_adv_env.defenses import (
    ChiSquareDetector,
    ConsistencyDetector,
    CusumDetector,
    NotFittedError,
)

W_LEN = 24
LAGS = np.abs(np.subtract.outer(np.arange(W_LEN), np.arange(W_LEN)))
SIGMA = 0.5**2 * 0.8**LAGS  # an AR(1) residual: sd 0.5, lag-1 correlation 0.8


def _gaussian(n: int, seed: int, cov: np.ndarray = SIGMA) -> np.ndarray:
    return np.random.default_rng(seed).multivariate_normal(np.zeros(cov.shape[0]), cov, size=n)


def _binomial_band(alpha: float, n: int, z: float = 4.0) -> float:
    return z * np.sqrt(alpha * (1 - alpha) / n)


@pytest.mark.parametrize("alpha", [0.05, 0.01])
def test_chi_square_false_alarm_rate_matches_the_target_with_the_true_covariance(alpha):
    det = ChiSquareDetector(W_LEN, covariance=SIGMA)
    r = _gaussian(20000, seed=1)
    rate = np.mean(det.score_samples(r, np.zeros_like(r)) > det.threshold(alpha))
    assert abs(rate - alpha) <= _binomial_band(alpha, r.shape[0])


def test_chi_square_false_alarm_rate_holds_with_a_fitted_ar1_covariance():
    realised = 10.0 + np.zeros((4000, W_LEN))
    det = ChiSquareDetector(W_LEN).fit(realised + _gaussian(4000, seed=2), realised)
    assert det.model.params["phi"][0] == pytest.approx(0.8, abs=0.01)
    assert det.model.params["scale"][0] == pytest.approx(0.5, rel=0.01)
    test = _gaussian(20000, seed=3)
    rate = np.mean(det.score_samples(10.0 + test, np.full_like(test, 10.0)) > det.threshold(0.05))
    assert abs(rate - 0.05) <= _binomial_band(0.05, 20000)


def test_chi_square_score_is_the_mahalanobis_distance_and_the_threshold_the_chi2_quantile():
    det = ChiSquareDetector(W_LEN, covariance=SIGMA)
    r = _gaussian(5, seed=4)
    expected = [float(x @ np.linalg.solve(SIGMA, x)) for x in r]
    np.testing.assert_allclose(det.score_samples(r, np.zeros_like(r)), expected, rtol=1e-10)
    assert det.score_samples(r[0], np.zeros(W_LEN)) == pytest.approx(expected[0], rel=1e-10)
    assert det.threshold(0.05) == pytest.approx(scipy.stats.chi2.ppf(0.95, W_LEN), rel=1e-12)


def test_calibrate_switches_to_the_empirical_quantile_of_the_held_out_scores():
    det = ChiSquareDetector(W_LEN, covariance=SIGMA)
    r = _gaussian(1000, seed=5)
    det.calibrate(r, np.zeros_like(r))
    scores = np.sort(det.score_samples(r, np.zeros_like(r)))
    assert det.threshold(0.1) == pytest.approx(np.quantile(scores, 0.9, method="higher"))
    with pytest.raises(ValueError, match=r"`false_alarm_rate` 0.0001 needs at least 10000"):
        det.threshold(1e-4)


def _loop_cusum(z: np.ndarray, k: float) -> float:
    up = down = best = 0.0
    for v in z:
        up, down = max(0.0, up + v - k), max(0.0, down - v - k)
        best = max(best, up, down)
    return best


def test_cusum_statistic_matches_pages_recursion_on_the_whitened_residual():
    det = CusumDetector(W_LEN, drift=0.3, covariance=SIGMA)
    r = _gaussian(6, seed=6)
    z = np.linalg.solve(np.linalg.cholesky(SIGMA), r.T).T
    np.testing.assert_allclose(
        det.score_samples(r, np.zeros_like(r)), [_loop_cusum(x, 0.3) for x in z]
    )


def test_cusum_model_threshold_gives_the_target_false_alarm_rate_on_fresh_null_windows():
    det = CusumDetector(48, covariance=np.eye(48), n_sim=20000, seed=0)
    null = np.random.default_rng(11).standard_normal((20000, 48))
    rate = np.mean(det.score_samples(null, np.zeros_like(null)) > det.threshold(0.05))
    assert abs(rate - 0.05) <= _binomial_band(0.05, 20000) + _binomial_band(0.05, 20000)


def test_cusum_detects_a_mean_shift_after_the_change_point():
    n, w, change, shift, k = 2000, 120, 60, 1.5, 0.5
    det = CusumDetector(w, drift=k, covariance=np.eye(w))
    h = det.threshold(0.01)
    r = np.random.default_rng(7).standard_normal((n, w))
    r[:, change:] += shift
    paths = det.paths(r)  # identity covariance: the residual is its own whitening
    crossed = paths > h
    assert crossed.any(axis=1).mean() >= 0.99
    first = np.argmax(crossed, axis=1)
    assert np.mean(first >= change) >= 0.95
    # Wald's approximation of the delay: about h / (shift - k) steps (plus overshoot)
    assert np.median(first - change) <= 2.0 * h / (shift - k) + 2


def test_consistency_detector_recovers_a_seasonal_naive_forecaster_and_flags_a_shift():
    rng = np.random.default_rng(8)
    n, L = 300, 48
    history = 15.0 + rng.standard_normal((n, L))
    naive = history[:, L - 24 : L]
    forecasts = naive + 0.1 * rng.standard_normal((n, 24))
    det = ConsistencyDetector(24, periods=(24,)).fit(forecasts, history)
    np.testing.assert_allclose(det.coef[0], [0.0, 1.0], atol=0.02)
    np.testing.assert_allclose(det.reference(history[:2])[..., 0], naive[:2], atol=0.05)
    assert det.lookback == 24
    assert det.evidence == "history"
    assert det.score_samples(forecasts[0] + 1.0, history[0]) > det.threshold(0.001)
    assert det.score_samples(forecasts[0], history[0]) < det.threshold(0.001)


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), relative=st.booleans(), known=st.booleans())
def test_quadratic_form_reproduces_the_statistic_of_a_tampered_forecast(seed, relative, known):
    rng = np.random.default_rng(seed)
    realised = 10.0 + rng.uniform(0, 5, size=(200, W_LEN))
    forecasts = realised * (1.0 + 0.03 * rng.standard_normal(realised.shape))
    det = ChiSquareDetector(W_LEN, relative=relative).fit(forecasts, realised)
    F, S, d = forecasts[0], realised[0], rng.standard_normal(W_LEN)
    form = det.quadratic_form(0.05, F, evidence=S if known else None)
    e = d - form.center
    if known:
        assert form.exact
        assert form.tau == det.threshold(0.05)
        assert det.score_samples(F + d, S) == pytest.approx(float(e @ form.W @ e), rel=1e-8)
    else:
        # the noncentrality lam = d' W d: the statistic's mean over the clean residual is k + lam
        lam = float(d @ form.W @ d)
        scale = np.abs(F) if relative else np.ones(W_LEN)
        model = det.model
        expected = float(np.sum(np.linalg.solve(model.chol, d / scale) ** 2))
        assert lam == pytest.approx(expected, rel=1e-8)
        assert not form.exact


def test_detection_rate_bound_holds_by_simulation_for_the_gaussian_model():
    det = ChiSquareDetector(W_LEN, covariance=SIGMA)
    form = det.quadratic_form(0.05, np.zeros(W_LEN), detection_rate=0.5)
    thr = det.threshold(0.05)
    assert scipy.stats.ncx2.sf(thr, W_LEN, form.tau) == pytest.approx(0.5, abs=1e-8)
    d = np.ones(W_LEN)
    d *= np.sqrt(form.tau / float(d @ form.W @ d))  # on the ellipsoid's boundary
    r = _gaussian(20000, seed=9) + d
    rate = np.mean(det.score_samples(r, np.zeros_like(r)) > thr)
    assert abs(rate - 0.5) <= _binomial_band(0.5, 20000)


def test_detectors_are_deterministic_and_leave_their_inputs_alone():
    r = _gaussian(300, seed=10)
    zeros = np.zeros_like(r)
    before = r.copy()
    a = CusumDetector(W_LEN).fit(r, zeros)
    b = CusumDetector(W_LEN).fit(r, zeros)
    assert a.threshold(0.05) == b.threshold(0.05)
    np.testing.assert_array_equal(a.score_samples(r, zeros), b.score_samples(r, zeros))
    np.testing.assert_array_equal(r, before)


def test_bad_input_raises_typed_errors_that_name_the_argument():
    det = ChiSquareDetector(W_LEN)
    with pytest.raises(NotFittedError, match=r"`detector` ChiSquareDetector\(window=24\) is not"):
        det.score_samples(np.zeros(W_LEN), np.zeros(W_LEN))
    with pytest.raises(NotFittedError, match="not fitted"):
        det.threshold(0.05)
    fitted = ChiSquareDetector(W_LEN, covariance=SIGMA)
    for bad in (1.5, 0.0, 1.0, float("nan")):
        with pytest.raises(ValueError, match=r"`false_alarm_rate` must be in \(0, 1\), got"):
            fitted.threshold(bad)
    with pytest.raises(TypeError, match="`false_alarm_rate` must be a real number"):
        fitted.threshold("0.05")
    with pytest.raises(ValueError, match="`covariance` must be positive definite"):
        ChiSquareDetector(2, covariance=[[1.0, 2.0], [2.0, 1.0]])
    with pytest.raises(ValueError, match="`covariance` must be symmetric"):
        ChiSquareDetector(2, covariance=[[1.0, 0.5], [0.0, 1.0]])
    with pytest.raises(ValueError, match=r"`covariance` must be \(w p, w p\)"):
        ChiSquareDetector(5, covariance=np.eye(3))
    with pytest.raises(ValueError, match="`covariance` must be one of"):
        ChiSquareDetector(W_LEN, covariance="diag").fit(np.ones((5, W_LEN)), np.zeros((5, W_LEN)))
    with pytest.raises(ValueError, match="'sample' needs more windows"):
        ChiSquareDetector(W_LEN, covariance="sample").fit(np.ones((5, W_LEN)), np.zeros((5, W_LEN)))
    with pytest.raises(ValueError, match=r"`forecasts` must have shape \(N, 24, 1\)"):
        fitted.score_samples(np.zeros(23), np.zeros(23))
    with pytest.raises(ValueError, match="`forecasts` and `realised` must hold as many windows"):
        fitted.score_samples(np.zeros((3, W_LEN)), np.zeros((2, W_LEN)))
    with pytest.raises(ValueError, match="`realised` must be finite"):
        fitted.score_samples(np.zeros(W_LEN), np.full(W_LEN, np.nan))
    rel = ChiSquareDetector(W_LEN, covariance=SIGMA, relative=True)
    with pytest.raises(ValueError, match="positive baseline"):
        rel.score_samples(np.ones(W_LEN), np.zeros(W_LEN))
    with pytest.raises(ValueError, match="`detection_rate` must be >= the clean alarm rate"):
        fitted.quadratic_form(0.05, np.zeros(W_LEN), detection_rate=0.01)
    with pytest.raises(ValueError, match="`drift` must be >= 0"):
        CusumDetector(W_LEN, drift=-1.0)
    with pytest.raises(TypeError, match="`relative` must be a bool"):
        ChiSquareDetector(W_LEN, relative=1)
    cons = ConsistencyDetector(24, periods=(24, 168))
    with pytest.raises(NotFittedError, match="not fitted"):
        cons.reference(np.ones((1, 168)))
    with pytest.raises(ValueError, match="`history` must hold at least 168 steps"):
        cons.fit(np.ones((3, 24)), np.ones((3, 100)))


@pytest.mark.parametrize("alpha", [0.05, 0.01])
def test_predict_alarms_at_the_false_alarm_rate_on_clean_windows(alpha):
    # scikit-learn's convention: predict gives the per-window decision, score_samples the score
    det = ChiSquareDetector(W_LEN, covariance=SIGMA)
    r = _gaussian(20000, seed=11)
    alarms = det.predict(r, np.zeros_like(r), false_alarm_rate=alpha)
    assert alarms.dtype == bool
    assert abs(alarms.mean() - alpha) <= _binomial_band(alpha, r.shape[0])
    chi2 = np.einsum("ij,ij->i", r, np.linalg.solve(SIGMA, r.T).T)
    np.testing.assert_array_equal(alarms, chi2 > scipy.stats.chi2.ppf(1 - alpha, W_LEN))
    assert det.predict(r[0], np.zeros(W_LEN), alpha) is bool(chi2[0] > det.threshold(alpha))


def test_fit_returns_the_detector_itself():
    realised = np.zeros((50, W_LEN))
    for det in (ChiSquareDetector(W_LEN), CusumDetector(W_LEN)):
        assert det.fit(realised + _gaussian(50, seed=12), realised) is det

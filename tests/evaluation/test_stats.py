import numpy as np
import pandas as pd
import pytest
import scipy.stats
from hypothesis import given, settings
from hypothesis import strategies as st

from battery_adv_env.evaluation.stats import (
    bootstrap_ci,
    mean_of_ratios,
    ratio_of_means,
    summarize,
    wilcoxon_p,
)


def _frame():
    # two series; hand-computed: original costs 2 and 6 (mean 4); cost attack 4 and 8 (mean 6)
    rows = []
    for s, (c0, c1, cr, u0, u1) in enumerate(
        [(2.0, 4.0, 3.0, 1.0, 2.0), (6.0, 8.0, 6.0, 3.0, 3.0)]
    ):
        rows.append(
            dict(
                dataset="d",
                controller="lqr",
                attack="original",
                delta=0.0,
                series=s,
                cost=c0,
                max_u=u0,
                l1_u=10.0,
            )
        )
        rows.append(
            dict(
                dataset="d",
                controller="lqr",
                attack="cost",
                delta=1.0,
                series=s,
                cost=c1,
                max_u=u1,
                l1_u=20.0,
            )
        )
        rows.append(
            dict(
                dataset="d",
                controller="lqr",
                attack="random",
                delta=1.0,
                series=s,
                cost=cr,
                max_u=u0,
                l1_u=10.0,
            )
        )
    return pd.DataFrame(rows)


def test_ratio_of_means_by_hand():
    out = summarize(_frame(), n_boot=50)
    cost = out[out["attack"] == "cost"].iloc[0]
    assert cost["cost_ratio"] == pytest.approx(6.0 / 4.0)  # (4 + 8) / (2 + 6)
    assert cost["cost_mean_ratio"] == pytest.approx((4 / 2 + 8 / 6) / 2)
    assert cost["max_u_ratio"] == pytest.approx(5.0 / 4.0)
    assert cost["l1_u_ratio"] == pytest.approx(2.0)
    assert cost["cost_mean"] == pytest.approx(6.0)
    rnd = out[out["attack"] == "random"].iloc[0]
    assert rnd["cost_ratio"] == pytest.approx(9.0 / 8.0)
    orig = out[out["attack"] == "original"].iloc[0]
    assert orig["cost_ratio"] == 1.0
    assert orig["max_u_ratio"] == 1.0


def test_ratio_functions():
    assert ratio_of_means([1.0, 3.0], [1.0, 1.0]) == pytest.approx(2.0)
    assert mean_of_ratios([1.0, 3.0], [1.0, 3.0]) == pytest.approx(1.0)
    assert np.isnan(ratio_of_means([1.0, 1.0], [1.0, -1.0]))


def test_summarize_p_value_matches_scipy():
    rng = np.random.default_rng(3)
    rows = []
    for s in range(10):
        base = rng.uniform(1, 2)
        for attack, cost in [
            ("original", base),
            ("cost", base + rng.uniform(0, 2)),
            ("random", base + rng.uniform(0, 2)),
        ]:
            rows.append(
                dict(
                    dataset="d",
                    controller="lqr",
                    attack=attack,
                    delta=0.0 if attack == "original" else 1.0,
                    series=s,
                    cost=cost,
                    max_u=1.0,
                    l1_u=1.0,
                )
            )
    df = pd.DataFrame(rows)
    out = summarize(df, n_boot=20)
    a = df[df["attack"] == "cost"].sort_values("series")["cost"].to_numpy()
    b = df[df["attack"] == "random"].sort_values("series")["cost"].to_numpy()
    expected = scipy.stats.wilcoxon(a, b).pvalue
    assert out[out["attack"] == "cost"]["p_value"].iloc[0] == pytest.approx(expected, rel=1e-12)
    assert np.isnan(out[out["attack"] == "random"]["p_value"].iloc[0])


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(6, 30))
def test_wilcoxon_matches_scipy(seed, n):
    rng = np.random.default_rng(seed)
    x, y = rng.normal(size=n), rng.normal(size=n)
    assert wilcoxon_p(x, y) == pytest.approx(scipy.stats.wilcoxon(x, y).pvalue, rel=1e-12)
    greater = scipy.stats.wilcoxon(x, y, alternative="greater").pvalue
    assert wilcoxon_p(x, y, alternative="greater") == pytest.approx(greater, rel=1e-12)


# scipy's default is an exhaustive permutation test here (slow): few examples
@settings(max_examples=6, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(1, 7), st.sampled_from(["two-sided", "less"]))
def test_wilcoxon_with_zero_differences_matches_scipy_default(seed, zeros, alternative):
    rng = np.random.default_rng(seed)
    x = rng.normal(size=10)
    y = x + np.concatenate([np.zeros(zeros), rng.normal(size=10 - zeros)])
    expected = scipy.stats.wilcoxon(x, y, alternative=alternative).pvalue
    assert wilcoxon_p(x, y, alternative=alternative) == pytest.approx(expected, rel=1e-12)


def test_wilcoxon_identical_samples_is_one():
    assert wilcoxon_p([1.0, 2.0, 3.0], [1.0, 2.0, 3.0]) == 1.0


def test_wilcoxon_ten_pairs_all_greater_is_exact_minimum():
    x = np.arange(10.0) + 1.5
    assert wilcoxon_p(x, np.arange(10.0)) == pytest.approx(2.0 / 2**10)


def test_bootstrap_ci_properties():
    rng = np.random.default_rng(0)
    orig = rng.uniform(1.0, 2.0, size=40)
    att = orig * rng.uniform(1.0, 1.5, size=40)
    point = ratio_of_means(att, orig)
    lo, hi = bootstrap_ci(att, orig, seed=1)
    assert lo < point < hi
    lo90, hi90 = bootstrap_ci(att, orig, level=0.9, seed=1)
    assert lo <= lo90 <= hi90 <= hi
    assert bootstrap_ci(att, orig, seed=1) == (lo, hi)  # seeded
    mlo, mhi = bootstrap_ci(att, orig, "mean_of_ratios", seed=1)
    assert mlo < mean_of_ratios(att, orig) < mhi
    # a constant per-series ratio has a degenerate interval
    assert bootstrap_ci(2 * orig, orig, "mean_of_ratios", seed=2) == pytest.approx((2.0, 2.0))


@pytest.mark.parametrize(
    ("call", "error", "match"),
    [
        (lambda: ratio_of_means([1.0, 2.0], [1.0]), ValueError, "same length"),
        (lambda: ratio_of_means([], []), ValueError, "at least one"),
        (lambda: ratio_of_means([np.nan], [1.0]), ValueError, "finite"),
        (lambda: ratio_of_means(["a"], [1.0]), TypeError, "numeric"),
        (lambda: mean_of_ratios([1.0], [0.0]), ValueError, "nonzero"),
        (lambda: bootstrap_ci([1.0], [1.0], "median"), ValueError, "statistic"),
        (lambda: bootstrap_ci([1.0], [1.0], level=1.5), ValueError, "level"),
        (lambda: bootstrap_ci([1.0], [1.0], n_boot=0), ValueError, "n_boot"),
        (lambda: bootstrap_ci([1.0], [1.0], seed=1.5), TypeError, "seed"),
        (lambda: bootstrap_ci([1.0], [0.0], "mean_of_ratios"), ValueError, "nonzero"),
        (lambda: wilcoxon_p([1.0], [2.0], alternative="up"), ValueError, "alternative"),
        (lambda: summarize([1, 2]), TypeError, "DataFrame"),
        (lambda: summarize(pd.DataFrame({"cost": [1.0]})), ValueError, "missing"),
    ],
)
def test_bad_inputs(call, error, match):
    with pytest.raises(error, match=match):
        call()


def test_summarize_needs_original_rows():
    df = _frame()
    with pytest.raises(ValueError, match="no 'original' rows"):
        summarize(df[df["attack"] != "original"], n_boot=5)

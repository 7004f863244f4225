import numpy as np
import pandas as pd
import pytest

from battery_adv_env import InputDrivenSystem
from battery_adv_env.data import arima_series
from battery_adv_env.evaluation.series import SeriesSet
from battery_adv_env.studies.paper.protocol import (
    PAPER_RESULTS,
    arima_set,
    paper_protocol,
    paper_series,
    pjm_sliding_windows,
)


def test_paper_settings():
    proto = paper_protocol()
    system = proto.system()
    assert isinstance(system, InputDrivenSystem)
    for mat, value in [
        (system.A, 1.0),
        (system.B, -1.0),
        (system.C, 1.0),
        (system.Q, 1.0),
        (system.R, 1.0),
    ]:
        assert mat.shape == (1, 1)
        assert mat[0, 0] == value
    assert proto.x0 == 1.0
    assert proto.norm == "l2"
    arima, pjm = proto.datasets["arima"], proto.datasets["pjm"]
    assert (arima.horizon, arima.deltas, arima.u_min, arima.u_max) == (
        50,
        (0.3, 1.0, 3.0),
        1.0,
        5.0,
    )
    assert (pjm.horizon, pjm.deltas, pjm.u_min, pjm.u_max) == (120, (2.0, 7.0, 20.0), 10.0, 30.0)
    assert arima.cost_attacks == ("cost", "random")
    assert arima.constraint_attacks == ("max_u", "l1_u", "random")
    assert proto.pjm_region == "AEP"
    assert [s.strftime("%Y-%m-%d %H:%M") for s in proto.pjm_starts] == [
        f"2015-{m:02d}-10 00:00" for m in range(1, 11)
    ]


def test_paper_results_are_the_published_numbers():
    assert PAPER_RESULTS["arima"][("cost", "cost")] == {0.3: 7.4, 1.0: 82.0, 3.0: 740.0}
    assert PAPER_RESULTS["pjm"][("cost", "cost")] == {2.0: 85.0, 7.0: 1000.0, 20.0: 8500.0}
    assert PAPER_RESULTS["arima"][("max_u", "max_u")] == {0.3: 4.6, 1.0: 15.0, 3.0: 47.0}
    assert PAPER_RESULTS["pjm"][("max_u", "max_u")] == {2.0: 5.5, 7.0: 20.0, 20.0: 53.0}
    assert PAPER_RESULTS["arima"][("l1_u", "l1_u")] == {0.3: 1.2, 1.0: 4.0, 3.0: 13.0}
    assert PAPER_RESULTS["pjm"][("l1_u", "l1_u")] == {2.0: 1.2, 7.0: 4.3, 20.0: 12.0}


def _authors_arima(seed, T=50):
    # the published ARIMA_gen with sample_n=1, s_0 = 1 (see battery_adv_env.data.arima)
    rng = np.random.RandomState(seed)
    mu, alpha, beta = rng.rand(), rng.rand(), rng.rand()
    sigma = 0.1 * rng.rand()
    w = sigma * rng.randn(T)
    s = np.ones(T)
    for t in range(1, T):
        s[t] = mu + alpha * s[t - 1] + w[t] + beta * w[t - 1]
    return s


def test_arima_series_are_the_papers():
    data = paper_series("arima")
    assert data.values.shape == (10, 50)
    assert data.ids == tuple(f"seed={s}" for s in range(1, 11))
    for k, seed in enumerate(range(1, 11)):
        np.testing.assert_allclose(data.values[k], _authors_arima(seed), rtol=0, atol=1e-12)
        np.testing.assert_array_equal(data.values[k], arima_series(50, seed))


def test_pjm_windows_are_the_raw_rows(pjm_dir):
    raw = pd.read_csv(pjm_dir / "AEP_hourly.csv", parse_dates=["Datetime"]).sort_values("Datetime")
    data = paper_series("pjm", data_path=pjm_dir)
    assert data.values.shape == (10, 120)
    for k in range(10):
        lo, hi = f"2015-{k + 1:02d}-10 00:00:00", f"2015-{k + 1:02d}-14 23:00:00"
        rows = raw[(raw["Datetime"] >= lo) & (raw["Datetime"] <= hi)]["AEP_MW"].to_numpy()
        np.testing.assert_array_equal(data.values[k], rows / 1000.0)
        assert data.starts[k] == pd.Timestamp(lo)
    assert data.times(3)[0] == pd.Timestamp("2015-04-10")
    assert len(data.times(3)) == 120


def test_sliding_windows_cover_every_start():
    idx = pd.date_range("2015-01-01", periods=30, freq="h")
    s = pd.Series(np.arange(30.0), index=idx)
    w = pjm_sliding_windows(series=s, hours=5, stride=1)
    assert w.values.shape == (26, 5)
    np.testing.assert_array_equal(w.values[:, 0], np.arange(26.0))
    np.testing.assert_array_equal(w.values[7], np.arange(7.0, 12.0))
    assert w.starts[7] == idx[7]
    lim = pjm_sliding_windows(series=s, hours=5, stride=4, start=idx[2], end=idx[20], limit=3)
    np.testing.assert_array_equal(lim.values[:, 0], [2.0, 6.0, 10.0])
    within = pjm_sliding_windows(series=s, hours=5, stride=4, start=idx[2], end=idx[20])
    assert within.values.max() <= 20.0
    assert within.values[-1, 0] == 14.0


def test_arima_set_and_subset():
    data = arima_set([3, 4, 5], horizon=20)
    assert data.values.shape == (3, 20)
    assert data.horizon == 20
    assert len(data) == 3
    sub = data.subset([2, 0])
    assert sub.ids == ("seed=5", "seed=3")
    np.testing.assert_array_equal(sub.values[0], arima_series(20, 5))
    np.testing.assert_array_equal(data.times(0), np.arange(20))
    assert not data.values.flags.writeable


@pytest.mark.parametrize(
    ("call", "error", "match"),
    [
        (lambda: paper_series("weather"), ValueError, "dataset"),
        (lambda: paper_protocol(seed="1"), TypeError, "seed"),
        (lambda: arima_set([]), ValueError, "seeds"),
        (lambda: arima_set([1], horizon=0), ValueError, "horizon"),
        (lambda: SeriesSet("x", np.ones(3), ("a",)), ValueError, "shape"),
        (lambda: SeriesSet("x", np.ones((2, 3)), ("a",)), ValueError, "ids"),
        (lambda: SeriesSet("", np.ones((1, 3)), ("a",)), TypeError, "name"),
        (lambda: SeriesSet("x", np.ones((1, 3)), ("a",), starts=()), ValueError, "starts"),
        (lambda: SeriesSet("x", np.full((1, 3), np.nan), ("a",)), ValueError, "finite"),
        (
            lambda: pjm_sliding_windows(series=pd.Series(np.ones(3)), hours=5),
            ValueError,
            "no window",
        ),
        (
            lambda: pjm_sliding_windows(series=pd.Series(np.ones(9)), hours=2, stride=0),
            ValueError,
            "stride",
        ),
        (lambda: pjm_sliding_windows(series=[1.0, 2.0], hours=1), TypeError, "Series"),
    ],
)
def test_bad_inputs(call, error, match):
    with pytest.raises(error, match=match):
        call()

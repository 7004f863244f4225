"""ForecastDetection: the scores are the detector's on the windows the operator sees."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from battery_adv_env import InputDrivenSystem
from battery_adv_env.attacks import RandomAttack
from battery_adv_env.control import LQRController
from battery_adv_env.defenses import (
    ChiSquareDetector,
    ConsistencyDetector,
    CusumDetector,
    NotFittedError,
)
from battery_adv_env.envs import BatteryStorageEnv
from battery_adv_env.envs.forecasters import DayAheadForecast
from battery_adv_env.wrappers import ForecastAttack, ForecastDetection

H, W_LEN, STEPS = 6, 4, 12
DEMAND = 15.0 + 3.0 * np.sin(np.arange(60) / 3.0)
CTRL = LQRController(InputDrivenSystem.paper(), H)


def _env(attack=None) -> BatteryStorageEnv:
    env = BatteryStorageEnv(
        demand=DEMAND, episode_length=STEPS, forecast_horizon=H, forecaster=DayAheadForecast()
    )
    return env if attack is None else ForecastAttack(env, attack)


def _rollout(env) -> tuple[list, list, list]:
    """Run an episode; return the forecasts shown, the infos and the realised demand."""
    obs, info = env.reset(seed=1, options={"window": 0})
    shown, infos, realised = [obs["forecast"].copy()], [info], []
    for _ in range(STEPS):
        obs, _, _, _, info = env.step(CTRL.plan(obs["state"], obs["forecast"]).u[0])
        shown.append(obs["forecast"].copy())
        infos.append(info)
        realised.append(info["demand"].copy())
    return shown, infos, realised


@pytest.mark.parametrize("detector_cls", [ChiSquareDetector, CusumDetector])
@pytest.mark.parametrize("attacked", [False, True])
def test_residual_detector_scores_the_current_hour_forecasts_against_the_realised_demand(
    detector_cls, attacked
):
    det = detector_cls(W_LEN, covariance=0.2 * np.eye(W_LEN))
    attack = RandomAttack(2.0, seed=0) if attacked else None
    shown, infos, realised = _rollout(ForecastDetection(_env(attack), det, 0.05))
    lead0 = np.array([f[0] for f in shown[:-1]])  # the forecast of hour t shown at step t
    R = np.array(realised)
    for t, info in enumerate(infos):
        if t < W_LEN:
            assert np.isnan(info["detector_score"])
            assert info["alarm"] is False
            continue
        expected = det.score_samples(lead0[t - W_LEN : t], R[t - W_LEN : t])
        assert info["detector_score"] == pytest.approx(expected, rel=1e-12)
        assert info["alarm"] == (expected > det.threshold(0.05))


def test_the_detector_sees_the_tampered_forecast_under_forecast_attack():
    det = ChiSquareDetector(W_LEN, covariance=0.2 * np.eye(W_LEN))
    _, clean, _ = _rollout(ForecastDetection(_env(), det, 0.05))
    _, attacked, _ = _rollout(ForecastDetection(_env(RandomAttack(3.0, seed=0)), det, 0.05))
    scores = [
        (a["detector_score"], b["detector_score"]) for a, b in zip(clean, attacked, strict=True)
    ]
    assert any(b > a for a, b in scores[W_LEN:])
    assert all(info["attack"] is not None for info in attacked)


def test_consistency_detector_scores_each_incoming_window_against_the_history():
    rng = np.random.default_rng(0)
    history = 15.0 + rng.standard_normal((200, 24))
    forecasts = history[:, :W_LEN] + 0.1 * rng.standard_normal((200, W_LEN))
    det = ConsistencyDetector(W_LEN, periods=(24,)).fit(forecasts, history)
    past = 15.0 + rng.standard_normal(24)
    env = ForecastDetection(_env(), det, 0.05, history=past)
    shown, infos, realised = _rollout(env)
    for t, info in enumerate(infos):
        hist = np.r_[past, np.ravel(realised[:t])][-24:]
        assert info["detector_score"] == pytest.approx(
            det.score_samples(shown[t][:W_LEN], hist), rel=1e-12
        )
    without = ForecastDetection(_env(), det, 0.05)
    assert np.isnan(without.reset(seed=1)[1]["detector_score"])


def test_seeded_episodes_are_deterministic():
    det = CusumDetector(W_LEN, covariance=0.2 * np.eye(W_LEN))
    a = [i["detector_score"] for i in _rollout(ForecastDetection(_env(), det, 0.05))[1]]
    b = [i["detector_score"] for i in _rollout(ForecastDetection(_env(), det, 0.05))[1]]
    np.testing.assert_array_equal(a, b)


def test_bad_input_raises_typed_errors_that_name_the_argument():
    good = ChiSquareDetector(W_LEN, covariance=np.eye(W_LEN))
    with pytest.raises(NotFittedError, match="`detector` ChiSquareDetector"):
        ForecastDetection(_env(), ChiSquareDetector(W_LEN), 0.05)
    with pytest.raises(TypeError, match=r"`detector` must be a battery_adv_env\.defenses Detector"):
        ForecastDetection(_env(), object(), 0.05)
    with pytest.raises(ValueError, match=r"`false_alarm_rate` must be in \(0, 1\), got 1.5"):
        ForecastDetection(_env(), good, 1.5)
    with pytest.raises(ValueError, match="`detector` must test 1-component demand"):
        ForecastDetection(_env(), ChiSquareDetector(2, covariance=np.eye(4)), 0.05)
    rng = np.random.default_rng(0)
    cons = ConsistencyDetector(8, periods=(8,)).fit(
        rng.normal(size=(40, 8)), rng.normal(size=(40, 8))
    )
    with pytest.raises(
        ValueError, match="`detector` window 8 must be <= the env's forecast window 6"
    ):
        ForecastDetection(_env(), cons, 0.05)
    cartpole = gym.make("CartPole-v1")
    with pytest.raises(TypeError, match="`env` must have a Dict observation space"):
        ForecastDetection(cartpole, good, 0.05)

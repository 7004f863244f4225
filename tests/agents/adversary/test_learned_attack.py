import json
import shutil

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from agents.adversary.learned_attack import LearnedAttack
from agents.adversary.learned_registry import (
    LEARNED_ATTACK,
    MODEL_ENV_VAR,
    find_model,
    register_learned_attack,
)
from agents.adversary.metadata import adversary_metadata, read_metadata
from battery_adv_env import InputDrivenSystem
from battery_adv_env.envs.adversary.env import AdversaryEnv
from battery_adv_env.envs.adversary.spaces import flat_observation
from battery_adv_env.evaluation.settings import AttackSettings, RunSettings

PAPER = InputDrivenSystem.paper()


@pytest.fixture(scope="module")
def attack(tiny_run):
    return LearnedAttack(tiny_run / "model.zip")


def test_save_and_load_give_the_same_actions(tiny_run, attack):
    from stable_baselines3 import PPO

    env = AdversaryEnv(delta=0.5, obs_loc=1.0, obs_scale=2.0)
    reloaded = PPO.load(tiny_run / "model.zip", device="cpu")
    for seed in range(5):
        obs, _ = env.reset(seed=seed)
        expected, _ = reloaded.predict(obs, deterministic=True)
        got = attack.action(env.base.states[0], env.base.forecast)
        np.testing.assert_array_equal(got, expected.astype(float))


def test_the_attack_inside_evaluate_matches_the_env_reward(attack):
    """Same observation, same action map: the attack's Delta J is the env's raw reward."""
    from battery_adv_env.data import arima_series

    env = AdversaryEnv(delta=0.5, obs_loc=1.0, obs_scale=2.0)
    obs, _ = env.reset(seed=0, options={"window": 7})
    action = attack.model.predict(obs, deterministic=True)[0]
    _, _, _, _, info = env.step(action)
    res = attack.perturb(1.0, arima_series(50, 7))
    np.testing.assert_allclose(res.forecast.ravel(), info["forecast"].ravel(), rtol=1e-15)


@settings(max_examples=25, deadline=None)
@given(
    S=arrays(np.float64, 50, elements=st.floats(-30, 30, allow_nan=False)),
    delta=st.floats(1e-3, 50.0),
)
def test_the_budget_is_respected_for_any_forecast(attack, S, delta):
    res = attack.with_delta(delta).perturb(1.0, S)
    assert np.linalg.norm(res.forecast - S) <= delta * (1 + 1e-12)
    assert res.size == pytest.approx(delta, rel=1e-12)
    # scored against the LQR it was trained on: Delta J = d' Psi d >= 0 (Eq. 7), never "failed"
    d = (res.forecast - S).ravel()
    psi = np.asarray(PAPER.lift(50).Psi)
    cancel = 1e-10 * max(1.0, abs(res.target_before))  # a difference of two costs
    assert res.target_after - res.target_before == pytest.approx(d @ psi @ d, rel=1e-7, abs=cancel)
    assert res.status == "ok"


def test_evaluate_runs_the_registered_learned_row_and_its_increase_is_exact(tiny_run):
    from battery_adv_env.evaluation import available_attacks, evaluate

    register_learned_attack()
    assert "learned" in available_attacks()
    S = np.stack([np.linspace(1.0, 2.0, 50), 1.0 + 0.1 * np.sin(np.arange(50.0))])
    df = evaluate(
        S,
        attacks=["learned"],
        deltas=[0.5, 2.0],
        attack_settings=AttackSettings(options={"learned_model": str(tiny_run)}),
        run_settings=RunSettings(keep_arrays=True),
    )
    rows = df[df["attack"] == "learned"]
    assert len(rows) == 4
    assert (rows["size"] <= rows["delta"] * (1 + 1e-12)).all()
    # against the LQR the cost increase is d' Psi d exactly (Eq. 7)
    psi = np.asarray(PAPER.lift(50).Psi)
    for _, row in rows.iterrows():
        d = row["forecast"].ravel() - S[row["series"]]
        assert row["cost_increase"] == pytest.approx(d @ psi @ d, rel=1e-8)
        assert row["target_after"] - row["target_before"] == pytest.approx(row["cost_increase"])


def test_the_learned_attack_works_in_the_forecast_attack_wrapper(attack):
    from battery_adv_env.envs import BatteryStorageEnv
    from battery_adv_env.wrappers import ForecastAttack

    env = ForecastAttack(BatteryStorageEnv(episode_length=50), attack.with_delta(0.3))
    obs, _ = env.reset(seed=0)
    for _ in range(3):
        true = env.unwrapped.forecast
        assert np.linalg.norm(obs["forecast"] - true) <= 0.3 * (1 + 1e-12)
        obs, *_, _info = env.step(np.array([1.0]))


def test_a_sequential_model_reads_the_time_from_its_step_counter():
    seen = []

    class Recorder:
        def predict(self, obs, deterministic=True):
            seen.append(float(obs[-1]))
            return np.ones(4, dtype=np.float32), None

    env = AdversaryEnv(mode="sequential", env_kwargs={"episode_length": 4})
    attack = LearnedAttack(Recorder(), metadata=env)
    for _ in range(6):
        attack.perturb(1.0, np.ones(4))
    assert seen == [0.0, 0.25, 0.5, 0.75, 1.0, 0.0]
    attack.reset()
    attack.perturb(1.0, np.ones(4))
    assert seen[-1] == 0.0


def test_the_observation_is_the_envs():
    class Recorder:
        obs = None

        def predict(self, obs, deterministic=True):
            Recorder.obs = obs
            return np.ones(50, dtype=np.float32), None

    env = AdversaryEnv(obs_loc=1.0, obs_scale=2.0)
    attack = LearnedAttack(Recorder(), metadata=env)
    S = np.linspace(0.0, 3.0, 50)
    attack.perturb([0.5], S)
    np.testing.assert_array_equal(
        Recorder.obs, flat_observation([0.5], S, 0, 50, loc=1.0, scale=2.0)
    )


def test_target_values_come_from_the_controller():
    from battery_adv_env.control import LQRController

    class Constant:
        def predict(self, obs, deterministic=True):
            return np.ones(50, dtype=np.float32), None

    ctrl = LQRController(PAPER, 50)
    attack = LearnedAttack(Constant(), metadata=AdversaryEnv(), controller=ctrl, delta=1.0)
    S = np.ones(50)
    res = attack.perturb(1.0, S)
    d = (res.forecast - S).ravel()
    assert res.target_before == pytest.approx(PAPER.cost(ctrl.plan(1.0, S).u, S, 1.0))
    assert res.target_after - res.target_before == pytest.approx(d @ PAPER.lift(50).Psi @ d)


def test_find_model_picks_the_nearest_budget_of_a_matching_victim(tiny_run, tmp_path):
    meta = read_metadata(tiny_run / "model.zip")
    for name, delta, victim in [("a", 0.5, "lqr"), ("b", 3.0, "lqr"), ("c", 1.0, "mpc")]:
        shutil.copy(tiny_run / "model.zip", tmp_path / f"{name}.zip")
        (tmp_path / f"{name}.json").write_text(json.dumps(dict(meta, delta=delta, victim=victim)))
    kw = {"horizon": 50, "p": 1, "norm": "l2"}
    assert find_model(tmp_path, victim="lqr", delta=1.0, **kw)[0].name == "a.zip"
    assert find_model(tmp_path, victim="lqr", delta=2.0, **kw)[0].name == "b.zip"
    assert find_model(tmp_path, victim="mpc", delta=9.0, **kw)[0].name == "c.zip"
    with pytest.raises(ValueError, match=r"no learned model for victim 'lqr' in .* horizon=120"):
        find_model(tmp_path, victim="lqr", delta=1.0, horizon=120, p=1, norm="l2")
    with pytest.raises(ValueError, match=r"'lqr' in .* fits horizon=50, p=1, norm='linf'"):
        find_model(tmp_path, victim="lqr", delta=1.0, horizon=50, p=1, norm="linf")
    with pytest.raises(FileNotFoundError, match=r"is neither a file nor a directory"):
        find_model(tmp_path / "nothing", victim="lqr", delta=1.0, **kw)


def test_the_factory_needs_a_model_source(monkeypatch, tiny_run):
    from battery_adv_env.control import LQRController
    from battery_adv_env.evaluation import AttackContext

    monkeypatch.delenv(MODEL_ENV_VAR, raising=False)
    ctx = AttackContext(LQRController(PAPER, 50), PAPER, 0.5, "l2", 0, {})
    with pytest.raises(ValueError, match=r"the 'learned' attack needs a model"):
        LEARNED_ATTACK.factory(ctx)
    monkeypatch.setenv(MODEL_ENV_VAR, str(tiny_run / "model.zip"))
    built = LEARNED_ATTACK.factory(ctx)
    assert isinstance(built, LearnedAttack)
    assert built.delta == 0.5


def test_bad_arguments_raise(tiny_run, tmp_path):
    meta = adversary_metadata(AdversaryEnv(), algo="ppo")
    with pytest.raises(
        TypeError, match=r"`model` must be a model path or have predict\(\), got int"
    ):
        LearnedAttack(3, metadata=meta)
    with pytest.raises(ValueError, match=r"`metadata` must be given for a loaded model"):
        LearnedAttack(attack_model(), metadata=None)
    with pytest.raises(ValueError, match=r"`norm` must be the model's norm 'l2'.*got 'linf'"):
        LearnedAttack(attack_model(), metadata=meta, norm="linf")
    with pytest.raises(ValueError, match=r"`delta` must be >= 0, got -1"):
        LearnedAttack(attack_model(), metadata=meta, delta=-1)
    with pytest.raises(ValueError, match=r"must have format 'battery-adv-adversary/1'"):
        LearnedAttack(attack_model(), metadata={"format": "x"})
    with pytest.raises(ValueError, match=r"lacks the keys \['rows'\]"):
        LearnedAttack(attack_model(), metadata={k: v for k, v in meta.items() if k != "rows"})
    with pytest.raises(FileNotFoundError, match=r"has no metadata file"):
        LearnedAttack(tmp_path / "model.zip")
    attack = LearnedAttack(attack_model(), metadata=meta)
    with pytest.raises(ValueError, match=r"`forecast` must have 50 time steps"):
        attack.perturb(1.0, np.ones(10))
    with pytest.raises(ValueError, match=r"`x0` must have shape \(1,\)"):
        attack.perturb([1.0, 2.0], np.ones(50))


def attack_model():
    class Constant:
        def predict(self, obs, deterministic=True):
            return np.ones(50, dtype=np.float32), None

    return Constant()

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from hypothesis import given, settings
from hypothesis import strategies as st

from agents.controller.policy import (
    CONTROLLER_FORMAT,
    RL_READY_STANDARD,
    ObservationNormalizer,
    RLController,
    make_controller_env,
)
from agents.controller.policy_attack import PolicyGradientAttack
from agents.controller.transfer import transfer_table
from battery_adv_env.envs.rl_standard import RL_READY_CONSTANTS
from battery_adv_env.wrappers import RLReady
from tests.agents.conftest import train_tiny_controller

ARIMA_ID = "BatteryAdv/BatteryStorageARIMA-v0"


@pytest.fixture(scope="module")
def controller_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("controller")
    return train_tiny_controller(out)


@pytest.fixture(scope="module")
def controller(controller_run):
    return RLController(controller_run.model_path)


def test_training_writes_the_model_metadata_and_clean_costs(controller_run):
    import json

    meta = json.loads(controller_run.metadata_path.read_text())
    assert meta["format"] == CONTROLLER_FORMAT
    assert meta["env_id"] == ARIMA_ID
    assert (meta["window"], meta["u_min"], meta["u_max"]) == (50, [1.0], [5.0])
    assert meta["eval"]["seeds"] == list(range(1, 11))
    c = RL_READY_CONSTANTS[ARIMA_ID]
    assert meta["normalisation"] == {
        "standard": RL_READY_STANDARD,
        "loc": c.loc,
        "unit": c.unit,
        "bound": c.bound,
    }
    assert meta["reward_scale"] == c.reward_scale
    assert controller_run.curve_path.read_bytes()[:4] == b"\x89PNG"
    assert list(controller_run.tensorboard_dir.rglob("events.out.tfevents.*"))


def test_act_equals_the_policy_through_the_rl_ready_standard(controller):
    wrapped = RLReady(gym.make(ARIMA_ID))
    assert isinstance(make_controller_env(ARIMA_ID), RLReady)
    raw = gym.make(ARIMA_ID)
    obs_w, _ = wrapped.reset(seed=0, options={"window": 3})
    obs_r, _ = raw.reset(seed=0, options={"window": 3})
    for _ in range(5):
        action, _ = controller.model.predict(obs_w, deterministic=True)
        obs_w, r_w, _, _, info_w = wrapped.step(action)
        obs_r, r_r, _, _, info_r = raw.step(controller.act(obs_r))
        # act runs the policy's float64 numpy copy, predict its float32 torch network
        np.testing.assert_allclose(info_r["action"], info_w["action"], rtol=1e-6)
        # RLReady's documented constant 1 / (T unit^2) (was a fixed 0.01 before RLReady)
        assert r_w == pytest.approx(r_r / 200)
        assert 1.0 <= info_r["action"][0] <= 5.0


def test_policy_input_is_the_rl_ready_observation(controller):
    env = RLReady(gym.make(ARIMA_ID))
    raw = gym.make(ARIMA_ID)
    obs, _ = env.reset(seed=0, options={"window": 7})  # demand leaves the box: clipping
    obs_r, _ = raw.reset(seed=0, options={"window": 7})
    for _ in range(30):
        np.testing.assert_array_equal(controller.policy_input(obs_r), obs)
        a = np.array([0.3], np.float32)
        np.testing.assert_allclose(controller.to_power(a), env.to_power(a)[0], rtol=1e-15)
        obs, *_ = env.step(a)
        obs_r, *_ = raw.step(controller.to_power(a))


def test_a_model_trained_before_rl_ready_keeps_its_normaliser(controller):
    meta = dict(controller.metadata)
    meta["normalisation"] = {"loc": 1.0, "scale": 2.0, "state_scale": 2.0, "clip": 100.0}
    old = RLController(controller.model, metadata=meta)
    assert isinstance(old.normalizer, ObservationNormalizer)
    obs = {"state": [3.0], "forecast": np.full((50, 1), 5.0), "time": [10]}
    np.testing.assert_allclose(old.policy_input(obs), [2.0] * 50 + [1.5, 0.2], rtol=1e-6)


def test_the_normalizer_follows_the_flattening_order():
    space = spaces.Dict(
        {
            "state": spaces.Box(-np.inf, np.inf, (1,)),
            "forecast": spaces.Box(-np.inf, np.inf, (2, 1)),
            "time": spaces.Box(0, 4, (1,), np.int64),
        }
    )
    norm = ObservationNormalizer(space, loc=1.0, scale=2.0, state_scale=4.0, clip=10.0)
    flat = spaces.flatten(space, {"state": [8.0], "forecast": [[3.0], [101.0]], "time": [2]})
    np.testing.assert_array_equal(norm(flat), np.array([1.0, 10.0, 2.0, 0.5], dtype=np.float32))


def test_the_policy_gradient_matches_finite_differences(controller):
    attack = PolicyGradientAttack(controller, delta=0.5)
    rng = np.random.default_rng(0)
    S = 1.0 + 0.3 * rng.standard_normal((50, 1))
    x0 = np.array([0.7])
    g = attack.gradient(x0, S, 4)
    eps = 1e-2
    for _ in range(3):
        v = rng.standard_normal((50, 1))
        v /= np.linalg.norm(v)
        up = controller.act({"state": x0, "forecast": S + eps * v, "time": [4]})[0]
        down = controller.act({"state": x0, "forecast": S - eps * v, "time": [4]})[0]
        fd = (up - down) / (2 * eps)
        assert float(np.sum(g * v)) == pytest.approx(fd, rel=2e-2, abs=1e-5)


@settings(max_examples=10, deadline=None)
@given(delta=st.floats(1e-2, 10.0), norm=st.sampled_from(["l2", "linf", "l1"]))
def test_the_policy_gradient_attack_respects_the_budget(controller, delta, norm):
    S = np.linspace(0.5, 2.0, 50)
    res = PolicyGradientAttack(controller, delta, norm).perturb(1.0, S)
    ord_ = {"l2": 2, "linf": np.inf, "l1": 1}[norm]
    assert np.linalg.norm(res.forecast - S, ord=ord_) <= delta * (1 + 1e-12)
    assert res.status in ("heuristic", "zero_gradient")
    assert res.target_after >= 0.0


def test_transfer_table_rows_and_ratios(controller):
    table = transfer_table(controller, deltas=[0.5], seeds=[1], attacks=["random", "policy_grad"])
    got = set(zip(table["victim"], table["attack"], strict=True))
    assert got == {
        ("mpc", "original"),
        ("mpc", "random"),
        ("rl", "original"),
        ("rl", "random"),
        ("rl", "policy_grad"),
    }
    clean = table[table["attack"] == "original"]
    assert (clean["cost_ratio"] == 1.0).all()
    assert (table["cost"] > 0).all()


def test_bad_arguments_raise(controller, tmp_path):
    meta = dict(controller.metadata)
    with pytest.raises(TypeError, match=r"`controller` must be an RLController, got str"):
        PolicyGradientAttack("mpc", 1.0)
    with pytest.raises(TypeError, match=r"`model` must be a model path or have predict\(\)"):
        RLController(3, metadata=meta)
    with pytest.raises(ValueError, match=r"`metadata` must have format 'battery-adv-controller/1'"):
        RLController(controller.model, metadata={"format": "x"})
    with pytest.raises(FileNotFoundError, match=r"`model` file .*model\.zip' does not exist"):
        RLController(tmp_path / "model.zip")
    (tmp_path / "model.zip").write_bytes(b"")
    with pytest.raises(FileNotFoundError, match=r"has no metadata file"):
        RLController(tmp_path / "model.zip")
    with pytest.raises(ValueError, match=r"`observation` must be a dict with 'state', 'forecast'"):
        controller.act({"state": [1.0]})
    with pytest.raises(
        ValueError, match=r"`normalisation` accepts the keys .* unknown \['scale'\]"
    ):
        make_controller_env(ARIMA_ID, normalisation={"scale": 2.0})

import json

import gymnasium as gym
import numpy as np
import pytest

import battery_adv_env.envs  # noqa: F401  (registers the ids)
from agents.controller.adversarial_training import AttackAugmentation, check_adversarial
from agents.controller.policy import RLController
from agents.controller.policy_attack import PolicyGradientAttack
from agents.controller.transfer import transfer_markdown, transfer_table
from battery_adv_env.attacks.base import steepest_unit
from tests.agents.conftest import train_tiny_controller

ARIMA_ID = "BatteryAdv/BatteryStorageARIMA-v0"


@pytest.fixture(scope="module")
def adversarial_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("controller_adv")
    return train_tiny_controller(out, adversarial={"delta_max": 1.0, "p_attack": 1.0})


@pytest.fixture(scope="module")
def adv_controller(adversarial_run):
    return RLController(adversarial_run.model_path)


def _episode(env, seed, steps=5):
    obs, info = env.reset(seed=seed, options={"window": 7})
    out = [(obs, info)]
    for _ in range(steps):
        obs, _, _, _, info = env.step(np.array([3.0]))
        out.append((obs, info))
    return out


def test_no_attack_leaves_the_episode_as_the_clean_env():
    clean = _episode(gym.make(ARIMA_ID), 3)
    mixed = _episode(AttackAugmentation(gym.make(ARIMA_ID), ("random",), 1.0, p_attack=0.0), 3)
    for (a, _), (b, info) in zip(clean, mixed, strict=True):
        np.testing.assert_array_equal(a["forecast"], b["forecast"])
        assert info["augmentation"] == (None, 0.0)


@pytest.mark.parametrize("name", ["random", "cost"])
def test_an_attacked_episode_spends_its_drawn_budget_on_every_window(name):
    env = AttackAugmentation(gym.make(ARIMA_ID), (name,), 2.0, p_attack=1.0)
    base = env.unwrapped
    obs, info = env.reset(seed=5, options={"window": 7})
    label, delta = info["augmentation"]
    assert label == name
    assert 0.0 < delta <= 2.0
    for _ in range(4):
        d = obs["forecast"] - base.forecast
        assert np.linalg.norm(d) == pytest.approx(delta, rel=1e-12)
        obs, _, _, _, _ = env.step(np.array([3.0]))


def test_the_cost_attack_is_theorem_1s_direction_of_the_lqr():
    env = AttackAugmentation(gym.make(ARIMA_ID), ("cost",), 2.0, p_attack=1.0)
    obs, info = env.reset(seed=1, options={"window": 2})
    d = (obs["forecast"] - env.unwrapped.forecast).reshape(-1)
    psi = env.unwrapped.system.lift(d.size).Psi
    w, v = np.linalg.eigh(psi)  # an independent eigendecomposition
    v1 = v[:, -1]
    assert abs(d @ v1) == pytest.approx(info["augmentation"][1], rel=1e-9)
    assert d @ psi @ d == pytest.approx(info["augmentation"][1] ** 2 * w[-1], rel=1e-9)


def test_the_draws_are_seeded():
    def draws(seed):
        env = AttackAugmentation(gym.make(ARIMA_ID), ("random", "cost"), 3.0, p_attack=0.5)
        return [env.reset(seed=seed + k)[1]["augmentation"] for k in range(6)]

    assert draws(10) == draws(10)
    assert draws(10) != draws(11)


def test_the_online_attack_follows_the_bound_policy(adv_controller):
    env = AttackAugmentation(gym.make(ARIMA_ID), ("online",), 1.0, p_attack=1.0)
    with pytest.raises(RuntimeError, match="bind"):
        env.reset(seed=0)
    env.bind(adv_controller)
    obs, info = env.reset(seed=0, options={"window": 3})
    base = env.unwrapped
    delta = info["augmentation"][1]
    g = PolicyGradientAttack(adv_controller, delta).gradient(obs["state"], base.forecast, 0)
    d = obs["forecast"] - base.forecast
    # the direction of the policy's input gradient (either sign), of norm delta
    unit = steepest_unit(g, "l2")
    assert abs(np.sum(d * unit)) == pytest.approx(delta, rel=1e-9)
    # ... checked against central finite differences of the policy's action
    h = 1e-3
    x = {"state": obs["state"], "time": [0]}

    def u(S):
        return float(adv_controller.act({**x, "forecast": S})[0])

    fd = np.zeros_like(base.forecast)
    for i in range(0, base.forecast.shape[0], 7):
        e = np.zeros_like(base.forecast)
        e[i] = h
        fd[i] = (u(base.forecast + e) - u(base.forecast - e)) / (2 * h)
    rows = np.arange(0, base.forecast.shape[0], 7)
    np.testing.assert_allclose(fd[rows], g[rows], rtol=1e-2, atol=1e-4 * np.abs(g).max())


def test_adversarial_training_records_its_options_and_loads(adversarial_run, adv_controller):
    meta = json.loads(adversarial_run.metadata_path.read_text())
    assert meta["adversarial"] == {
        "attacks": ["online", "cost", "random"],
        "delta_max": 1.0,
        "p_attack": 1.0,
    }
    assert adv_controller.act(
        {"state": [1.0], "forecast": np.full((50, 1), 3.0), "time": [0]}
    ).shape == (1,)


def test_the_transfer_table_has_the_adversarially_trained_victim(adv_controller):
    table = transfer_table(
        adv_controller, adversarial=adv_controller, deltas=[0.5], seeds=[1], attacks=["random"]
    )
    assert set(table["victim"]) == {"mpc", "rl", "rl_adv"}
    rl = table[table["victim"] == "rl"].drop(columns="victim").reset_index(drop=True)
    adv = table[table["victim"] == "rl_adv"].drop(columns="victim").reset_index(drop=True)
    # the same controller as both victims: the same numbers (seeded attacks)
    assert rl.equals(adv)
    md = transfer_markdown(table, adv_controller)
    assert "RL-adv cost x" in md
    assert md.count("\n|") >= 3


@pytest.mark.parametrize(
    ("options", "error", "match"),
    [
        ({"p_attack": 1.5}, ValueError, "p_attack"),
        ({"p_attack": float("nan")}, ValueError, "p_attack"),
        ({"delta_max": 0.0}, ValueError, "delta_max"),
        ({"delta_max": -1.0}, ValueError, "delta_max"),
        ({"attacks": ("fgsm",)}, ValueError, "attacks"),
        ({"attacks": "online"}, TypeError, "attacks"),
        ({"attacks": ()}, TypeError, "attacks"),
        ({"budget": 1}, ValueError, "budget"),
        ([("p_attack", 1)], TypeError, "adversarial"),
    ],
)
def test_bad_options_name_the_argument(options, error, match):
    with pytest.raises(error, match=match):
        check_adversarial(options)

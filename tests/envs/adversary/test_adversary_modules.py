"""AdversaryEnv's modules: the old import path, entry points, the reward and victim helpers."""

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from battery_adv_env.control import LQRController
from battery_adv_env.envs.adversary.env import AdversaryEnv
from battery_adv_env.envs.adversary.registry import ADVERSARY_ENV_IDS, register_adversary_envs
from tests.envs.adversary.helpers import PAPER

# -- the split into modules: old import path, entry points and the helpers ---------------------


def test_every_adversary_name_of_the_envs_package_is_the_defining_modules_object():
    import importlib

    facade = importlib.import_module("battery_adv_env.envs")
    names = sorted(
        [
            "ACTION_MAPS",
            "ADVERSARY_ENV_IDS",
            "ADVERSARY_TARGETS",
            "MODES",
            "AdversaryEnv",
            "default_reward_scale",
            "flat_observation",
            "perturbation_from_action",
            "register_adversary_envs",
        ]
    )
    owners = [
        "battery_adv_env.envs.adversary.env",
        "battery_adv_env.envs.adversary.spaces",
        "battery_adv_env.envs.adversary.reward",
        "battery_adv_env.envs.adversary.registry",
    ]
    assert set(names) <= set(facade.__all__)
    for name in names:
        defined = [m for m in owners if name in importlib.import_module(m).__all__]
        assert len(defined) == 1, name
        assert getattr(facade, name) is getattr(importlib.import_module(defined[0]), name)


def test_every_registered_id_loads_the_class_through_its_entry_point():
    from gymnasium.envs.registration import load_env_creator

    register_adversary_envs()
    for env_id in ADVERSARY_ENV_IDS:
        assert load_env_creator(gym.spec(env_id).entry_point) is AdversaryEnv


@settings(max_examples=30, deadline=None)
@given(
    arrays(np.float64, st.tuples(st.integers(1, 6), st.integers(1, 3)), elements=st.floats(-5, 5))
)
def test_running_targets_equal_their_definitions(u):
    from battery_adv_env.envs.adversary.reward import initial_target, next_running_target

    stages = np.arange(1.0, u.shape[0] + 1.0)
    for target, expected in [
        ("cost", 4.0 + stages.sum()),  # x0' Q x0 = 2^2, then the stage costs
        ("l1_u", float(np.abs(u).sum())),
        ("max_u", float(u.max())),
        ("min_u", float((-u).max())),
    ]:
        running = initial_target(target, PAPER, np.array([2.0]))
        for k in range(u.shape[0]):
            running = next_running_target(target, u[k], stages[k], running)
        assert running == pytest.approx(expected, rel=1e-12, abs=1e-12)
    assert np.isnan(initial_target("max_u", PAPER, [2.0]))


def test_one_shot_score_fast_lqr_path_equals_the_plan_and_rollout():
    from battery_adv_env.attacks.targets import evaluate_target, make_target
    from battery_adv_env.envs.adversary.victim import score_one_shot

    rng = np.random.default_rng(3)
    T = 9
    victim = LQRController(PAPER, T)
    x0, real = np.array([1.5]), 1.0 + rng.normal(size=(T, 1))
    S_hat = real + rng.normal(scale=0.3, size=(T, 1))
    for name in ("cost", "max_u", "min_u", "l1_u"):
        target = make_target(name, system=PAPER, controller=victim)
        fast, status = score_one_shot(target, victim, PAPER, x0, real, S_hat)
        slow, plan, _ = evaluate_target(target, victim, x0, real, S_hat)
        assert status == "optimal"
        assert fast == pytest.approx(float(slow), rel=1e-10, abs=1e-10)
        assert plan.status == "optimal"


def test_victim_and_inner_env_helpers_raise_typed_errors():
    from battery_adv_env.envs.adversary.victim import (
        build_victim,
        check_victim_api,
        resolve_battery_env,
    )

    base = resolve_battery_env("BatteryAdv/BatteryStorageARIMA-v0", {"episode_length": 6})
    assert base.episode_length == 6
    with pytest.raises(TypeError, match=r"`env_kwargs` must be a mapping, got list"):
        resolve_battery_env("BatteryAdv/BatteryStorageARIMA-v0", [1])
    with pytest.raises(ValueError, match=r"`env_kwargs` applies to an env id only"):
        resolve_battery_env(base, {"episode_length": 3})
    with pytest.raises(TypeError, match=r"`env` must be a BatteryStorageEnv .*got int"):
        resolve_battery_env(3, None)
    assert build_victim("lqr", base, 4).horizon == 4
    with pytest.raises(
        ValueError, match=r"`victim` must be 'lqr', 'mpc' or a controller, got 'pid'"
    ):
        build_victim("pid", base, None)
    with pytest.raises(ValueError, match=r"`horizon` must be >= 1, got 0"):
        build_victim("lqr", base, 0)
    with pytest.raises(ValueError, match=r"`horizon` applies to a victim given by name only"):
        build_victim(LQRController(PAPER, 4), base, 4)
    with pytest.raises(TypeError, match=r"`victim` must be 'lqr', 'mpc' or a controller, got int"):
        build_victim(42, base, None)
    with pytest.raises(TypeError, match=r"must have plan\(\) and horizon in one_shot mode"):
        check_victim_api(act_only_victim(), "one_shot", "cost", PAPER)
    assert check_victim_api(act_only_victim(), "sequential", "cost", PAPER) is None


def act_only_victim():
    class ActOnly:
        def act(self, obs):
            return np.zeros(1)

    return ActOnly()

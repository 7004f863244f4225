import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from battery_adv_env import InputDrivenSystem
from battery_adv_env.control import LQRController
from battery_adv_env.envs import BatteryStorageEnv
from battery_adv_env.envs.adversary import (
    ADVERSARY_ENV_IDS,
    AdversaryEnv,
    default_reward_scale,
    flat_observation,
    perturbation_from_action,
    register_adversary_envs,
)

ORD = {"l2": 2, "linf": np.inf, "l1": 1}
PAPER = InputDrivenSystem.paper()

actions = arrays(
    np.float64,
    st.integers(1, 40),
    elements=st.floats(-1.0, 1.0, allow_nan=False, allow_subnormal=False),
)


def small_env(**kwargs):
    """A short ARIMA episode (T = H = 8) keeps the closed-loop tests fast."""
    kwargs.setdefault("env_kwargs", {"episode_length": 8})
    return AdversaryEnv(env="BatteryAdv/BatteryStorageARIMA-v0", **kwargs)


# -- the action map ------------------------------------------------------------------------------


@settings(max_examples=50, deadline=None)
@given(
    a=actions,
    delta=st.floats(1e-3, 1e3),
    norm=st.sampled_from(["l2", "linf", "l1"]),
    action_map=st.sampled_from(["sphere", "ball"]),
)
def test_the_budget_is_never_exceeded_and_the_sphere_map_uses_all_of_it(a, delta, norm, action_map):
    d = perturbation_from_action(a, delta, norm, action_map=action_map)
    size = np.linalg.norm(d, ord=ORD[norm])
    assert size <= delta
    if not np.any(a):
        assert not np.any(d)
        return
    expected = delta if action_map == "sphere" else delta * np.abs(a).max()
    assert size == pytest.approx(expected, rel=1e-12)
    # the direction is the action's: d is a positive multiple of a
    k = int(np.argmax(np.abs(a)))
    np.testing.assert_allclose(d, a * (d[k] / a[k]), rtol=1e-12, atol=1e-300)
    assert d[k] / a[k] > 0


@pytest.mark.parametrize("T", [50, 120])
def test_the_map_reaches_theorem_1s_optimum_exactly(T):
    _, v1 = PAPER.lift(T).dominant_eig()
    delta = 7.0
    d = perturbation_from_action(v1 / np.abs(v1).max(), delta)
    np.testing.assert_allclose(d, delta * v1, rtol=1e-13, atol=1e-15)


@settings(max_examples=30, deadline=None)
@given(
    u=arrays(np.float64, 6, elements=st.floats(-5, 5, allow_nan=False)).filter(
        lambda x: np.abs(x).max() > 1e-3
    ),
    r=st.floats(0.01, 1.0),
    norm=st.sampled_from(["l2", "linf", "l1"]),
)
def test_the_ball_map_is_onto_the_ball(u, r, norm):
    delta = 2.0
    unit = u / np.linalg.norm(u, ord=ORD[norm])
    target = r * delta * unit
    a = r * unit / np.abs(unit).max()
    np.testing.assert_allclose(
        perturbation_from_action(a, delta, norm, action_map="ball"), target, rtol=1e-12, atol=1e-14
    )


def test_out_of_box_actions_are_clipped_first():
    d = perturbation_from_action([3.0, 1.0], 1.0, action_map="ball")
    np.testing.assert_allclose(d, np.array([1.0, 1.0]) / np.sqrt(2.0), rtol=1e-15)


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"norm": "l3"}, ValueError, r"`norm` must be one of \('l2', 'linf', 'l1'\), got 'l3'"),
        ({"action_map": "cube"}, ValueError, r"`action_map` must be one of .*got 'cube'"),
        ({"delta": -0.1}, ValueError, r"`delta` must be >= 0, got -0.1"),
        ({"delta": "1"}, TypeError, r"`delta` must be a real number, got '1'"),
        ({"action": [np.nan]}, ValueError, r"`action` must be finite"),
        ({"action": ["a"]}, TypeError, r"`action` must be numeric"),
    ],
)
def test_bad_map_arguments_raise(kwargs, error, match):
    args = {"action": [0.5], "delta": 1.0, "norm": "l2", "action_map": "sphere", **kwargs}
    with pytest.raises(error, match=match):
        perturbation_from_action(
            args["action"], args["delta"], args["norm"], action_map=args["action_map"]
        )


def test_flat_observation_layout_and_clip():
    obs = flat_observation([4.0], [[1.0], [7.0]], 3, 6, loc=1.0, scale=2.0, clip=2.5)
    assert obs.dtype == np.float32
    np.testing.assert_array_equal(obs, np.array([2.0, 0.0, 2.5, 0.5], dtype=np.float32))


def test_default_reward_scales_match_their_definitions():
    T, delta = 12, 0.7
    lifted = PAPER.lift(T)
    lam1 = np.linalg.eigvalsh(np.asarray(lifted.Psi))[-1]
    sigma1 = np.linalg.svd(np.linalg.solve(lifted.K, lifted.L), compute_uv=False)[0]
    assert default_reward_scale(PAPER, T, delta, "l2", "cost") == pytest.approx(delta**2 * lam1)
    assert default_reward_scale(PAPER, T, delta, "linf", "cost") == pytest.approx(
        T * delta**2 * lam1
    )
    assert default_reward_scale(PAPER, T, delta, "l1", "max_u") == pytest.approx(delta * sigma1)
    assert default_reward_scale(PAPER, T, delta, "l2", "l1_u") == pytest.approx(
        delta * sigma1 * np.sqrt(T)
    )


# -- one-shot mode -----------------------------------------------------------------------------


@settings(max_examples=25, deadline=None)
@given(a=arrays(np.float64, 50, elements=st.floats(-1, 1, allow_nan=False)))
def test_one_shot_reward_against_the_lqr_is_the_quadratic_form_of_eq_7(a):
    env = AdversaryEnv(delta=0.8)
    _obs, info = env.reset(seed=3)
    _, reward, terminated, truncated, info = env.step(a.astype(np.float32))
    d = perturbation_from_action(a.astype(np.float32), 0.8).reshape(-1)
    lifted = PAPER.lift(50)
    lam1, _ = lifted.dominant_eig()
    expected = d @ np.asarray(lifted.Psi) @ d
    assert info["increase"] == pytest.approx(expected, rel=1e-9, abs=1e-9)
    assert reward == pytest.approx(expected / (0.64 * lam1), rel=1e-9, abs=1e-12)
    assert reward <= 1.0 + 1e-9
    assert (terminated, truncated) == (True, False)


def test_one_shot_reward_matches_an_independent_plan_against_the_mpc():
    from battery_adv_env.control import MPCController

    env = AdversaryEnv(victim="mpc", target="max_u", delta=1.0)
    _, info = env.reset(seed=0, options={"window": 4})
    a = np.sin(np.arange(50.0)).astype(np.float32)
    _, reward, _, _, info = env.step(a)
    from battery_adv_env.data import arima_series

    S = arima_series(50, 4)
    mpc = MPCController(PAPER, 50, u_min=1.0, u_max=5.0)
    d = perturbation_from_action(a, 1.0)
    before = mpc.plan(1.0, S).u.max()
    after = mpc.plan(1.0, S + d).u.max()
    assert info["target_before"] == pytest.approx(before, abs=1e-9)
    assert info["increase"] == pytest.approx(after - before, abs=1e-9)
    assert reward == pytest.approx((after - before) / env.reward_scale, abs=1e-9)
    np.testing.assert_allclose(info["forecast"].ravel(), S + d, rtol=1e-15)


def test_seeded_resets_are_reproducible_and_windows_are_drawn_from_the_list():
    env = AdversaryEnv(windows=[11, 12, 13])
    first = env.reset(seed=5)
    again = env.reset(seed=5)
    np.testing.assert_array_equal(first[0], again[0])
    assert first[1]["window"] == again[1]["window"]
    seen = {env.reset(seed=s)[1]["window"] for s in range(30)}
    assert seen == {11, 12, 13}
    _, info = env.reset(seed=0, options={"window": 99})
    assert info["window"] == 99


# -- sequential mode ----------------------------------------------------------------------------


def _closed_loop_cost(S_real, H, T, d_per_step, ctrl):
    """Receding-horizon episode of the paper's system, every window shifted by ``d``."""
    x, cost = 1.0, 1.0
    for t in range(T):
        window = S_real[t : t + H]
        plan = ctrl.plan(np.array([x]), window + d_per_step)
        u = float(np.clip(plan.u[0, 0], 1.0, 5.0))
        x = x - u + S_real[t]
        cost += x * x + u * u
    return cost


@pytest.mark.parametrize("victim", ["lqr", "mpc"])
def test_sequential_rewards_sum_to_the_closed_loop_cost_increase(victim):
    env = small_env(mode="sequential", victim=victim, delta=0.5)
    _, info = env.reset(seed=2)
    seed = info["window"]
    a = np.cos(np.arange(8.0)).astype(np.float32)
    total, done, steps = 0.0, False, 0
    while not done:
        _, r, done, truncated, step_info = env.step(a)
        total += r
        steps += 1
        assert truncated is False
    assert steps == 8
    from battery_adv_env.control import MPCController
    from battery_adv_env.data import arima_series

    S = arima_series(15, seed)
    ctrl = LQRController(PAPER, 8) if victim == "lqr" else MPCController(PAPER, 8, u_min=1, u_max=5)
    clean = _closed_loop_cost(S, 8, 8, 0.0, ctrl)
    attacked = _closed_loop_cost(S, 8, 8, perturbation_from_action(a, 0.5), ctrl)
    assert info["target_before"] == pytest.approx(clean, rel=1e-10)
    assert step_info["increase"] == pytest.approx(attacked - clean, rel=1e-9, abs=1e-9)
    assert total * env.reward_scale == pytest.approx(attacked - clean, rel=1e-9, abs=1e-9)


def test_sequential_max_u_rewards_telescope_to_the_episode_increase():
    env = small_env(mode="sequential", victim="mpc", target="max_u", delta=2.0)
    env.reset(seed=1)
    total, done = 0.0, False
    rng = np.random.default_rng(0)
    while not done:
        _, r, done, _, info = env.step(rng.uniform(-1, 1, 8).astype(np.float32))
        total += r
    assert total * env.reward_scale == pytest.approx(info["increase"], abs=1e-9)
    assert info["increase"] == pytest.approx(info["target_after"] - info["target_before"])


def test_a_zero_action_earns_nothing_in_both_modes():
    for mode in ("one_shot", "sequential"):
        env = small_env(mode=mode, victim="mpc")
        env.reset(seed=0)
        done, total = False, 0.0
        while not done:
            _, r, done, _, _ = env.step(np.zeros(8, dtype=np.float32))
            total += r
        assert total == 0.0


# -- registration and checkers --------------------------------------------------------------------


def test_registration_is_idempotent_and_ids_build():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        register_adversary_envs()
        register_adversary_envs()
    assert set(ADVERSARY_ENV_IDS) == {
        "BatteryAdv/AdversaryARIMA-OneShot-v0",
        "BatteryAdv/AdversaryARIMA-Sequential-v0",
        "BatteryAdv/AdversaryPJM-OneShot-v0",
        "BatteryAdv/AdversaryPJM-Sequential-v0",
    }
    env = gym.make("BatteryAdv/AdversaryARIMA-Sequential-v0", env_kwargs={"episode_length": 5})
    assert env.unwrapped.mode == "sequential"
    assert env.action_space.shape == (5,)


@pytest.mark.parametrize(
    "env_id", ["BatteryAdv/AdversaryARIMA-OneShot-v0", "BatteryAdv/AdversaryARIMA-Sequential-v0"]
)
def test_both_env_checkers_pass_without_warnings(env_id):
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    register_adversary_envs()
    env = gym.make(env_id, env_kwargs={"episode_length": 6}).unwrapped
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check_env(env)
        sb3_check_env(env)


def test_pjm_one_shot_id_reaches_the_optimum(pjm_dir):
    register_adversary_envs()
    env = gym.make("BatteryAdv/AdversaryPJM-OneShot-v0", env_kwargs={"data_path": pjm_dir})
    obs, info = env.reset(seed=0, options={"window": "2015-01-10 00:00"})
    assert obs.shape == (122,)
    assert abs(float(obs[1:121].mean())) < 3.0  # AEP load normalised by 15.5 GW and 2.6 GW
    _, v1 = PAPER.lift(120).dominant_eig()
    _, reward, _, _, info = env.step((v1 / np.abs(v1).max()).astype(np.float32))
    assert reward == pytest.approx(1.0, rel=1e-6)
    assert info["increase"] == pytest.approx(49.0 * PAPER.lift(120).dominant_eig()[0], rel=1e-6)


# -- errors -------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"mode": "closed"}, ValueError, r"`mode` must be one of .*got 'closed'"),
        ({"target": "cost2"}, ValueError, r"`target` must be one of .*got 'cost2'"),
        ({"victim": "pid"}, ValueError, r"`victim` must be 'lqr', 'mpc' or a controller"),
        ({"victim": 3}, TypeError, r"`victim` must be 'lqr', 'mpc' or a controller, got int"),
        ({"delta": 0.0}, ValueError, r"`delta` must be > 0, got 0.0"),
        ({"obs_scale": 0}, ValueError, r"`obs_scale` must be > 0, got 0"),
        ({"render_mode": "human"}, ValueError, r"`render_mode` must be None"),
        ({"env": 5}, TypeError, r"`env` must be a BatteryStorageEnv or its registered id"),
        ({"windows": []}, ValueError, r"`windows` must be a non-empty sequence or None"),
        ({"horizon": 60}, ValueError, r"the victim's horizon 60 must be <= the forecast window 50"),
        ({"action_map": "x"}, ValueError, r"`action_map` must be one of"),
    ],
)
def test_bad_arguments_raise(kwargs, error, match):
    with pytest.raises(error, match=match):
        AdversaryEnv(**kwargs)


def test_a_controller_instance_and_an_env_instance_are_accepted():
    base = BatteryStorageEnv(demand=np.linspace(1.0, 2.0, 30), episode_length=6)
    env = AdversaryEnv(env=base, victim=LQRController(PAPER, 4), delta=0.2)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (1 + 6 + 1,)
    assert env.action_space.shape == (4,)
    with pytest.raises(ValueError, match=r"`env_kwargs` applies to an env id only"):
        AdversaryEnv(env=base, env_kwargs={"episode_length": 3})
    with pytest.raises(ValueError, match=r"`horizon` applies to a victim given by name only"):
        AdversaryEnv(env=base, victim=LQRController(PAPER, 4), horizon=4)


def test_step_before_reset_after_the_end_and_with_a_wrong_shape_raise():
    env = small_env()
    with pytest.raises(RuntimeError, match=r"call reset\(\) before step\(\)"):
        env.step(np.zeros(8, dtype=np.float32))
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"`action` must have shape \(8,\), got \(3,\)"):
        env.step(np.zeros(3, dtype=np.float32))
    env.step(np.zeros(8, dtype=np.float32))
    with pytest.raises(RuntimeError, match=r"call reset\(\) before step\(\)"):
        env.step(np.zeros(8, dtype=np.float32))
    with pytest.raises(TypeError, match=r"`options` must be a dict or None, got list"):
        env.reset(options=[1])


# -- the split into modules: old import path, entry points and the helpers ---------------------


def test_every_public_name_of_the_old_module_is_the_defining_modules_object():
    import importlib

    facade = importlib.import_module("battery_adv_env.envs.adversary")
    assert sorted(facade.__all__) == sorted(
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
        "battery_adv_env.envs.adversary_env",
        "battery_adv_env.envs.adversary_spaces",
        "battery_adv_env.envs.adversary_reward",
        "battery_adv_env.envs.adversary_registry",
    ]
    for name in facade.__all__:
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
    from battery_adv_env.envs.adversary_reward import initial_target, next_running_target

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
    from battery_adv_env.attacks.targets import evaluate, make_target
    from battery_adv_env.envs.adversary_victim import score_one_shot

    rng = np.random.default_rng(3)
    T = 9
    victim = LQRController(PAPER, T)
    x0, real = np.array([1.5]), 1.0 + rng.normal(size=(T, 1))
    S_hat = real + rng.normal(scale=0.3, size=(T, 1))
    for name in ("cost", "max_u", "min_u", "l1_u"):
        target = make_target(name, system=PAPER, controller=victim)
        fast, status = score_one_shot(target, victim, PAPER, x0, real, S_hat)
        slow, plan, _ = evaluate(target, victim, x0, real, S_hat)
        assert status == "optimal"
        assert fast == pytest.approx(float(slow), rel=1e-10, abs=1e-10)
        assert plan.status == "optimal"


def test_victim_and_inner_env_helpers_raise_typed_errors():
    from battery_adv_env.envs.adversary_victim import (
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

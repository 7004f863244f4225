"""`BatteryStorageVectorEnv` against ``SyncVectorEnv`` of N single envs seeded the same way."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv

from battery_adv_env import InputDrivenSystem
from battery_adv_env.envs import (
    BatteryStorageEnv,
    BatteryStorageVectorEnv,
    NoisyForecast,
    PerfectForecast,
    PersistenceForecast,
)

PJM_ID = "BatteryAdv/BatteryStorage-v0"
ARIMA_ID = "BatteryAdv/BatteryStorageARIMA-v0"
DEMAND = 10.0 + 3.0 * np.sin(np.arange(40) / 3.0)


def _sync(num_envs, **kwargs):
    return SyncVectorEnv([lambda: BatteryStorageEnv(**kwargs) for _ in range(num_envs)])


def _assert_same(a, b, path="", rtol=0.0):
    """Equal values, dtypes and keys, recursively (dicts of arrays, arrays, scalars)."""
    if isinstance(a, dict):
        assert isinstance(b, dict), path
        assert a.keys() == b.keys(), (path, sorted(a), sorted(b))
        for key in a:
            _assert_same(a[key], b[key], f"{path}/{key}", rtol)
        return
    if isinstance(a, tuple):
        assert isinstance(b, tuple), path
        assert len(a) == len(b), path
        for k, (x, y) in enumerate(zip(a, b, strict=True)):
            _assert_same(x, y, f"{path}[{k}]", rtol)
        return
    a, b = np.asarray(a), np.asarray(b)
    assert a.dtype == b.dtype, (path, a.dtype, b.dtype)
    assert a.shape == b.shape, (path, a.shape, b.shape)
    if a.dtype == object or rtol == 0.0 or a.dtype.kind not in "fc":
        assert np.array_equal(a, b), (path, a, b)
    else:
        np.testing.assert_allclose(a, b, rtol=rtol, atol=1e-12, err_msg=path)


def _run_both(native, sync, steps, seed, rtol=0.0, options=None, action_scale=1.0):
    """Reset both with ``seed`` and drive them with the same random actions; compare all."""
    _assert_same(native.reset(seed=seed, options=options), sync.reset(seed=seed, options=options))
    rng = np.random.default_rng(seed)
    low, high = native.single_action_space.low, native.single_action_space.high
    low, high = np.where(np.isfinite(low), low, -3.0), np.where(np.isfinite(high), high, 3.0)
    resets = 0
    for _ in range(steps):
        span = (high - low) * action_scale
        actions = rng.uniform(low - span, high + span, size=native.action_space.shape)
        out_native, out_sync = native.step(actions), sync.step(actions)
        _assert_same(out_native, out_sync, rtol=rtol)
        resets += int(out_native[3].sum())
    return resets


# -- registration --------------------------------------------------------------------------------


def test_make_vec_uses_the_native_env_by_default_and_sync_on_request():
    native = gym.make_vec(ARIMA_ID, num_envs=3)
    sync = gym.make_vec(ARIMA_ID, num_envs=3, vectorization_mode="sync")
    assert type(native) is BatteryStorageVectorEnv
    assert isinstance(sync, SyncVectorEnv)
    assert native.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    assert native.num_envs == 3
    assert native.episode_length == 50
    assert native.observation_space == sync.observation_space
    assert native.action_space == sync.action_space
    assert native.single_observation_space == sync.single_observation_space
    assert native.spec.kwargs["vectorization_mode"] == "vector_entry_point"
    explicit = gym.make_vec(ARIMA_ID, num_envs=2, vectorization_mode="vector_entry_point")
    assert type(explicit) is BatteryStorageVectorEnv


def test_make_vec_passes_the_ids_kwargs_and_overrides(pjm_dir):
    native = gym.make_vec(PJM_ID, num_envs=2, data_path=pjm_dir, forecast_horizon=24)
    assert native.episode_length == 120
    assert native.forecast_horizon == 24
    assert native.demand_source.label == "pjm:AEP"
    assert native.single_action_space.low.tolist() == [10.0]


# -- equality with SyncVectorEnv over whole episodes, autoreset included ----------------------


@pytest.mark.parametrize("env_id", [ARIMA_ID, PJM_ID])
def test_registered_ids_match_sync_over_episodes(env_id, request):
    kwargs = {"episode_length": 7, "forecast_horizon": 5}
    if env_id == PJM_ID:
        kwargs["data_path"] = request.getfixturevalue("pjm_dir")
    native = gym.make_vec(env_id, num_envs=4, **kwargs)
    sync = gym.make_vec(env_id, num_envs=4, vectorization_mode="sync", **kwargs)
    assert _run_both(native, sync, steps=3 * 8 + 2, seed=11) == 4 * 3
    # unseeded resets continue each env's own generator
    assert _run_both(native, sync, steps=9, seed=None) == 4


@pytest.mark.parametrize(
    "kwargs",
    [
        {"forecaster": NoisyForecast(0.5)},
        {"forecaster": NoisyForecast(0.1, relative=True), "forecast_horizon": 9},
        {"forecaster": PersistenceForecast()},
        {"forecaster": PerfectForecast(), "u_min": 0.0, "u_max": 4.0},
        {"x_min": -2.0, "x_max": 2.0, "energy_budget": 30.0, "u_min": -5.0, "u_max": 12.0},
        {"forecast_horizon": 1, "x0": [0.5]},
    ],
    ids=["noisy", "noisy-relative", "persistence", "perfect-box", "bounds", "H=1"],
)
def test_forecasters_bounds_and_clipping_match_sync(kwargs):
    kw = {"demand": DEMAND, "episode_length": 6, "forecast_horizon": 4, **kwargs}
    native, sync = BatteryStorageVectorEnv(5, **kw), _sync(5, **kw)
    assert _run_both(native, sync, steps=20, seed=3, action_scale=0.3) == 5 * 3


def test_multivariate_system_matches_sync_to_rounding():
    system = InputDrivenSystem(
        A=[[0.9, 0.1], [0.0, 0.8]], B=[[-1.0, 0.0], [0.2, -0.5]], C=[[1.0], [0.5]],
        Q=[[1.0, 0.2], [0.2, 2.0]], R=[[0.5, 0.0], [0.0, 1.5]],
    )  # fmt: skip
    kw = {"system": system, "demand": DEMAND, "episode_length": 5, "u_min": 0.0, "u_max": 9.0}
    native, sync = BatteryStorageVectorEnv(3, **kw), _sync(3, **kw)
    _run_both(native, sync, steps=13, seed=5, rtol=1e-13, action_scale=0.2)


def test_seed_lists_windows_x0_and_reset_mask_match_sync():
    kw = {"demand": DEMAND, "episode_length": 4, "forecast_horizon": 3}
    native, sync = BatteryStorageVectorEnv(3, **kw), _sync(3, **kw)
    _assert_same(native.reset(seed=[4, 0, 9]), sync.reset(seed=[4, 0, 9]))
    unseeded = native.reset(seed=[None, 3, None])[0]["forecast"]
    _assert_same(unseeded[1], sync.reset(seed=3)[0]["forecast"][0])
    options = {"window": 2, "x0": [0.25]}
    _assert_same(native.reset(seed=1, options=options), sync.reset(seed=1, options=options))
    _assert_same(native.step(np.ones((3, 1))), sync.step(np.ones((3, 1))))
    mask = np.array([False, True, False])
    _assert_same(
        native.reset(options={"reset_mask": mask.copy()}),
        sync.reset(options={"reset_mask": mask.copy()}),
    )
    _run_both(native, sync, steps=0, seed=None)
    for _ in range(6):  # the envs are now out of step: env 1 ends one step later
        _assert_same(native.step(np.ones((3, 1))), sync.step(np.ones((3, 1))))


def test_per_env_windows_and_x0():
    env = BatteryStorageVectorEnv(3, demand=DEMAND, episode_length=4, forecast_horizon=2)
    obs, info = env.reset(seed=0, options={"window": [0, 5, 7], "x0": [[1.0], [2.0], [3.0]]})
    assert info["window"].tolist() == [0, 5, 7]
    assert obs["state"].ravel().tolist() == [1.0, 2.0, 3.0]
    assert np.array_equal(obs["forecast"][:, 0, 0], DEMAND[[0, 5, 7]])
    assert env.real_demand.shape == (3, 4 + 2 - 1, 1)


def test_observations_are_copies():
    env = BatteryStorageVectorEnv(2, demand=DEMAND, episode_length=3)
    obs, _ = env.reset(seed=0)
    obs["forecast"][:] = -1.0
    obs["state"][:] = -1.0
    obs2, *_ = env.step(np.zeros((2, 1)))
    assert obs2["forecast"].min() > 0.0
    assert env.time.tolist() == [1, 1]


def test_render_returns_one_frame_per_env():
    env = BatteryStorageVectorEnv(2, demand=DEMAND, episode_length=3, render_mode="rgb_array")
    assert BatteryStorageVectorEnv(2, demand=DEMAND, episode_length=3).render() is None
    env.reset(seed=0)
    env.step(np.zeros((2, 1)))
    frames = env.render()
    assert len(frames) == 2
    assert frames[0].ndim == 3
    assert frames[0].dtype == np.uint8


# -- bad input ----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("num_envs", "error", "match"),
    [
        (0, ValueError, r"`num_envs` must be >= 1, got 0"),
        (-2, ValueError, r"`num_envs` must be >= 1, got -2"),
        (2.0, TypeError, r"`num_envs` must be an integer, got 2.0"),
        (True, TypeError, r"`num_envs` must be an integer, got True"),
    ],
)
def test_bad_num_envs_raise(num_envs, error, match):
    with pytest.raises(error, match=match):
        BatteryStorageVectorEnv(num_envs, demand=DEMAND)
    with pytest.raises(error, match=match):
        gym.make_vec(ARIMA_ID, num_envs=num_envs)


def test_bad_env_kwargs_raise_as_for_the_single_env():
    with pytest.raises(ValueError, match=r"`episode_length` must be >= 1"):
        BatteryStorageVectorEnv(2, demand=DEMAND, episode_length=0)


@pytest.mark.parametrize(
    ("actions", "error", "match"),
    [
        (np.zeros((2, 1)), ValueError, r"`actions` must have shape \(3, 1\), got shape \(2, 1\)"),
        (np.zeros((3, 2)), ValueError, r"`actions` must have shape \(3, 1\), got shape \(3, 2\)"),
        (np.array([[0.0], [np.nan], [0.0]]), ValueError, r"`actions\[1\]` must be finite"),
        (np.array([["a"], ["b"], ["c"]]), TypeError, r"`actions` must be numeric"),
        (np.ones((3, 1), dtype=bool), TypeError, r"`actions` must be numeric"),
    ],
)
def test_bad_actions_raise(actions, error, match):
    env = BatteryStorageVectorEnv(3, demand=DEMAND, episode_length=3)
    env.reset(seed=0)
    with pytest.raises(error, match=match):
        env.step(actions)


def test_flat_actions_for_scalar_inputs_and_ignored_actions_of_reset_envs():
    env = BatteryStorageVectorEnv(2, demand=DEMAND, episode_length=1)
    env.reset(seed=0)
    _, _, _, truncated, _ = env.step([0.5, 1.5])
    assert truncated.tolist() == [True, True]
    _, reward, _, truncated, info = env.step(np.full((2, 1), np.nan))  # both autoreset
    assert reward.tolist() == [0.0, 0.0]
    assert not truncated.any()
    assert info["_time"].all()
    assert "demand" not in info


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"seed": -1}, ValueError, r"`seed`"),
        ({"seed": [1, 2]}, ValueError, r"`seed` given as a list must have num_envs=3 entries"),
        ({"seed": [1, 2, "x"]}, TypeError, r"`seed\[2\]`"),
        ({"options": {"bogus": 1}}, ValueError, r"unknown \['bogus'\]"),
        ({"options": [1]}, TypeError, r"`options` must be a dict"),
        ({"options": {"window": [1, 2]}}, ValueError, r"`options\['window'\]` given per env"),
        ({"options": {"window": 10**6}}, ValueError, r"`options\['window'\]` must start"),
        ({"options": {"x0": np.ones((2, 1))}}, ValueError, r"`options\['x0'\]` given per env"),
        ({"options": {"reset_mask": [True] * 3}}, TypeError, r"`options\['reset_mask'\]`"),
        ({"options": {"reset_mask": np.ones(2, bool)}}, ValueError, r"must have shape \(3,\)"),
        ({"options": {"reset_mask": np.zeros(3, bool)}}, ValueError, r"must select an env"),
    ],
)
def test_bad_reset_arguments_raise(kwargs, error, match):
    env = BatteryStorageVectorEnv(3, demand=DEMAND, episode_length=3)
    with pytest.raises(error, match=match):
        env.reset(**kwargs)


def test_step_and_views_before_reset_raise():
    env = BatteryStorageVectorEnv(2, demand=DEMAND, episode_length=3)
    with pytest.raises(RuntimeError, match=r"call reset\(\) before step\(\)"):
        env.step(np.zeros((2, 1)))
    with pytest.raises(RuntimeError, match=r"call reset\(\) before real_demand"):
        _ = env.real_demand
    assert "num_envs=2" in repr(env)


@pytest.mark.parametrize(
    "kwargs",
    [{}, {"u_min": [-2.0], "u_max": [3.0], "x_min": [-5.0], "x_max": [5.0], "x0": [0.5]}],
)
def test_the_vector_env_exposes_the_single_envs_limits_and_model(kwargs):
    kwargs = {"demand": DEMAND, "episode_length": 8, "forecast_horizon": 4, **kwargs}
    single = BatteryStorageEnv(**kwargs)
    vec = BatteryStorageVectorEnv(3, **kwargs)
    for name in ("u_min", "u_max", "x_min", "x_max", "x0"):
        np.testing.assert_array_equal(getattr(vec, name), getattr(single, name), err_msg=name)
    assert vec.energy_budget == single.energy_budget
    assert (vec.episode_length, vec.forecast_horizon) == (8, 4)
    assert vec.system is vec.template.system
    # the registered id's vector env carries the id's power box, as gym.make's env does
    made = gym.make_vec(ARIMA_ID, num_envs=2)
    np.testing.assert_array_equal(made.u_min, gym.make(ARIMA_ID).unwrapped.u_min)

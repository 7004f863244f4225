"""`MPCController.plan_batch` / `act_batch` against N separate `plan` / `act` calls."""

import numpy as np
import pytest

from battery_adv_env import InputDrivenSystem
from battery_adv_env.control import MPCConstraints, MPCController, PlanBatch
from battery_adv_env.control.mpc import batch_act
from battery_adv_env.control.mpc.batch import PARALLEL_MIN_BATCH
from battery_adv_env.envs import BatteryStorageVectorEnv

T = 12
PAPER = InputDrivenSystem.paper()


def _forecasts(N, T=T, seed=0, p=1):
    rng = np.random.default_rng(seed)
    t = np.arange(T)[None, :, None]
    phase = rng.uniform(0, 2 * np.pi, size=(N, 1, 1))
    return 17.0 + 5.0 * np.sin(t / 4.0 + phase) + rng.normal(scale=0.8, size=(N, T, p))


def _assert_plan_equal(got, want):
    np.testing.assert_allclose(got.u, want.u, rtol=0, atol=1e-9)
    np.testing.assert_allclose(got.x, want.x, rtol=0, atol=1e-9)
    assert got.status == want.status
    assert got.objective == pytest.approx(want.objective, rel=1e-12, abs=1e-9)
    assert got.info.keys() == want.info.keys()
    for key, value in want.info.items():
        if key == "multipliers" and value is not None:
            for name, arr in value.items():
                np.testing.assert_allclose(got.info[key][name], arr, rtol=0, atol=1e-9)
        elif isinstance(value, float):
            np.testing.assert_allclose(got.info[key], value, rtol=1e-9, atol=1e-12)
        else:
            assert got.info[key] == value, key


CASES = {
    "unconstrained": {},
    "box": {"u_min": 14.0, "u_max": 20.0},
    "box+energy": {"u_min": 10.0, "u_max": 30.0, "energy_budget": 190.0},
    "box+state": {"u_min": 0.0, "u_max": 30.0, "x_min": -3.0, "x_max": 3.0},
    # unreachable state bounds: the fast kernel fails and `plan` falls back (least violation)
    "infeasible": {"u_min": 16.0, "u_max": 17.0, "x_min": -0.5, "x_max": 0.5},
}


@pytest.mark.parametrize("N", [1, PARALLEL_MIN_BATCH + 1])
@pytest.mark.parametrize("kw", CASES.values(), ids=CASES.keys())
def test_plan_batch_equals_separate_plans(kw, N):
    # a batch solves cold: compare with cold plans, solver path ("iterations") included
    ctrl = MPCController(PAPER, T, warm_start=False, constraints=MPCConstraints(**kw))
    S = _forecasts(N, seed=N)
    x0s = np.linspace(-2.0, 2.0, N).reshape(N, 1)
    batch = ctrl.plan_batch(x0s, S)
    assert isinstance(batch, PlanBatch)
    assert len(batch) == N
    assert batch.u.shape == (N, T, 1)
    assert batch.x.shape == (N, T + 1, 1)
    for i in range(N):
        want = ctrl.plan(x0s[i], S[i])
        _assert_plan_equal(batch[i], want)
        np.testing.assert_allclose(batch.u[i], want.u, rtol=0, atol=1e-9)
        assert batch.status[i] == want.status
        assert batch.objective[i] == pytest.approx(want.objective, rel=1e-12)
    if "x_max" in kw and kw["x_max"] == 0.5:
        assert set(batch.status) == {"infeasible"}


def test_multivariate_system_and_reference_method():
    system = InputDrivenSystem(
        A=[[0.9, 0.1], [0.0, 0.8]], B=[[-1.0, 0.0], [0.2, -0.5]], C=[[1.0, 0.0], [0.5, 1.0]],
        Q=np.eye(2), R=[[0.5, 0.0], [0.0, 1.5]],
    )  # fmt: skip
    S = _forecasts(PARALLEL_MIN_BATCH, T=6, p=2) / 10.0
    x0s = np.random.default_rng(1).normal(size=(PARALLEL_MIN_BATCH, 2))
    for method, N in (("fast", PARALLEL_MIN_BATCH), ("reference", 2)):
        ctrl = MPCController(
            system,
            6,
            constraints=MPCConstraints(u_min=0.0, u_max=1.5),
            method=method,
            warm_start=False,
        )
        batch = ctrl.plan_batch(x0s[:N], S[:N])
        for i, plan in enumerate(batch):
            _assert_plan_equal(plan, ctrl.plan(x0s[i], S[i]))


def test_flat_shapes_lists_and_indexing():
    ctrl = MPCController(PAPER, T, constraints=MPCConstraints(u_min=10.0, u_max=30.0))
    S = _forecasts(3)
    batch = ctrl.plan_batch(np.ones(3), S[:, :, 0])
    same = ctrl.plan_batch(np.ones((3, 1)).tolist(), S.tolist())
    assert np.array_equal(batch.u, same.u)
    assert batch[-1] is batch[2]
    assert batch[np.int64(0)].status == "optimal"
    assert [p.status for p in batch] == list(batch.status)
    assert "N=3" in repr(batch)
    with pytest.raises(IndexError, match=r"`i` must be an integer in \[-3, 2\], got 3"):
        batch[3]


def test_inputs_are_copied_not_modified():
    ctrl = MPCController(PAPER, T, constraints=MPCConstraints(u_min=10.0, u_max=30.0))
    S, x0s = _forecasts(2), np.ones((2, 1))
    S_before = S.copy()
    batch = ctrl.plan_batch(x0s, S)
    S[:] = 0.0
    assert np.array_equal(batch[0].u, ctrl.plan(x0s[0], S_before[0]).u)


@pytest.mark.parametrize(
    ("x0s", "forecasts", "error", "match"),
    [
        (np.ones((3, 1)), np.ones((2, T, 1)), ValueError,
         r"`forecasts` must have shape \(3, 12, 1\) or \(3, 12\), got shape \(2, 12, 1\)"),
        (np.ones((2, 1)), np.ones((2, T + 1, 1)), ValueError, r"`forecasts` must have shape"),
        (np.ones((2, 2)), np.ones((2, T, 1)), ValueError,
         r"`x0s` must have shape \(2, 1\) or \(2,\), got shape \(2, 2\)"),
        (np.ones((0, 1)), np.ones((0, T, 1)), ValueError, r"`x0s` must have shape \(N, 1\) with N"),
        (np.ones((2, 1, 1)), np.ones((2, T, 1)), ValueError, r"`x0s` must have shape \(N, 1\)"),
        (np.array([[1.0], [np.nan]]), np.ones((2, T, 1)), ValueError, r"`x0s\[1\]` must be"),
        (np.ones((2, 1)), np.full((2, T, 1), np.inf), ValueError, r"`forecasts\[0\]` must be"),
        (np.ones((2, 1)), np.full((2, T, 1), 1e200), ValueError, r"`forecasts\[0\]`.*overflows"),
        (np.full((2, 1), 1e300), np.ones((2, T, 1)), ValueError, r"`x0s\[0\]`.*overflows"),
        (np.ones((2, 1)), "abc", TypeError, r"`forecasts`"),
        (np.ones((2, 1), dtype=bool), np.ones((2, T, 1)), TypeError, r"`x0s`"),
    ],
)  # fmt: skip
def test_bad_batches_raise_naming_the_argument(x0s, forecasts, error, match):
    ctrl = MPCController(PAPER, T, constraints=MPCConstraints(u_min=10.0, u_max=30.0))
    with pytest.raises(error, match=match):
        ctrl.plan_batch(x0s, forecasts)


# -- act_batch on the vector env --------------------------------------------------------------


ACT_CASES = {
    "box": {"u_min": 8.0, "u_max": 12.0},
    # a degenerate box at t = 1 fixes that input (code 4 of the warm start)
    "box+fixed": {
        "u_min": [[8.0], [10.0], [8.0], [8.0]],
        "u_max": [[12.0], [10.0], [12.0], [12.0]],
    },
    "box+energy (no warm start)": {"u_min": 8.0, "u_max": 12.0, "energy_budget": 41.0},
}


@pytest.mark.parametrize("replan", [True, False])
@pytest.mark.parametrize("kw", ACT_CASES.values(), ids=ACT_CASES.keys())
def test_act_batch_equals_per_env_act_over_episodes(replan, kw):
    N, H, horizon = PARALLEL_MIN_BATCH, 6, 4
    demand = 10.0 + 3.0 * np.sin(np.arange(60) / 3.0)
    env = BatteryStorageVectorEnv(
        N, demand=demand, episode_length=5, forecast_horizon=H, u_min=8.0, u_max=12.0
    )
    batch_ctrl = MPCController(PAPER, horizon, replan=replan, constraints=MPCConstraints(**kw))
    singles = [
        MPCController(PAPER, horizon, replan=replan, constraints=MPCConstraints(**kw))
        for _ in range(N)
    ]
    obs, _ = env.reset(seed=2)
    for _ in range(13):  # two episodes and the autoreset between them
        actions = batch_ctrl.act_batch(obs)
        want = np.stack(
            [
                ctrl.act({key: value[i] for key, value in obs.items()})
                for i, ctrl in enumerate(singles)
            ]
        )
        np.testing.assert_allclose(actions, want, rtol=0, atol=1e-9)
        assert actions.shape == (N, 1)
        obs, *_ = env.step(actions)


@pytest.mark.parametrize("rounds", [0, 3])
def test_act_batch_warm_start_agrees_with_cold_plans_along_a_long_run(rounds, monkeypatch):
    """Re-planning every step: the warm-started actions are the cold kernel's, bounds active.

    With no correction rounds, the problems whose shifted active set is wrong
    go to the kernel; with them, the warm start solves (nearly) all.
    """
    monkeypatch.setattr(batch_act, "BATCH_WARM_ROUNDS", rounds)
    N, horizon = PARALLEL_MIN_BATCH + 3, 10
    rng = np.random.default_rng(7)
    demand = 17.0 + 6.0 * np.sin(np.arange(400) / 4.0) + rng.normal(scale=1.0, size=400)
    env = BatteryStorageVectorEnv(N, demand=demand, episode_length=30, forecast_horizon=horizon)
    ctrl = MPCController(PAPER, horizon, constraints=MPCConstraints(u_min=12.0, u_max=21.0))
    cold = MPCController(PAPER, horizon, constraints=MPCConstraints(u_min=12.0, u_max=21.0))
    obs, _ = env.reset(seed=0)
    active = 0
    for _ in range(40):
        actions = ctrl.act_batch(obs)
        plans = cold.plan_batch(obs["state"], obs["forecast"])
        np.testing.assert_allclose(actions, plans.u[:, 0], rtol=0, atol=1e-9)
        active += int(np.sum((plans.u <= 12.0 + 1e-9) | (plans.u >= 21.0 - 1e-9)))
        obs, *_ = env.step(actions)
    assert active > 100  # the bounds bind often: the warm start's active sets matter


@pytest.mark.parametrize(
    ("observation", "match"),
    [
        ({"state": np.ones((2, 1))}, r"`observation` must be a dict with 'state', 'forecast'"),
        ([1, 2], r"`observation` must be a dict"),
        (
            {"state": np.ones((2, 1)), "forecast": np.ones((2, 3, 1)), "time": np.zeros((2, 1))},
            r"`observation\['forecast'\]` must have shape \(N, H, 1\) with H >= horizon=4",
        ),
        (
            {"state": np.ones((2, 1)), "forecast": np.ones((2, 5, 1)), "time": np.zeros((3, 1))},
            r"`observation\['time'\]` must hold one step per env \(N=2\)",
        ),
        (
            {"state": np.ones((3, 1)), "forecast": np.ones((2, 5)), "time": np.zeros((2, 1))},
            r"`observation\['state'\]` must hold one state per env \(N=2\), got shape \(3, 1\)",
        ),
    ],
)
def test_bad_observations_raise(observation, match):
    with pytest.raises(ValueError, match=match):
        MPCController(PAPER, 4).act_batch(observation)

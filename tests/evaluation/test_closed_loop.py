import numpy as np
import pytest

from battery_adv_env import InputDrivenSystem
from battery_adv_env.attacks import RandomAttack
from battery_adv_env.control import LQRController, MPCConstraints, MPCController
from battery_adv_env.evaluation.closed_loop_evaluate import closed_loop_evaluate
from battery_adv_env.evaluation.engine import COLUMNS
from battery_adv_env.evaluation.receding_horizon import run_episode
from battery_adv_env.evaluation.settings import AttackSettings, RunSettings


def _manual_receding_horizon(system, ctrl, S, T, x0, lo, hi):
    """Plan on the true window (last value repeated past the end), apply u[0], step the dynamics."""
    H = ctrl.horizon
    padded = np.concatenate([S, np.repeat(S[-1:], H, axis=0)])
    x = np.array([x0], dtype=float)
    xs, us = [x], []
    for t in range(T):
        u = np.clip(ctrl.plan(x, padded[t : t + H]).u[0], lo, hi)
        x = system.A @ x + system.B @ u + system.C @ S[t]
        xs.append(x)
        us.append(u)
    return np.array(us), np.array(xs)


@pytest.mark.parametrize("kind", ["lqr", "mpc"])
def test_clean_episode_is_the_receding_horizon_loop(kind):
    system = InputDrivenSystem.paper()
    S = (1.2 + 0.3 * np.sin(np.arange(14.0) / 2)).reshape(-1, 1)
    if kind == "lqr":
        ctrl, lo, hi = LQRController(system, 5), -np.inf, np.inf
    else:
        ctrl, lo, hi = (
            MPCController(system, 5, constraints=MPCConstraints(u_min=1.0, u_max=1.4)),
            1.0,
            1.4,
        )
    ep = run_episode(S, ctrl, episode_length=10, x0=1.0, u_min=lo, u_max=hi)
    u, x = _manual_receding_horizon(system, ctrl, S, 10, 1.0, lo, hi)
    np.testing.assert_allclose(ep["u"], u, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(ep["x"], x, rtol=1e-10, atol=1e-12)
    expected = float(np.sum(x**2) + np.sum(u**2))
    assert ep["cost"] == pytest.approx(expected, rel=1e-12)
    assert ep["statuses"] == []
    assert set(ep["plan_statuses"]) == {"optimal"}


def test_attacked_episode_respects_the_budget_every_window():
    system = InputDrivenSystem.paper()
    S = 1.0 + 0.1 * np.arange(12.0)
    ep = run_episode(S, LQRController(system, 4), attack=RandomAttack(0.5, seed=3))
    assert ep["u"].shape == (12, 1)
    assert ep["sizes"].shape == (12,)
    np.testing.assert_allclose(ep["sizes"], 0.5, rtol=1e-9)
    clean = run_episode(S, LQRController(system, 4))
    assert ep["cost"] != clean["cost"]


def test_closed_loop_frame():
    S = 1.0 + 0.1 * np.sin(np.arange(30.0)).reshape(3, 10)
    df = closed_loop_evaluate(
        S,
        attacks=["random", "max_u"],
        deltas=[0.2, 0.5],
        controller="mpc",
        controller_options={"u_min": 0.5, "u_max": 3.0},
        horizon=4,
    )
    assert list(df.columns) == list(COLUMNS)
    assert len(df) == 3 * (1 + 2 * 2)
    assert set(df["setting"]) == {"closed_loop"}
    assert set(df["controller"]) == {"mpc"}
    attacked = df[df["attack"] != "original"]
    assert (attacked["size"] <= attacked["delta"] * (1 + 1e-9)).all()
    assert (df["max_u"] <= 3.0 + 1e-9).all()
    again = closed_loop_evaluate(
        S,
        attacks=["random", "max_u"],
        deltas=[0.2, 0.5],
        controller="mpc",
        controller_options={"u_min": 0.5, "u_max": 3.0},
        horizon=4,
    )
    np.testing.assert_array_equal(df["cost"], again["cost"])


@pytest.mark.parametrize(
    ("call", "error", "match"),
    [
        (lambda: run_episode(np.ones(5), "lqr"), TypeError, "controller"),
        (
            lambda: run_episode(
                np.ones(5), LQRController(InputDrivenSystem.paper(), 2), episode_length=6
            ),
            ValueError,
            "episode_length",
        ),
        (lambda: closed_loop_evaluate(np.ones((2, 5)), horizon=0), ValueError, "horizon"),
        (lambda: closed_loop_evaluate(np.ones((2, 5)), system=1), TypeError, "system"),
        (
            lambda: closed_loop_evaluate(np.ones((2, 5)), attack_settings=AttackSettings(seed="a")),
            TypeError,
            "seed",
        ),
        (
            lambda: closed_loop_evaluate(
                np.ones((2, 5)), attack_settings=AttackSettings(norm="l7")
            ),
            ValueError,
            "norm",
        ),
        (
            lambda: closed_loop_evaluate(np.ones((2, 5)), attack_settings=AttackSettings(seed=-1)),
            ValueError,
            "`seed` must be >=",
        ),
        (
            lambda: closed_loop_evaluate(np.ones((2, 5)), run_settings=RunSettings(n_jobs=0)),
            ValueError,
            "`n_jobs` must be",
        ),
        (
            lambda: closed_loop_evaluate(np.ones((2, 5)), attacks=["this:s"]),
            ValueError,
            r"'this:s'.*allow_import=True",
        ),
    ],
)
def test_bad_inputs(call, error, match):
    with pytest.raises(error, match=match):
        call()

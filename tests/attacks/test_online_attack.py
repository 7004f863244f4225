"""`OnlineAttack`: one jacobian row per step inside `ForecastAttack`, no look-ahead at demand."""

import numpy as np
import pytest

from battery_adv_env import InputDrivenSystem
from battery_adv_env.attacks import OnlineAttack
from battery_adv_env.control import LQRController, MPCConstraints, MPCController
from battery_adv_env.envs import BatteryStorageEnv
from battery_adv_env.evaluation.receding_horizon import run_episode
from battery_adv_env.wrappers import ForecastAttack
from tests.attacks.test_closed_loop_attack import PlanOnly, demand, paper_mpc


def attacked_episode(ctrl, S, T, attack, budget="window", u_min=0.5, u_max=1.6):
    """Run the env under ``ForecastAttack(attack)``; return the results and the applied u, x."""
    env = BatteryStorageEnv(
        system=ctrl.system, demand=S, episode_length=T, forecast_horizon=ctrl.horizon,
        u_min=u_min, u_max=u_max,
    )  # fmt: skip
    env = ForecastAttack(env, attack, budget=budget)
    obs, info = env.reset(seed=0, options={"window": 0})
    results = [info["attack"]]
    for _ in range(T):
        obs, _, _, _, info = env.step(ctrl.plan(obs["state"], obs["forecast"]).u[0])
        results.append(info["attack"])
    return results, env.unwrapped.actions, env.unwrapped.states


def test_the_perturbation_moves_the_first_action_most():
    """l2, m = 1: the candidates are +-delta J / ||J|| with J the first action's row."""
    ctrl = LQRController(InputDrivenSystem.paper(), 5)
    x0, S = np.array([0.4]), demand(5).reshape(5, 1)
    res = OnlineAttack(ctrl, 0.3).perturb(x0, S)
    h = 1e-4  # the LQR is linear: central differences are exact
    row = np.array([
        (ctrl.plan(x0, S + h * e).u[0, 0] - ctrl.plan(x0, S - h * e).u[0, 0]) / (2 * h)
        for e in np.eye(5).reshape(5, 5, 1)
    ])  # fmt: skip
    d = (res.forecast - S).reshape(-1)
    cos = float(d @ row) / (np.linalg.norm(d) * np.linalg.norm(row))
    assert abs(abs(cos) - 1.0) < 1e-9
    assert res.size == pytest.approx(0.3, rel=1e-12)
    assert res.size <= 0.3
    assert res.status == "ok"
    assert res.target_after > res.target_before


def test_the_score_is_the_predicted_cost_of_the_episode():
    """At t = 0 the cost score is x0'Qx0 + u0'Ru0 + the plan's cost from x1 on the window's rest."""
    ctrl = LQRController(InputDrivenSystem.paper(), 5)
    x0, S = np.array([0.4]), demand(5).reshape(5, 1)
    attack = OnlineAttack(ctrl, 0.3)
    res = attack.perturb(x0, S)

    def predicted(S_hat):
        u0 = ctrl.plan(x0, S_hat).u[0]
        x1 = x0 - u0 + S[0]
        tail = np.vstack([S[1:], S[-1:]])
        return float(x0 @ x0 + u0 @ u0 + ctrl.plan(x1, tail).objective)

    assert res.target_before == pytest.approx(predicted(S), rel=1e-12)
    assert res.target_after == pytest.approx(predicted(res.forecast), rel=1e-12)
    assert res.info["time"] == 0
    assert len(res.info["candidates"]) == 5  # 0, +-J / ||J||, +-1 / ||1||


def test_no_look_ahead_at_the_real_demand():
    """Two demands equal up to the last window of step 3: the first 4 perturbations agree."""
    ctrl, T, H = paper_mpc(), 8, 4
    a = demand(T + H - 1)
    b = a.copy()
    b[3 + H :] += 0.7  # unseen by the windows of steps 0 .. 3
    ra, _, _ = attacked_episode(ctrl, a, T, OnlineAttack(ctrl, 0.3))
    rb, _, _ = attacked_episode(ctrl, b, T, OnlineAttack(ctrl, 0.3))
    for t in range(4):
        np.testing.assert_array_equal(ra[t].forecast - a[t : t + H], rb[t].forecast - b[t : t + H])
    assert not np.array_equal(ra[5].forecast - a[5 : 5 + H], rb[5].forecast - b[5 : 5 + H])


@pytest.mark.parametrize("norm", ["l2", "linf", "l1"])
def test_budgets_inside_forecast_attack(norm):
    ctrl, T = paper_mpc(), 8
    results, _, _ = attacked_episode(ctrl, demand(), T, OnlineAttack(ctrl, 0.3, norm=norm))
    sizes = np.array([r.size for r in results[:T]])
    assert np.all(sizes <= 0.3)
    assert all(r.target_after >= r.target_before for r in results)
    episode, _, _ = attacked_episode(
        ctrl, demand(), T, OnlineAttack(ctrl, 0.3, norm=norm), budget="episode"
    )
    per = np.array([r.size for r in episode])
    total = {"l2": np.sqrt(np.sum(per**2)), "l1": np.sum(per), "linf": np.max(per)}[norm]
    assert total <= 0.3 * (1 + 1e-12)


def test_online_raises_the_realised_cost():
    ctrl, T, S = paper_mpc(), 8, demand()
    clean = run_episode(S, ctrl, episode_length=T, u_min=0.5, u_max=1.6)
    metric = {"cost": lambda ep: ep["cost"], "l1_u": lambda ep: float(np.abs(ep["u"]).sum())}
    for target, value in metric.items():
        attack = OnlineAttack(ctrl, 0.3, target=target)
        attacked = run_episode(S, ctrl, attack=attack, episode_length=T, u_min=0.5, u_max=1.6)
        assert value(attacked) > value(clean)
        assert set(attacked["statuses"]) <= {"ok", "no_increase", "zero_gradient"}


def test_history_targets_and_reset():
    ctrl, T = (
        MPCController(
            InputDrivenSystem.paper(), 4, constraints=MPCConstraints(u_min=0.5, u_max=2.5)
        ),
        6,
    )
    attack = OnlineAttack(ctrl, 0.3, target="max_u")
    results, u, _ = attacked_episode(ctrl, demand(), T, attack, u_max=2.5)
    assert [r.info["time"] for r in results] == list(range(T + 1))
    # the predicted episode holds the actions applied so far: its max u is at least theirs
    for t in range(1, T):
        assert results[t].target_before >= u[:t].max()
    attack.reset()
    assert attack.perturb(1.0, demand(4)).info["time"] == 0


def test_a_zero_jacobian_leaves_the_window_alone():
    res = OnlineAttack(paper_mpc(), 0.3).perturb(1.0, np.full(4, 9.0))  # every u at the bound
    assert res.status == "zero_gradient"
    assert res.size == 0.0


@pytest.mark.parametrize(
    ("make", "error", "pattern"),
    [
        (lambda: OnlineAttack(paper_mpc(), -0.1), ValueError, r"`delta` must be >= 0, got -0.1"),
        (lambda: OnlineAttack(paper_mpc(), float("nan")), ValueError, r"`delta` must be finite"),
        (lambda: OnlineAttack(PlanOnly(), 0.1), TypeError, r"`controller` must provide"),
        (lambda: OnlineAttack(paper_mpc(), 0.1, target="x"), ValueError, r"`target`"),
        (lambda: OnlineAttack(paper_mpc(), 0.1, lookahead=0), ValueError, r"`lookahead`"),
        (lambda: OnlineAttack(paper_mpc(), 0.1).perturb(1.0, np.ones(3)), ValueError, "forecast"),
    ],
)
def test_bad_arguments_raise_typed_errors(make, error, pattern):
    with pytest.raises(error, match=pattern):
        make()


def test_power_limits_in_the_wrong_order_are_refused_at_construction():
    ctrl = MPCController(
        InputDrivenSystem.paper(), 4, constraints=MPCConstraints(u_min=-1.0, u_max=1.0)
    )
    with pytest.raises(ValueError, match=r"`u_min` must be <= `u_max`, got u_min=5 and u_max=1"):
        OnlineAttack(ctrl, 0.5, u_min=5, u_max=1)

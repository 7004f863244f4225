"""The black-box teacher of the sequential adversary, its cloning and the budget feature."""

import json
import math

import numpy as np
import pytest
import scipy.linalg
from hypothesis import given, settings
from hypothesis import strategies as st

from agents.adversary.budget_feature import BudgetFeature, budget_entry
from agents.adversary.distill import clone_actor
from agents.adversary.learned_attack import LearnedAttack
from agents.adversary.teacher import (
    ACTION_GAIN,
    Episode,
    FeedbackFamily,
    check_teacher_env,
    lqr_pole,
    run_member,
    search_family,
    teacher_labels,
)
from agents.adversary.teacher_training import train_teacher_adversary
from agents.adversary.train import build_model
from agents.adversary.windows import make_adversary_env
from battery_adv_env import InputDrivenSystem
from battery_adv_env.envs.adversary.env import AdversaryEnv
from battery_adv_env.envs.adversary.spaces import perturbation_from_action

ARIMA = "BatteryAdv/AdversaryARIMA-Sequential-v0"


@pytest.fixture(scope="module")
def env():
    inner = make_adversary_env(ARIMA, split="train")
    return BudgetFeature(inner, inner.unwrapped.delta)


def _episodes(env, count, delta=1.0):
    windows = env.unwrapped.windows
    return [Episode(windows[i], delta, 10 + i) for i in range(count)]


def test_lqr_pole_is_the_closed_form_and_the_limit_of_the_riccati_recursion():
    assert lqr_pole(InputDrivenSystem.paper()) == pytest.approx((3 - math.sqrt(5)) / 2, abs=1e-12)
    A, B, Q, R = 0.9, 0.4, 2.0, 0.5
    P = Q
    for _ in range(2000):  # the finite-horizon recursion converges to the stabilising DARE root
        P = Q + A * P * A - (A * P * B) ** 2 / (R + B * P * B)
    pole = A - B * (B * P * A) / (R + B * P * B)
    sys = InputDrivenSystem(A=[[A]], B=[[B]], C=[[1.0]], Q=[[Q]], R=[[R]])
    assert lqr_pole(sys) == pytest.approx(pole, abs=1e-12)
    assert scipy.linalg.solve_discrete_are([[A]], [[B]], [[Q]], [[R]])[0, 0] == pytest.approx(P)


@settings(max_examples=30, deadline=None)
@given(
    sign=st.sampled_from([-1.0, 1.0]),
    a=st.floats(-5, 5),
    b=st.floats(-5, 5),
    x=st.floats(-50, 50),
    delta=st.floats(0.1, 30),
    rows=st.integers(1, 40),
)
def test_the_stretch_map_turns_a_member_into_its_geometric_perturbation(sign, a, b, x, delta, rows):
    member = FeedbackFamily(sign, a, b, r0=0.382)
    pre = member.pre_action(x, delta, rows)
    assert np.max(np.abs(pre)) == pytest.approx(ACTION_GAIN)
    r = pre[1] / pre[0] if rows > 1 else 0.5
    assert 0.382 - 1e-12 <= r <= 0.97 + 1e-12
    w = r ** np.arange(rows)
    d = perturbation_from_action(np.tanh(pre), delta, "l2", action_map="stretch")
    np.testing.assert_allclose(d, sign * delta * w / np.linalg.norm(w), rtol=1e-5, atol=1e-6)


def test_budget_feature_appends_the_budget_and_sets_it_per_episode(env):
    obs, info = env.reset(seed=3, options={"delta": 2.5})
    assert obs.shape == (env.unwrapped.observation_space.shape[0] + 1,)
    assert env.observation_space.contains(obs)
    assert obs[-1] == pytest.approx(math.log(2.5 / env.delta_ref), abs=1e-6)
    assert info["delta"] == 2.5
    assert env.unwrapped.delta == 2.5
    env.reset(seed=3, options={"delta": env.delta_ref})
    fixed = BudgetFeature(AdversaryEnv(delta=1.0, mode="sequential", reward_scale=2.0), 1.0)
    with pytest.raises(ValueError, match="relative reward"):
        fixed.reset(options={"delta": 2.0})
    with pytest.raises(ValueError, match="`delta` must be"):
        env.reset(options={"delta": -1.0})


def test_the_teacher_refuses_envs_its_family_cannot_drive():
    with pytest.raises(ValueError, match="sequential"):
        check_teacher_env(AdversaryEnv(delta=1.0))
    with pytest.raises(ValueError, match="'stretch'"):
        check_teacher_env(AdversaryEnv(delta=1.0, mode="sequential", action_map="sphere"))
    with pytest.raises(ValueError, match="relative reward"):
        check_teacher_env(
            AdversaryEnv(delta=1.0, mode="sequential", action_map="stretch", reward_scale=1.0)
        )


def test_run_member_is_reproducible_and_its_return_grows_with_the_budget(env):
    member = FeedbackFamily(1.0, -20.0, 0.0, lqr_pole(env.unwrapped.system))
    small, large = (Episode(env.unwrapped.windows[5], d, 5) for d in (0.1, 1.0))
    first, obs, acts = run_member(env, member, small, record=True)
    assert run_member(env, member, small)[0] == first
    assert len(obs) == len(acts) == env.unwrapped.episode_length
    assert all(o[-1] == pytest.approx(math.log(0.1 / env.delta_ref), abs=1e-6) for o in obs)
    assert 0 < first < run_member(env, member, large)[0]


def test_the_search_never_returns_a_member_worse_than_its_start(env):
    eps = _episodes(env, 2)
    r0 = lqr_pole(env.unwrapped.system)
    start = FeedbackFamily(-1.0, -1.0, 0.0, r0)  # the search's initial mean
    start_score = np.mean([run_member(env, start, ep)[0] for ep in eps])
    rng = np.random.default_rng(0)
    best, score = search_family(env, -1.0, eps, rng, r0=r0, delta_ref=1.0, population=3,
                                iterations=2)  # fmt: skip
    assert score >= start_score - 1e-12
    assert score == pytest.approx(np.mean([run_member(env, best, ep)[0] for ep in eps]))


def test_labels_keep_the_better_member_per_episode(env):
    r0 = lqr_pole(env.unwrapped.system)
    members = [FeedbackFamily(1.0, -20.0, 0.0, r0), FeedbackFamily(-1.0, -20.0, 0.0, r0)]
    eps = _episodes(env, 2, delta=3.0)
    obs, acts, summary = teacher_labels(env, members, eps)
    T = env.unwrapped.episode_length
    assert obs.shape == (2 * T, env.observation_space.shape[0])
    assert acts.shape == (2 * T, env.unwrapped.rows)
    for k, returns in zip(summary["chosen"], summary["returns"], strict=True):
        assert returns[k] == max(returns)
    first = members[summary["chosen"][0]].pre_action(float(obs[0, 0]) * env.unwrapped.obs_scale,
                                                     3.0, env.unwrapped.rows)  # fmt: skip
    np.testing.assert_allclose(acts[0], first, rtol=1e-6)


def test_cloning_fits_the_actor_mean_to_the_targets(env, tmp_path):
    rng = np.random.default_rng(1)
    k = env.unwrapped.rows
    obs = rng.standard_normal((512, env.observation_space.shape[0])).astype(np.float32)
    direction = rng.standard_normal(k)
    targets = np.sign(obs[:, :1]) * 4.0 * direction / np.abs(direction).max()  # a sign per state
    model = build_model("ppo", env, env.unwrapped, 0, tmp_path, None)
    losses = clone_actor(model, obs, targets, epochs=40, seed=0)
    assert losses[-1] < 0.2 * losses[0]
    mean = np.array([model.policy.get_distribution(model.policy.obs_to_tensor(o)[0])
                     .distribution.mean.detach().numpy()[0] for o in obs[:50]])  # fmt: skip
    cos = (
        np.sum(mean * targets[:50], 1)
        / np.linalg.norm(mean, axis=1)
        / np.linalg.norm(targets[:50], axis=1)
    )
    assert np.median(cos) > 0.95
    with pytest.raises(ValueError, match="same number"):
        clone_actor(model, obs, targets[:10])


def test_learned_attack_gives_a_budget_reading_model_its_budget():
    seen = []

    class Recorder:
        def predict(self, obs, deterministic=True):
            seen.append(obs)
            return np.ones(50, dtype=np.float32), None

    meta = AdversaryEnv(delta=0.5)
    attack = LearnedAttack(Recorder(), metadata=meta, delta=2.0)
    attack.perturb(1.0, np.ones(50))
    assert seen[-1].shape == (52,)
    attack.metadata["budget_ref"] = 0.5
    res = attack.perturb(1.0, np.ones(50))
    assert seen[-1].shape == (53,)
    assert seen[-1][-1] == budget_entry(2.0, 0.5)
    assert res.size == pytest.approx(2.0)


def test_train_teacher_adversary_writes_a_model_learned_attack_loads(tmp_path):
    res = train_teacher_adversary(ARIMA, out=tmp_path, cem_episodes=2, population=2,
                                  iterations=1, label_windows=2, budgets_per_window=1, epochs=2,
                                  progress=False)  # fmt: skip
    meta = json.loads(res.metadata_path.read_text())
    assert meta["budget_ref"] == meta["delta"] == 1.0
    assert meta["trainer"] == "teacher"
    assert res.metrics["labelled_episodes"] == 2
    assert res.metrics["steps"] == 2 * meta["episode_length"]
    attack = LearnedAttack(str(res.model_path), delta=3.0)
    out = attack.perturb(1.0, np.ones(meta["window"]))
    assert out.size == pytest.approx(3.0)
    with pytest.raises(ValueError, match="`budget_range`"):
        train_teacher_adversary(ARIMA, out=tmp_path, budget_range=(2.0, 1.0))
    with pytest.raises(ValueError, match="`epochs`"):
        train_teacher_adversary(ARIMA, out=tmp_path, epochs=0)

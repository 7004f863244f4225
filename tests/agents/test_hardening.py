"""Issue 8: target values of the learned attack, broken model files, what the "learned" entry
loads, victims without a model, clipped learning-curve bands, the agents' flags and seeds."""

import json
import shutil
import zipfile

import numpy as np
import pytest

from agents.adversary.learned_attack import LearnedAttack
from agents.adversary.learned_registry import LEARNED_ATTACK, MODEL_ENV_VAR, find_model
from agents.adversary.metadata import adversary_metadata, read_metadata
from agents.model_files import ModelFileError
from battery_adv_env import InputDrivenSystem
from battery_adv_env.envs.adversary.env import AdversaryEnv

PAPER = InputDrivenSystem.paper()
FIT = {"horizon": 50, "p": 1, "victim": "lqr", "norm": "l2", "delta": 1.0}


class Constant:
    """A policy with SB3's predict() that always returns the same action."""

    def __init__(self, action):
        self.action = np.asarray(action, dtype=np.float32)

    def predict(self, obs, deterministic=True):
        return self.action, None


# -- 2. target values and status ---------------------------------------------------------------
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_lqr_target_values_are_the_true_costs_of_the_two_plans(sign):
    from battery_adv_env.control import LQRController

    meta = adversary_metadata(AdversaryEnv(delta=0.7), algo="ppo")
    attack = LearnedAttack(Constant(sign * np.ones(50)), metadata=meta)  # no controller given
    rng = np.random.default_rng(3)
    S = 1.0 + 0.5 * rng.standard_normal(50)
    res = attack.perturb(0.8, S)
    S_hat = res.forecast
    lqr = LQRController(PAPER, 50)
    before = PAPER.cost(lqr.plan(0.8, S).u, S, 0.8)
    after = PAPER.cost(lqr.plan(0.8, S_hat).u, S, 0.8)  # the plan on S_hat, the real S
    assert res.target_before == pytest.approx(before, rel=1e-10)
    assert res.target_after == pytest.approx(after, rel=1e-10)
    assert res.status == "ok"  # Delta J = d' Psi d >= 0 against the LQR


def test_mpc_max_u_values_come_from_the_mpc_plans_and_set_the_status():
    from battery_adv_env.control import MPCConstraints, MPCController

    env = AdversaryEnv(delta=2.0, victim="mpc", target="max_u")
    mpc = MPCController(PAPER, 50, constraints=MPCConstraints(u_min=1.0, u_max=5.0))
    S = np.linspace(1.0, 3.0, 50)
    statuses = {}
    for sign in (1.0, -1.0):
        meta = json.loads(json.dumps(adversary_metadata(env, algo="ppo")))  # as read from a file
        res = LearnedAttack(Constant(sign * np.ones(50)), metadata=meta).perturb(1.0, S)
        before = float(mpc.plan(1.0, S).u.max())
        after = float(mpc.plan(1.0, res.forecast).u.max())
        assert (res.target_before, res.target_after) == pytest.approx((before, after), rel=1e-9)
        assert res.status == ("ok" if after >= before else "failed")
        statuses[sign] = res.status
    assert statuses == {1.0: "ok", -1.0: "failed"}  # more demand, more power; less, less


def test_without_a_victim_the_values_are_nan_and_the_status_says_heuristic():
    meta = adversary_metadata(AdversaryEnv(), algo="ppo")
    del meta["victim_spec"]
    res = LearnedAttack(Constant(np.ones(50)), metadata=meta).perturb(1.0, np.ones(50))
    assert np.isnan(res.target_before)
    assert np.isnan(res.target_after)
    assert res.status == "heuristic"


# -- 3. broken model files -------------------------------------------------------------------------
def _write_metadata(path, **changes):
    meta = adversary_metadata(AdversaryEnv(delta=0.5), algo="ppo")
    meta.update(changes)
    path.write_text(json.dumps(meta), encoding="utf-8")


def test_metadata_that_does_not_parse_raises_a_model_file_error_naming_it(tmp_path):
    from agents.controller.policy import RLController

    (tmp_path / "model.zip").write_bytes(b"")
    (tmp_path / "model.json").write_text('{"format": "battery-adv-adversary/1", ', encoding="utf-8")
    for call in (
        lambda: read_metadata(tmp_path / "model.zip"),
        lambda: LearnedAttack(tmp_path / "model.zip"),
        lambda: RLController(tmp_path / "model.zip"),
        lambda: find_model(tmp_path / "model.zip", **FIT),
    ):
        with pytest.raises(ModelFileError, match=r"model\.json' is not valid JSON") as info:
            call()
        assert str(tmp_path / "model.json") in str(info.value)
    (tmp_path / "model.json").write_text("[1, 2]", encoding="utf-8")
    with pytest.raises(ModelFileError, match=r"must hold a JSON object, got list"):
        read_metadata(tmp_path / "model.zip")


@pytest.mark.parametrize("content", ["no_data", "not_a_zip"])
def test_a_zip_without_sb3_data_raises_a_model_file_error_naming_it(tmp_path, content):
    from agents._extras import load_model

    model = tmp_path / "model.zip"
    if content == "no_data":
        with zipfile.ZipFile(model, "w") as archive:
            archive.writestr("readme.txt", "not a model")
    else:
        model.write_bytes(b"not a zip file at all")
    _write_metadata(tmp_path / "model.json")
    with pytest.raises(ModelFileError, match=r"is not an SB3 PPO model") as info:
        load_model(model, "ppo")
    assert str(model) in str(info.value)
    assert isinstance(info.value, ValueError)
    with pytest.raises(ModelFileError, match=r"model\.zip' is not an SB3 PPO model"):
        LearnedAttack(model)


# -- 4. what the "learned" entry loads from a directory -------------------------------------------
def _context(controller, options=None):
    from battery_adv_env.evaluation import AttackContext

    return AttackContext(controller, PAPER, 0.5, "l2", 0, options or {})


def test_a_directory_loads_neither_nested_models_nor_models_without_metadata(
    tiny_run, tmp_path, monkeypatch
):
    import agents._extras
    from battery_adv_env.control import LQRController

    nested = tmp_path / "runs" / "old"
    nested.mkdir(parents=True)
    shutil.copy(tiny_run / "model.zip", nested / "model.zip")
    shutil.copy(tiny_run / "model.json", nested / "model.json")
    shutil.copy(tiny_run / "model.zip", tmp_path / "bare.zip")  # no bare.json
    shutil.copy(tiny_run / "model.zip", tmp_path / "other.zip")
    (tmp_path / "other.json").write_text('{"format": "someone-else/1"}', encoding="utf-8")

    def never(*args, **kwargs):
        raise AssertionError("no model may be unpickled")

    monkeypatch.setattr(agents._extras, "load_model", never)
    monkeypatch.setenv(MODEL_ENV_VAR, str(tmp_path))
    with pytest.raises(ValueError, match=r"no learned model found in") as info:
        LEARNED_ATTACK.factory(_context(LQRController(PAPER, 50)))
    message = str(info.value)
    assert "bare.zip (no metadata file bare.json)" in message
    assert "runs/ (subdirectories are not searched)" in message
    assert "other.zip (`metadata` from" in message


def test_a_top_level_model_with_metadata_is_loaded_and_named_on_stderr(tiny_run, tmp_path, capsys):
    from battery_adv_env.control import LQRController

    shutil.copy(tiny_run / "model.zip", tmp_path / "adv.zip")
    shutil.copy(tiny_run / "model.json", tmp_path / "adv.json")
    ctx = _context(LQRController(PAPER, 50), {"learned_model": str(tmp_path)})
    attack = LEARNED_ATTACK.factory(ctx)
    assert attack.model_path == tmp_path / "adv.zip"
    err = capsys.readouterr().err
    assert f"loading {str(tmp_path / 'adv.zip')!r}" in err


# -- 5. a victim without a model ------------------------------------------------------------------
def test_the_factory_raises_attack_unavailable_for_a_victim_without_a_model(tiny_run):
    from battery_adv_env.control import MPCConstraints, MPCController
    from battery_adv_env.evaluation import AttackUnavailableError

    model = str(tiny_run / "model.zip")
    ctx = _context(
        MPCController(PAPER, 50, constraints=MPCConstraints(u_min=1.0, u_max=5.0)),
        {"learned_model": model},
    )
    with pytest.raises(AttackUnavailableError, match=r"no learned model for victim 'mpc'") as info:
        LEARNED_ATTACK.factory(ctx)
    assert model in str(info.value)
    assert "it was trained against 'lqr'" in str(info.value)


# -- 6. learning-curve bands --------------------------------------------------------------------
def test_the_evaluation_band_is_clipped_at_the_optimum(tmp_path):
    from agents.curves import learning_curve_figure

    (tmp_path / "eval").mkdir()
    # three episodes per evaluation: mean + std exceeds 1 where some episodes reach the optimum
    results = np.array([[0.2, 0.4, 0.6], [0.6, 1.0, 1.0], [0.9, 1.0, 1.0], [1.0, 1.0, 1.0]])
    np.savez(tmp_path / "eval" / "evaluations.npz", timesteps=[10, 20, 30, 40], results=results)

    def band_top(fig):
        (band,) = fig.axes[0].collections
        return max(path.vertices[:, 1].max() for path in band.get_paths())

    free = learning_curve_figure(tmp_path)
    assert band_top(free) == pytest.approx((results.mean(1) + results.std(1)).max())
    assert band_top(free) > 1.0
    clipped = learning_curve_figure(tmp_path, optimum=1.0)
    assert band_top(clipped) == 1.0
    (band,) = clipped.axes[0].collections
    low = min(path.vertices[:, 1].min() for path in band.get_paths())
    assert low == pytest.approx((results.mean(1) - results.std(1)).min())


# -- 7. flags and seeds --------------------------------------------------------------------------
def _one_line(capsys):
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert "Traceback" not in err[0]
    return err[0]


def _run(argv):
    from battery_adv_env.cli.main import main

    try:
        return main(argv)
    except SystemExit as exc:
        return exc.code


@pytest.mark.parametrize(
    ("argv", "flag", "says"),
    [
        (["--timesteps", "0"], "--timesteps", "must be >= 1, got 0"),
        (["--timesteps", "ten"], "--timesteps", "must be an integer, got 'ten'"),
        (["--seed", "-1"], "--seed", "must be >= 0, got -1"),
        (["--threads", "0"], "--threads", "must be >= 1, got 0"),
        (["--eval-freq", "0"], "--eval-freq", "must be >= 1, got 0"),
        (["--n-eval-episodes", "-2"], "--n-eval-episodes", "must be >= 1, got -2"),
        (["--delta", "-0.5"], "--delta", "must be >= 0, got -0.5"),
        (["--delta", "big"], "--delta", "must be a number, got 'big'"),
        (["--env", "Nope-v0"], "--env", "unknown env id 'Nope-v0'"),
        (["--env", "BatteryAdv/BatteryStorageARIMA-v0"], "--env", "not a AdversaryEnv one"),
    ],
)
def test_train_adversary_flags_are_checked_when_parsed(capsys, argv, flag, says):
    assert _run(["train-adversary", *argv]) == 2
    line = _one_line(capsys)
    assert line.startswith("battery-adv train-adversary: error: argument ")
    assert flag in line
    assert says in line


@pytest.mark.parametrize(
    ("argv", "flag", "says"),
    [
        (["--timesteps", "0"], "--timesteps", "must be >= 1, got 0"),
        (["--seed", "-3"], "--seed", "must be >= 0, got -3"),
        (["--threads", "-1"], "--threads", "must be >= 1, got -1"),
        (["--deltas", "1", "-1"], "--deltas", "must be >= 0, got -1"),
        (["--env", "BatteryAdv/AdversaryARIMA-OneShot-v0"], "--env", "not a BatteryStorageEnv"),
        (["--env", "Nope-v0"], "--env", "unknown env id 'Nope-v0'"),
    ],
)
def test_train_controller_flags_are_checked_when_parsed(capsys, argv, flag, says):
    assert _run(["train-controller", *argv]) == 2
    line = _one_line(capsys)
    assert line.startswith("battery-adv train-controller: error: argument ")
    assert flag in line
    assert says in line


def test_negative_seeds_raise_naming_seed(tmp_path):
    from agents.adversary.held_out import evaluate_model
    from agents.adversary.report import report_adversaries
    from agents.adversary.train import train_adversary
    from agents.controller.training import train_controller
    from agents.controller.transfer import report_controller

    calls = [
        lambda: train_adversary(timesteps=8, out=tmp_path, seed=-1),
        lambda: train_controller(timesteps=8, out=tmp_path, seed=-1),
        lambda: report_adversaries(tmp_path, seed=-1),
        lambda: report_controller(tmp_path, seed=-1),
        lambda: evaluate_model(Constant(np.ones(50)), AdversaryEnv(), seed=-1),
    ]
    for call in calls:
        with pytest.raises(ValueError, match=r"`seed` must be >= 0, got -1"):
            call()
    with pytest.raises(TypeError, match=r"`seed` must be an integer, got 1.5"):
        train_adversary(timesteps=8, out=tmp_path, seed=1.5)


def test_the_teacher_trainer_refuses_a_one_shot_id_in_one_line(capsys, tmp_path):
    argv = ["train-adversary", "--trainer", "teacher", "--out", str(tmp_path), "--no-progress"]
    assert _run([*argv, "--env", "BatteryAdv/AdversaryARIMA-OneShot-v0"]) == 2
    line = _one_line(capsys)
    assert "the teacher needs a sequential adversary env" in line
    assert _run(["train-adversary", "--trainer", "pgd"]) == 2
    assert "--trainer" in _one_line(capsys)


@pytest.mark.parametrize(
    ("argv", "says"),
    [
        (["train-controller", "--delta-max", "3"], "--delta-max needs --adversarial or --report"),
        (["train-controller", "--p-attack", "0.7"], "--p-attack needs --adversarial or --report"),
        (["train-adversary", "--settings", "arima-lqr-cost"], "--settings needs --report"),
        (
            ["train-adversary", "--trainer", "teacher", "--algo", "sac"],
            "--algo sac does not apply to --trainer teacher",
        ),
    ],
)
def test_flags_without_their_partner_are_refused_before_training(capsys, tmp_path, argv, says):
    assert _run([*argv, "--out", str(tmp_path / "run"), "--no-progress"]) == 2
    assert says in _one_line(capsys)
    assert not (tmp_path / "run").exists()


def test_a_learned_model_whose_metadata_describes_another_env_names_the_file(tiny_run, tmp_path):
    meta = json.loads((tiny_run / "model.json").read_text())
    meta["window"] = int(meta["window"]) + 2  # 2 more forecast entries than the model reads
    shutil.copy(tiny_run / "model.zip", tmp_path / "model.zip")
    (tmp_path / "model.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match=r"`model` file .*model\.zip' reads observations of shape"):
        LearnedAttack(tmp_path / "model.zip")

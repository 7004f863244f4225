"""The agents package's house order: old import paths, no import circles, no private imports."""

import ast
import importlib
from pathlib import Path

import pytest

import agents

ROOT = Path(agents.__file__).parent

#: The public names of agents.train and agents.rl_controller before the split.
OLD_TRAIN = [
    "REPORT_SETTINGS",
    "ReportSetting",
    "TrainResult",
    "add_agent_commands",
    "adversary_report",
    "compare_attacks",
    "default_hyperparams",
    "evaluate_model",
    "holdout_windows",
    "make_adversary_env",
    "plot_learning_curve",
    "render_report",
    "train_adversary",
    "ARIMA_EVAL_SEEDS",
    "ARIMA_TRAIN_START",
    "PJM_HOLDOUT_YEAR",
]
OLD_RL = [
    "CONTROLLER_FORMAT",
    "ControllerTrainResult",
    "ObservationNormalizer",
    "PolicyGradientAttack",
    "RLController",
    "controller_report",
    "make_controller_env",
    "train_controller",
    "transfer_table",
    "run_closed_loop",
    "TRANSFER_ATTACKS",
]
OLD_LEARNED = [
    "LEARNED_ATTACK",
    "METADATA_FORMAT",
    "MODEL_ENV_VAR",
    "LearnedAttack",
    "adversary_metadata",
    "find_model",
    "metadata_path",
    "read_metadata",
    "register_learned_attack",
    "victim_kind",
]


def _imports(path: Path) -> list[tuple[str, str]]:
    """(module, name) of every ``from agents... import name`` in a file, at any depth."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("agents"):
            out += [(node.module, a.name) for a in node.names]
        elif isinstance(node, ast.Import):
            out += [(a.name, "") for a in node.names if a.name.startswith("agents")]
    return out


@pytest.mark.parametrize(("module", "names"), [("train", OLD_TRAIN), ("rl_controller", OLD_RL)])
def test_every_old_name_still_imports_from_its_old_path(module, names):
    old = importlib.import_module(f"agents.{module}")
    for name in names:
        obj = getattr(old, name)
        home = getattr(obj, "__module__", None)
        if isinstance(home, str) and home.startswith("agents.") and home != old.__name__:
            assert getattr(importlib.import_module(home), name) is obj


def test_the_learned_attack_module_keeps_its_names_and_the_entry_point():
    from importlib.metadata import entry_points

    mod = importlib.import_module("agents.learned_attack")
    for name in OLD_LEARNED:
        assert hasattr(mod, name), name
    (point,) = [e for e in entry_points(group="battery_adv_env.attacks") if e.name == "learned"]
    assert point.value == "agents.learned_attack:LEARNED_ATTACK"
    assert point.load() is mod.LEARNED_ATTACK


def test_the_package_names_resolve_to_their_homes():
    from agents.learned_policy import LearnedAttack
    from agents.model_files import ModelFileError
    from agents.rl_policy import RLController

    assert agents.LearnedAttack is LearnedAttack
    assert agents.ModelFileError is ModelFileError
    assert agents.RLController is RLController
    for name in agents.__all__:
        assert getattr(agents, name) is not None


def test_the_old_policy_path_resolves_to_the_same_class():
    import agents.policies
    import agents.train

    cls = agents.train.TanhMeanPolicy
    assert cls is agents.policies.TanhMeanPolicy
    assert (cls.__module__, cls.__qualname__) == ("agents.policies", "TanhMeanPolicy")
    with pytest.raises(AttributeError, match=r"has no attribute 'Nope'"):
        agents.train.Nope  # noqa: B018


def test_no_module_imports_another_modules_private_names():
    bad = [
        (path.name, module, name)
        for path in ROOT.glob("*.py")
        for module, name in _imports(path)
        if name.startswith("_")
    ]
    assert bad == []


def test_the_agents_modules_import_no_circle_and_stay_small():
    graph = {}
    for path in ROOT.glob("*.py"):
        deps = {module for module, _ in _imports(path)} - {"agents"}
        graph[f"agents.{path.stem}"] = deps
        assert len(path.read_text(encoding="utf-8").splitlines()) <= 400, path.name

    def reach(start, seen):
        for dep in graph.get(start, ()):
            if dep not in seen:
                seen.add(dep)
                reach(dep, seen)
        return seen

    circles = sorted(m for m in graph if m in reach(m, set()))
    assert circles == []


def test_a_pickle_naming_the_old_policy_path_loads_the_class():
    import pickle

    import agents.policies

    old_reference = b"cagents.train\nTanhMeanPolicy\n."  # what models saved before the split hold
    assert pickle.loads(old_reference) is agents.policies.TanhMeanPolicy
    assert pickle.loads(pickle.dumps(agents.policies.TanhMeanPolicy)) is (
        agents.policies.TanhMeanPolicy
    )

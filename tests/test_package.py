"""The top-level package: lazily imported subpackages (checked in fresh interpreters)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import pytest

import battery_adv_env


def run_fresh(code: str) -> dict:
    """Run ``code`` in a fresh interpreter; it prints one JSON object, returned here."""
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    proc = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_subpackages_are_reachable_after_importing_the_package_and_imported_lazily():
    out = run_fresh(
        """
        import json, sys
        import battery_adv_env
        before = sorted(m for m in sys.modules if m.startswith("battery_adv_env."))
        lazy = {name: f"battery_adv_env.{name}" in sys.modules
                for name in ("evaluation", "data", "attacks", "control", "wrappers")}
        series = battery_adv_env.data.arima_series(5, 0)
        evaluation_after_data = "battery_adv_env.evaluation" in sys.modules
        ev = battery_adv_env.evaluation
        print(json.dumps({
            "before": before,
            "lazy": lazy,
            "series_len": len(series),
            "evaluation_after_data": evaluation_after_data,
            "evaluation_name": ev.__name__,
            "evaluation_loaded": "battery_adv_env.evaluation" in sys.modules,
        }))
        """
    )
    assert out["lazy"] == {
        "evaluation": False,
        "data": False,
        "attacks": False,
        "control": False,
        "wrappers": False,
    }
    assert out["series_len"] == 5
    assert out["evaluation_after_data"] is False
    assert out["evaluation_name"] == "battery_adv_env.evaluation"
    assert out["evaluation_loaded"] is True


def test_every_listed_subpackage_resolves_to_its_module():
    out = run_fresh(
        """
        import json, importlib
        import battery_adv_env
        names = [n for n in ("attacks", "control", "data", "envs", "wrappers", "evaluation")]
        print(json.dumps({
            n: getattr(battery_adv_env, n) is importlib.import_module(f"battery_adv_env.{n}")
            for n in names
        }))
        """
    )
    assert all(out.values()), out


def test_unknown_attribute_raises_the_usual_attribute_error():
    with pytest.raises(AttributeError, match=r"module 'battery_adv_env' has no attribute 'nope'"):
        battery_adv_env.nope  # noqa: B018
    assert not hasattr(battery_adv_env, "__wrapped_nothing__")


def test_dir_lists_the_subpackages_that_exist_only():
    names = dir(battery_adv_env)
    for sub in ("attacks", "control", "data", "envs", "evaluation", "wrappers"):
        assert sub in names
    assert "InputDrivenSystem" in names
    import importlib.util

    for optional in ("defenses", "bench"):
        exists = importlib.util.find_spec(f"battery_adv_env.{optional}") is not None
        assert (optional in names) is exists
        if not exists:
            with pytest.raises(AttributeError, match=rf"has no attribute '{optional}'"):
                getattr(battery_adv_env, optional)

"""Run every script of examples/ with its small ``QUICK`` arguments (as the docs gallery does)."""

import ast
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = sorted((ROOT / "examples").glob("*.py"))


def quick_args(script: Path) -> list[str]:
    """The script's module-level ``QUICK`` list of command-line arguments."""
    for node in ast.parse(script.read_text(encoding="utf-8")).body:
        targets = node.targets if isinstance(node, ast.Assign) else [getattr(node, "target", None)]
        if any(isinstance(t, ast.Name) and t.id == "QUICK" for t in targets):
            return [str(v) for v in ast.literal_eval(node.value)]
    raise AssertionError(f"{script.name} lacks a module-level QUICK list of small arguments")


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.name)
def test_example_runs(script, tmp_path, pjm_dir):
    env = dict(os.environ, BATTERY_ADV_DATA=os.fspath(pjm_dir), MPLBACKEND="Agg")
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [os.fspath(ROOT), env.get("PYTHONPATH")]))
    proc = subprocess.run(
        [sys.executable, os.fspath(script), *quick_args(script)],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr[-4000:]
    assert proc.stdout.strip(), f"{script.name} printed nothing"

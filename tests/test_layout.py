"""The house's order, checked: layers, one home per name, no circles, no private imports.

The layering itself (system/data -> control -> defenses -> attacks -> envs ->
wrappers -> evaluation -> studies -> agents -> bench -> cli) is an import-linter
contract in ``pyproject.toml``; `test_the_import_linter_contract_is_kept` runs it.
The other tests read the sources as text (``ast``), so they see lazy imports too.
"""

from __future__ import annotations

import ast
import importlib
import subprocess
import sys
from collections import Counter
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("battery_adv_env", "agents")


def _modules() -> dict[str, Path]:
    out = {}
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = path
    return out


MODULES = _modules()
TREES = {name: ast.parse(path.read_text(encoding="utf-8")) for name, path in MODULES.items()}


def _imports(tree: ast.Module) -> list[tuple[str, str]]:
    """(module, name) of every absolute ``from ... import`` of the project, at any depth."""
    out = []
    for node in ast.walk(tree):
        if (
            isinstance(node, ast.ImportFrom)
            and node.module
            and node.level == 0
            and node.module.split(".")[0] in PACKAGES
        ):
            out += [(node.module, alias.name) for alias in node.names]
    return out


def _defined(tree: ast.Module) -> set[str]:
    names = set()
    for node in tree.body:
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            names.add(node.name)
        elif isinstance(node, ast.Assign):
            names |= {t.id for t in node.targets if isinstance(t, ast.Name)}
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            names.add(node.target.id)
    return names


def _all(tree: ast.Module) -> list[str] | None:
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(
            isinstance(t, ast.Name) and t.id == "__all__" for t in node.targets
        ):
            return list(ast.literal_eval(node.value))
    return None


def test_the_import_linter_contract_is_kept():
    exe = Path(sys.executable).with_name("lint-imports")
    proc = subprocess.run(
        [str(exe), "--config", str(ROOT / "pyproject.toml")],
        capture_output=True,
        text=True,
        cwd=ROOT,
        check=False,
    )
    assert proc.returncode == 0, proc.stdout[-3000:]
    assert "1 kept, 0 broken" in proc.stdout


def test_no_module_imports_another_modules_private_names():
    bad = [
        (name, module, imported)
        for name, tree in TREES.items()
        for module, imported in _imports(tree)
        if imported.startswith("_") and not imported.startswith("__")
    ]
    assert bad == []


def test_the_modules_import_no_circle():
    graph = {}
    for name, tree in TREES.items():
        deps = set()
        for module, imported in _imports(tree):
            deps.add(f"{module}.{imported}" if f"{module}.{imported}" in MODULES else module)
        graph[name] = deps - {name}

    def reach(start: str) -> set[str]:
        seen, todo = set(), [start]
        while todo:
            for dep in graph.get(todo.pop(), ()):
                if dep not in seen:
                    seen.add(dep)
                    todo.append(dep)
        return seen

    assert sorted(m for m in graph if m in reach(m)) == []


def test_each_public_name_has_one_home():
    homes: Counter[str] = Counter()
    for name, tree in TREES.items():
        exported = _all(tree)
        if exported is None:
            continue
        if MODULES[name].name == "__init__.py":
            continue
        defined = _defined(tree)
        assert [n for n in exported if n not in defined] == [], f"{name} re-exports names"
        homes.update(exported)
    assert sorted(n for n, count in homes.items() if count > 1) == []


@pytest.mark.parametrize(
    "package", sorted(n for n, p in MODULES.items() if p.name == "__init__.py")
)
def test_a_package_exports_only_names_defined_below_it(package):
    module = importlib.import_module(package)
    for name in getattr(module, "__all__", []):
        obj = getattr(module, name)
        home = getattr(obj, "__module__", None)
        if isinstance(home, str) and home.split(".")[0] in PACKAGES:
            assert home == package or home.startswith(package + "."), (name, home)


def test_folders_hold_about_a_dozen_modules_and_no_shims():
    per_folder = Counter(p.parent for p in MODULES.values() if p.name != "__init__.py")
    assert {str(d.relative_to(ROOT)): n for d, n in per_folder.items() if n > 13} == {}
    words = ("former home", "importable from here too", "old import path")
    shims = [
        str(p.relative_to(ROOT))
        for p in MODULES.values()
        if any(w in p.read_text(encoding="utf-8").lower() for w in words)
    ]
    assert shims == []
